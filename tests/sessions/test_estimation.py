"""The session's particle-filter estimator: configuration, the runner writing /estimates and the
checkpoint, resuming from a file, and the messages the runner logs."""
from __future__ import annotations

import numpy as np
import pytest

from core.calibration import Mapping
from core.errors import ConfigError
from core.filter import FilterSettings, ParticleFilter
from sessions.config import resolve
from sessions.estimation import ParticleFilterEstimator, make_estimator
from sessions.resources import load_preset
from sessions.resume import resume_session
from sessions.events import TrialFinished
from sessions.runner import TrialData
from sessions.session_file import read_session
from sessions.simulate import build_simulated

SMALL = {"protocol.blocks": 2, "protocol.trials_per_block": 3, "protocol.familiarization_s": 1.0,
         "calibration.hold_s": 0.8, "calibration.settle_s": 0.5, "estimator.particles": 150}


def config(**extra):
    return resolve({**SMALL, **extra})


def test_make_estimator_reads_the_estimator_table():
    est = make_estimator(config(**{"estimator.sigma_rad": 0.004, "session.model": "kamboj2024-s02"}))
    assert est.settings == FilterSettings(n_particles=150, sigma_rad=0.004)
    assert est.params == load_preset("kamboj2024-s02").params  # model = "session"
    other = make_estimator(config(**{"estimator.model": "kamboj2024-s03"}))
    assert other.params == load_preset("kamboj2024-s03").params
    assert make_estimator(config(**{"estimator.enabled": False})) is None


@pytest.mark.parametrize("key, value, words", [
    ("estimator.bogus", 1, "estimator.bogus"),
    ("estimator.particles", 1, "estimator.particles"),
    ("estimator.particles", 2.5, "estimator.particles"),
    ("estimator.resample_below", 1.5, "estimator.resample_below"),
    ("estimator.sigma_rad", "a lot", "estimator.sigma_rad"),
    ("estimator.enabled", "yes", "estimator.enabled"),
    ("estimator.model", "nobody", "'estimator.model' names no usable preset: unknown model preset 'nobody'"),
])
def test_bad_estimator_settings_name_their_key(key, value, words):
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        make_estimator(config(**{key: value}))


def replay(d, settings, seed, trials):
    """An independent filter over a session file's stream; its checkpoint after each trial."""
    fx = d.fixed
    preset = load_preset(d.attrs["model"])
    pf = ParticleFilter(preset.params, preset.w_hat0(fx["calibration/W"]), fx["calibration/Phi"], fx["calibration/W"],
                        fx["calibration/C"], settings, seed)
    s, t = d.tables["stream"], d.tables["trials"]
    states = []
    for k in range(trials):
        sel = s["trial"] == k
        pf.update(k, s["t"][sel], s["q"][sel], s["x"][sel], t["target"][k])
        states.append(pf.checkpoint())
    return pf, states


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("est") / "s.h5"
    cfg = config(**{"session.seed": 3})
    session = build_simulated(cfg, path, estimator=make_estimator(cfg))
    assert session.runner.run() == "completed"
    return read_session(path)


def test_the_runner_writes_estimates_and_checkpoint_that_replay_reproduces(session_file):
    d = session_file
    e = d.tables["estimates"]
    assert d.rows("estimates") == 6 and list(e["trial"]) == list(range(6))
    assert np.all(e["fme_lo"] <= e["fme_mean"]) and np.all(e["fme_mean"] <= e["fme_hi"])
    assert np.all((e["ess"] >= 1) & (e["ess"] <= 150))
    truth = d.tables["truth"]["fme"]
    assert np.max(np.abs(e["fme_mean"] - truth)) < 0.1
    assert d.fixed["estimator/trials_done"] == 6
    assert "estimator" not in set(d.tables["events"]["kind"])
    # the filter fed from the file's stream gives exactly what the runner's worker wrote
    pf, _ = replay(d, FilterSettings(n_particles=150), 3, 6)
    est = pf.estimate()
    assert est.fme_mean == e["fme_mean"][-1]
    np.testing.assert_array_equal(est.w_hat_mean, e["w_hat_mean"][-1])
    np.testing.assert_array_equal(pf.checkpoint()["w_hat"], d.fixed["estimator/w_hat"])


def mapping_of(d):
    fx = d.fixed
    return Mapping(phi=fx["calibration/Phi"], W=fx["calibration/W"], C=fx["calibration/C"],
                   q_mean=fx["calibration/q_mean"], unit=float(fx["calibration/unit"]),
                   eigenvalues=fx["calibration/eigenvalues"], explained=float(fx["calibration/explained"]))


def test_restore_catches_up_on_trials_after_a_lagging_checkpoint(session_file):
    d = session_file
    _, states = replay(d, FilterSettings(n_particles=150), 3, 6)
    # as if the file had been killed while the filter was three trials behind the game
    d.fixed.update({f"estimator/{k}": v for k, v in states[2].items()})
    try:
        est = ParticleFilterEstimator(load_preset("default"), FilterSettings(n_particles=150))
        est.begin(mapping_of(d), 3)
        rows = est.restore(d)
        assert est.filter.trials_done == 6
        np.testing.assert_array_equal(est.filter.checkpoint()["w_hat"], states[5]["w_hat"])
        # the rows of the re-filtered trials are those the uninterrupted filter wrote
        assert [k for k, _ in rows] == [3, 4, 5]
        np.testing.assert_array_equal([r["fme_mean"] for _, r in rows],
                                      d.tables["estimates"]["fme_mean"][3:6])
        # a file killed before its first checkpoint: every completed trial is filtered again
        d.fixed.update({f"estimator/{k}": np.full_like(v, np.nan) for k, v in states[2].items()})
        est.begin(mapping_of(d), 3)
        rows = est.restore(d)
        assert [k for k, _ in rows] == list(range(6))
        np.testing.assert_array_equal([r["fme_mean"] for _, r in rows],
                                      d.tables["estimates"]["fme_mean"][:6])
    finally:
        d.fixed.update({f"estimator/{k}": v for k, v in states[5].items()})


def test_an_interrupted_session_resumes_with_the_filter_state(tmp_path):
    # aborted by the game thread after trial 2, whatever the filter's lag in its worker: the
    # runner lets the filter catch up on the finished trials before it closes the file
    cfg = config(**{"session.seed": 8, "protocol.trials_per_block": 20})
    old = tmp_path / "old.h5"
    session = build_simulated(cfg, old, estimator=make_estimator(cfg),
                              subscribers=((TrialFinished, lambda e: e.summary.index == 2 and session.runner.abort()),))
    assert session.runner.run() == "aborted"
    before = read_session(old)
    done = int(before.fixed["estimator/trials_done"])
    assert 3 <= done < 40
    resumed = resume_session(old, tmp_path / "new.h5", estimator=make_estimator(cfg))
    assert resumed.runner.run() == "completed"
    d = read_session(tmp_path / "new.h5")
    assert d.fixed["estimator/trials_done"] == 40
    trials = d.tables["estimates"]["trial"]
    np.testing.assert_array_equal(trials, np.arange(40))  # an estimate for every trial, once


def test_nan_samples_become_a_message_for_the_event_log(session_file):
    d = session_file
    est = ParticleFilterEstimator(load_preset("default"), FilterSettings(n_particles=50))
    est.begin(mapping_of(d), 1)
    s = d.tables["stream"]
    sel = s["trial"] == 0
    q = s["q"][sel].copy()
    q[5:9] = np.nan
    row = est.update(TrialData(0, s["t"][sel], q, s["x"][sel], d.tables["trials"]["start"][0],
                               d.tables["trials"]["target"][0], False))
    assert any("4 sample(s)" in m for m in row["messages"])
    assert set(row) == {"w_hat_mean", "w_hat_std", "fme_mean", "fme_lo", "fme_hi", "ess", "messages"}
    belief = est.belief()
    assert belief.w_hat.shape == (50, 2, 4) and belief.weights.sum() == pytest.approx(1.0)
