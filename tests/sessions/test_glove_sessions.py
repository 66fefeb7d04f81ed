"""Sessions on real-glove paths: a DK1 (the fake on a pseudo-terminal) that is unplugged and
plugged back in mid-session, and a replay that ends before the protocol does."""
import threading

import numpy as np
import pytest

from core.calibration import calibrate
from core.errors import ConfigError
from hardware.dk1.fake import INTACT, FakeDK1
from sessions.config import resolve
from sessions.events import TrialFinished
from sessions.resources import load_postures
from sessions.session_file import read_session
from sessions.simulate import build_session, make_glove
from tests.conftest import DATA


def asl_mapping():
    rng = np.random.default_rng(0)
    lib = load_postures()
    samples = np.vstack([q + 0.01 * rng.standard_normal((60, 20)) for q in lib.values()])
    return calibrate(samples, [n for n in lib for _ in range(60)])


def test_dk1_unplugged_mid_session_loses_no_recorded_sample(tmp_path):
    with FakeDK1(rate_hz=100.0, keep_log=True) as fake:
        config = resolve({"glove.source": "dk1", "glove": {"dk1": {"port": fake.path, "watchdog_s": 0.5}},
                          "protocol.blocks": 1, "protocol.trials_per_block": 6,
                          "protocol.familiarization_s": 0.3, "protocol.max_trial_s": 0.4})
        session = build_session(config, tmp_path / "dk1.h5", mapping=asl_mapping())

        def unplug_in_trial_three(event):
            if event.summary.index == 1:
                threading.Timer(0.15, fake.disconnect, kwargs={"down_s": 0.6}).start()

        session.runner.subscribe(TrialFinished, unplug_in_trial_three)
        assert session.runner.run() == "completed"
        provenance = f"SenseGlove DK1 {fake.device_id} on {fake.path}, stream mode, parser "
        d = read_session(tmp_path / "dk1.h5")
        assert d.attrs["glove"].startswith(provenance) and "None" not in d.attrs["glove"]
        assert d.attrs["glove"].endswith(f"constants {fake.constants!r}")
        messages = list(d.tables["events"]["message"])
        assert messages[0].startswith("glove: " + provenance)  # in the file from the start
        sent = [f.q for f in fake.log if f.kind == INTACT]
    d = read_session(tmp_path / "dk1.h5")
    kinds = list(d.tables["events"]["kind"])
    assert kinds.index("disconnect") < kinds.index("reconnect")
    trials = d.tables["trials"]
    assert int(trials["interrupted"].sum()) == 1 and int((trials["interrupted"] == 0).sum()) == 6
    got = d.tables["stream"]["q"]
    first = int(np.argmin([np.abs(q - got[0]).max() for q in sent[:400]]))
    # every frame the glove sent from the first one the session saw on is in the file, in order
    # (frames sent while unplugged never reached the port and are not in the fake's log)
    expected = np.array(sent[first:first + len(got)])
    assert len(expected) == len(got)
    np.testing.assert_allclose(got, expected, atol=1e-6)


@pytest.mark.skipif(not DATA.exists(), reason="shared/data not found beside the checkout")
def test_a_replay_that_ends_ends_the_session_keeping_every_sample(tmp_path):
    config = resolve({"glove.source": "replay", "glove": {"replay": {"path": str(DATA)}},
                      "protocol.blocks": 8, "protocol.trials_per_block": 1000,
                      "protocol.familiarization_s": 0.0})
    source = make_glove(config)
    session = build_session(config, tmp_path / "replay.h5", mapping=asl_mapping_19())
    assert session.runner.run() == "aborted"
    d = read_session(tmp_path / "replay.h5")
    assert d.attrs["status"] == "aborted"
    assert any("ended" in m for m in d.tables["events"]["message"])
    assert d.rows("stream") == len(source.times)
    assert d.rows("trials") > 100


def asl_mapping_19():
    """A mapping for the replayed 19-joint data (padded to 20): the published C and Phi."""
    import scipy.io as sio

    from core.calibration import Mapping

    real = sio.loadmat(DATA, squeeze_me=True, struct_as_record=False)["data_save"]
    phi = np.hstack([real.Phi, np.zeros((4, 1))])
    C = np.hstack([real.C, np.zeros((2, 1))])
    q = np.hstack([t.q for t in real.data_all.ravel()]).T
    q_mean = np.append(q.mean(0), 0.0)
    return Mapping(phi=phi, W=C @ np.linalg.pinv(phi), C=C, q_mean=q_mean, unit=1.0,
                   eigenvalues=np.ones(20), explained=1.0)


def test_glove_settings_errors_name_the_key():
    with pytest.raises(ConfigError, match="glove.dk1.baud"):
        make_glove(resolve({"glove.source": "dk1", "glove": {"dk1": {"baud": 9600}}}))
    with pytest.raises(ConfigError, match="glove.replay.path"):
        make_glove(resolve({"glove.source": "replay"}))


@pytest.mark.parametrize("source, table, key, words", [
    ("dk1", {"backoff_s": 3}, "backoff_s", "a list of 2 numbers"),
    ("dk1", {"backoff_s": [0.25, "long"]}, "backoff_s", "a list of 2 numbers"),
    ("dk1", {"port": 5}, "port", "a string"),
    ("dk1", {"watchdog_s": "2"}, "watchdog_s", "a finite number"),
    ("dk1", {"buffer_frames": 6.5}, "buffer_frames", "an integer"),
    ("dk1", {"parser": "text"}, "parser", "a FrameParser object, which a config file cannot give"),
    ("replay", {"path": 5}, "path", "a string"),
    ("replay", {"path": "x.h5", "speed": "fast"}, "speed", "a finite number"),
    ("replay", {"path": "x.h5", "loop": 1}, "loop", "true or false"),
])
def test_ill_typed_glove_keys_are_config_errors_naming_the_key(source, table, key, words):
    with pytest.raises(ConfigError, match=f"'glove.{source}.{key}' must be {words}"):
        make_glove(resolve({"glove.source": source, "glove": {source: table}}))
