"""The co-adapted estimator in a session: `[estimator] coadapt`, the parameter posterior in the
session file (/estimates/params_*, names in an attribute), its checkpoint and resume."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from core.errors import ConfigError
from core.filter.coadapt import PARAM_NAMES, CoadaptiveFilter, ParamPrior
from core.filter import FilterSettings
from sessions.config import resolve
from sessions.config import POPULATION
from sessions.events import TrialFinished
from sessions.estimation import make_estimator
from sessions.resources import load_preset
from sessions.resume import resume_session
from sessions.session_file import read_session
from sessions.simulate import build_simulated

SMALL = {"protocol.blocks": 2, "protocol.trials_per_block": 3, "protocol.familiarization_s": 1.0,
         "calibration.hold_s": 0.8, "calibration.settle_s": 0.5, "estimator.particles": 150,
         "estimator.coadapt": True}


def config(**extra):
    return resolve({**SMALL, **extra})


def test_coadapt_is_off_by_default_and_reads_its_keys():
    assert make_estimator(resolve({})).coadapt is None
    est = make_estimator(config(**{"estimator.coadapt_params": ["gamma", "k_P"],
                                   "estimator.coadapt_discount": 0.9, "estimator.outlier_prob": 0.05,
                                   "estimator.outlier_rad": 0.7,
                                   "estimator.coadapt_gauge_floor": 0.3, "estimator.coadapt_start_trials": 3,
                                   "estimator.coadapt_start_moves": 4, "estimator.coadapt_trial_drift": 0.002,
                                   "estimator.coadapt_island_size": 250, "estimator.coadapt_kp_gauge": False,
                                   "estimator.coadapt_lost_island_nats": 40.0,
                                   "estimator.coadapt_lost_island_trials": 3}))
    assert est.coadapt.learn == ("gamma", "k_P") and est.coadapt.discount == 0.9
    assert est.coadapt.kp_gauge is False and make_estimator(config()).coadapt.kp_gauge is True
    assert est.coadapt.start_trials == 3 and est.coadapt.start_moves == 4 and est.coadapt.trial_drift == 0.002
    assert est.coadapt.island_size == 250
    assert est.coadapt.lost_island_nats == 40.0 and est.coadapt.lost_island_trials == 3
    assert make_estimator(config()).coadapt.lost_island_nats == 250.0
    assert est.settings.trial_drift == FilterSettings().trial_drift  # the fixed filter's, unchanged
    assert est.coadapt.outlier_prob == 0.05 and est.coadapt.outlier_rad == 0.7 and est.coadapt.gauge_floor == 0.3
    # the prior is the spread of the six published fits, computed here independently
    logs = np.log([load_preset(n).params.as_array()[:6] for n in POPULATION])
    np.testing.assert_allclose(est.prior.log_mean, logs.mean(axis=0))
    np.testing.assert_allclose(est.prior.log_sd, logs.std(axis=0, ddof=1))
    np.testing.assert_allclose(est.prior.log_corr, 0.8 * np.corrcoef(logs.T) + 0.2 * np.eye(6), atol=1e-12)


@pytest.mark.parametrize("key, value", [
    ("estimator.coadapt", "yes"),
    ("estimator.coadapt", 1),
    ("estimator.coadapt_params", ["gamma", "alpha"]),
    ("estimator.coadapt_params", "gamma"),
    ("estimator.coadapt_discount", 0.1),
    ("estimator.coadapt_discount", "high"),
    ("estimator.coadapt_spread_floor", -1.0),
    ("estimator.coadapt_gauge_floor", -0.1),
    ("estimator.coadapt_gauge_floor", 2.0),
    ("estimator.outlier_prob", 0.6),
    ("estimator.outlier_rad", 0.0),
    ("estimator.coadapt_start_trials", -1),
    ("estimator.coadapt_start_trials", 1.5),
    ("estimator.coadapt_start_moves", 0),
    ("estimator.coadapt_trial_drift", -0.01),
    ("estimator.coadapt_trial_drift", "small"),
    ("estimator.coadapt_island_size", -1),
    ("estimator.coadapt_island_size", 2.5),
    ("estimator.coadapt_kp_gauge", "yes"),
    ("estimator.coadapt_kp_gauge", 1),
    ("estimator.coadapt_lost_island_nats", -1.0),
    ("estimator.coadapt_lost_island_nats", "far"),
    ("estimator.coadapt_lost_island_trials", 0),
    ("estimator.coadapt_lost_island_trials", 2.5),
    ("estimator.coadapt_population", ["kamboj2024-s01"]),
    ("estimator.coadapt_population", ["kamboj2024-s01", "nobody"]),
])
def test_bad_coadapt_settings_are_config_errors_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        make_estimator(config(**{key: value}))


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("co") / "s.h5"
    cfg = config(**{"session.seed": 4, "session.model": "kamboj2024-s03"})
    session = build_simulated(cfg, path, estimator=make_estimator(cfg))
    assert session.runner.run() == "completed"
    return path


def test_the_session_file_holds_the_parameter_posterior_with_its_names(session_file):
    d = read_session(session_file)
    e = d.tables["estimates"]
    for col in ("params_mean", "params_lo", "params_hi"):
        assert e[col].shape == (6, 6)
    tol = 1e-12 * e["params_mean"]  # a parameter not learned: mean, lo and hi equal up to round-off
    assert np.all(e["params_lo"] <= e["params_mean"] + tol) and np.all(e["params_mean"] <= e["params_hi"] + tol)
    assert np.all(e["params_lo"][:, 0] < e["params_hi"][:, 0])  # gamma, learned, has a band
    with h5py.File(session_file, "r") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["estimates/params_mean"].attrs["names"]]
    assert names == list(PARAM_NAMES)
    assert d.fixed["estimator/log_params"].shape == (150, 6)
    # an independent filter over the file's stream gives what the runner wrote
    fx, s, t = d.fixed, d.tables["stream"], d.tables["trials"]
    preset = load_preset("kamboj2024-s03")
    prior = ParamPrior.population([load_preset(n).params for n in POPULATION])
    f = CoadaptiveFilter(preset.params, preset.w_hat0(fx["calibration/W"]), fx["calibration/Phi"],
                         fx["calibration/W"], fx["calibration/C"], prior, FilterSettings(n_particles=150), seed=4)
    for k in range(6):
        sel = s["trial"] == k
        est = f.update(k, s["t"][sel], s["q"][sel], s["x"][sel], t["target"][k])
    np.testing.assert_array_equal(est.params_mean, e["params_mean"][-1])
    np.testing.assert_array_equal(f.checkpoint()["log_params"], fx["estimator/log_params"])


def test_too_few_particles_for_coadaptation_are_logged_once(session_file, tmp_path):
    events = read_session(session_file).tables["events"]
    advice = [m for m in events["message"] if "set estimator.particles = 4000" in m]
    assert len(advice) == 1 and "with 150 particles" in advice[0]
    cfg = config(**{"estimator.particles": 4000, "protocol.blocks": 1, "protocol.trials_per_block": 2})
    path = tmp_path / "n4000.h5"
    assert build_simulated(cfg, path, estimator=make_estimator(cfg)).runner.run() == "completed"
    messages = read_session(path).tables["events"]["message"]
    assert not any("estimator.particles" in m for m in messages)


def test_a_replaced_island_is_logged_in_the_session_file(session_file, tmp_path):
    """Two islands and a test that any gap trips (1e-9 nats over one trial): the island below
    the median is replaced after every trial, and each replacement is an event naming the
    key; with the default test none of the module session's trials has one."""
    assert not any("island" in m for m in read_session(session_file).tables["events"]["message"])
    cfg = config(**{"estimator.particles": 1000, "estimator.coadapt_lost_island_nats": 1e-9,
                    "estimator.coadapt_lost_island_trials": 1, "protocol.blocks": 1,
                    "protocol.trials_per_block": 2})
    path = tmp_path / "lost.h5"
    assert build_simulated(cfg, path, estimator=make_estimator(cfg)).runner.run() == "completed"
    lost = [m for m in read_session(path).tables["events"]["message"] if "was replaced by a copy" in m]
    assert [m.split(" island ")[0] for m in lost] == ["particle filter: in trial 1", "particle filter: in trial 2"]
    assert all(" of 2 was " in m and "estimator.coadapt_lost_island_nats" in m for m in lost)


def test_the_tempered_start_is_logged_for_each_of_its_trials(session_file, tmp_path):
    """Its trials' estimates come late: the event log says so, with the time each took; off
    (the default), it is not mentioned."""
    assert not any("tempered start" in m for m in read_session(session_file).tables["events"]["message"])
    cfg = config(**{"estimator.coadapt_start_trials": 2, "protocol.blocks": 1, "protocol.trials_per_block": 3})
    path = tmp_path / "start.h5"
    assert build_simulated(cfg, path, estimator=make_estimator(cfg)).runner.run() == "completed"
    events = read_session(path).tables["events"]
    start = [m for m in events["message"] if "tempered start" in m]
    assert [m.split(":")[1].strip() for m in start] == ["tempered start, trial 1 of 2", "tempered start, trial 2 of 2"]
    assert all(" temperatures in " in m for m in start)


def test_an_interrupted_coadapted_session_resumes_with_its_parameter_cloud(tmp_path, monkeypatch):
    cfg = config(**{"session.seed": 8, "protocol.trials_per_block": 12})
    old = tmp_path / "old.h5"
    session = build_simulated(cfg, old, estimator=make_estimator(cfg),
                              subscribers=((TrialFinished, lambda e: e.summary.index == 2 and session.runner.abort()),))
    assert session.runner.run() == "aborted"
    before = read_session(old)
    done = int(before.fixed["estimator/trials_done"])
    assert 3 <= done < 24
    restored = {}
    original = CoadaptiveFilter.restore

    def spy(self, state):
        original(self, state)
        restored["log_params"] = self.checkpoint()["log_params"]

    monkeypatch.setattr(CoadaptiveFilter, "restore", spy)
    resumed = resume_session(old, tmp_path / "new.h5", estimator=make_estimator(cfg))
    assert resumed.runner.run() == "completed"
    # the resumed filter started from the old file's parameter cloud, not a fresh prior draw
    np.testing.assert_array_equal(restored["log_params"], before.fixed["estimator/log_params"])
    d = read_session(tmp_path / "new.h5")
    np.testing.assert_array_equal(d.tables["estimates"]["trial"], np.arange(24))
    assert d.tables["estimates"]["params_mean"].shape == (24, 6)
    np.testing.assert_array_equal(d.tables["estimates"]["params_mean"][:done],
                                  before.tables["estimates"]["params_mean"][:done])


def test_the_retired_student_t_key_is_refused_in_a_config_and_dropped_from_an_old_file(tmp_path):
    """estimator.outlier_dof (the Student-t likelihood, replaced by the outlier mixture) in a
    configuration: a ConfigError naming its successors. In a session file recorded before the
    change (its stored configuration has the key): the file still resumes."""
    with pytest.raises(ConfigError, match=r"estimator\.outlier_dof.*outlier_prob and estimator\.outlier_rad"):
        config(**{"estimator.outlier_dof": 4.0})
    cfg = config(**{"session.seed": 3})
    old = tmp_path / "old.h5"
    session = build_simulated(cfg, old, estimator=make_estimator(cfg),
                              subscribers=((TrialFinished, lambda e: e.summary.index == 1 and session.runner.abort()),))
    assert session.runner.run() == "aborted"
    with h5py.File(old, "r+") as f:  # as the file of an earlier version stored it
        text = f.attrs["config_toml"]
        text = text.decode() if isinstance(text, bytes) else str(text)
        assert "outlier_prob" in text
        f.attrs["config_toml"] = text.replace("outlier_prob =", "outlier_dof = 4.0\noutlier_prob =")
    resumed = resume_session(old, tmp_path / "new.h5", estimator=make_estimator(cfg))
    assert resumed.runner.run() == "completed"
    assert read_session(tmp_path / "new.h5").fixed["estimator/trials_done"] == 6


def test_a_fixed_model_file_cannot_be_resumed_with_coadaptation(tmp_path):
    fixed = resolve({**SMALL, "estimator.coadapt": False, "protocol.trials_per_block": 12})
    old = tmp_path / "old.h5"
    session = build_simulated(fixed, old, estimator=make_estimator(fixed),
                              subscribers=((TrialFinished, lambda e: e.summary.index == 2 and session.runner.abort()),))
    assert session.runner.run() == "aborted"
    from core.errors import EstimatorError

    with pytest.raises(EstimatorError, match="coadapt = false"):
        resume_session(old, tmp_path / "new.h5", estimator=make_estimator(config())).runner.run()


def test_the_belief_carries_each_particles_parameters_for_the_planner():
    from sessions.simulate import build_simulated as build

    cfg = config(**{"session.seed": 2, "protocol.blocks": 1, "protocol.trials_per_block": 2})
    est = make_estimator(cfg)
    assert build(cfg, None, estimator=est).runner.run() == "completed"
    belief = est.belief()
    w_hat, params, weights = est.filter.params_cloud()
    assert belief.params.shape == (150, 8)
    np.testing.assert_array_equal(belief.params[:, :6], params)
    np.testing.assert_array_equal(belief.params[:, 6:], np.tile(est.params.as_array()[6:], (150, 1)))
    np.testing.assert_array_equal(belief.w_hat, w_hat)
