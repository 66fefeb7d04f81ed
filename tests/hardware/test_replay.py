"""ReplaySource on the public .mat data, on our session files, and on bad input."""
from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from hardware.errors import ReplayError
from hardware.replay import MAT_TRIAL_STEP_S, ReplayFinished, ReplaySource
from hardware.source import N_JOINTS
from sessions.session_file import SessionWriter

MAT = Path(__file__).resolve().parents[3] / "shared" / "data" / "kamboj2024_subject01.mat"
needs_mat = pytest.mark.skipif(not MAT.exists(), reason=f"public data not found at {MAT} "
                                                        "(../shared/data beside the checkout)")


@pytest.fixture(scope="module")
def mat_trials():
    from scipy.io import loadmat

    data = loadmat(MAT, squeeze_me=True, struct_as_record=False)["data_save"]
    return list(data.data_all.ravel())


@pytest.fixture(scope="module")
def mat_replay():
    return ReplaySource(MAT)


@needs_mat
def test_mat_plays_every_trial_in_order_padded_to_20_joints(mat_replay, mat_trials):
    q = np.concatenate([t.q.T for t in mat_trials])
    assert mat_replay.angles.shape == (len(q), N_JOINTS)
    np.testing.assert_array_equal(mat_replay.angles[:, :19], q)
    assert np.all(mat_replay.angles[:, 19] == 0.0)


@needs_mat
def test_mat_trials_follow_each_other_on_one_clock(mat_replay, mat_trials):
    times = mat_replay.times
    assert np.all(np.diff(times) >= 0)
    first = np.cumsum([0] + [len(t.time) for t in mat_trials[:-1]])
    np.testing.assert_allclose(times[first[1:]], times[first[1:] - 1] + MAT_TRIAL_STEP_S)
    # within a trial the recorded spacing (repeats and gaps included) is kept
    np.testing.assert_allclose(np.diff(times[first[3]:first[4]]), np.diff(mat_trials[3].time))


@needs_mat
def test_mat_on_the_virtual_clock_is_fast_and_ends(mat_replay):
    mat_replay.start()
    t0 = time.monotonic()
    frames = [mat_replay.read(10.0) for _ in range(5000)]
    assert time.monotonic() - t0 < 2.0  # no pacing on the virtual clock
    assert [f.t for f in frames] == list(mat_replay.times[:5000])
    status = mat_replay.status()
    assert status.frames == 5000 and status.connected and status.gaps > 0  # the file has gaps
    n = 5000
    with pytest.raises(ReplayFinished, match="has ended"):
        while mat_replay.read(0.0) is not None:
            n += 1
    assert n == len(mat_replay.times)
    assert not mat_replay.status().connected


def session_file(path, t, q):
    writer = SessionWriter(path, {"participant": "P01"}, n_joints=N_JOINTS)
    writer.append("stream", t=t, q=q, x=np.zeros((len(t), 2)), trial=np.full(len(t), -1))
    writer.close("completed")
    return path


def test_session_file_plays_its_stream(tmp_path):
    rng = np.random.default_rng(3)
    t = 1000.0 + 0.01 * np.arange(300)
    q = rng.normal(size=(300, N_JOINTS))
    replay = ReplaySource(session_file(tmp_path / "s.h5", t, q))
    assert replay.kind == "session"
    frames = [replay.read(1.0) for _ in range(300)]
    np.testing.assert_allclose([f.t for f in frames], t - t[0])
    np.testing.assert_array_equal([f.q for f in frames], q.astype("f4"))  # as the file stores it


def test_real_time_paces_frames_and_loops(tmp_path):
    t = 0.02 * np.arange(10)
    q = np.tile(np.arange(10.0)[:, None], (1, N_JOINTS))
    replay = ReplaySource(session_file(tmp_path / "s.h5", t, q), realtime=True, speed=2.0,
                          loop=True)
    assert not replay.virtual_clock
    replay.start()
    t0 = time.monotonic()
    frames = [replay.read(1.0) for _ in range(25)]
    elapsed = time.monotonic() - t0
    # 2.5 passes of 0.2 s (0.18 s plus one median step) at double speed
    assert elapsed == pytest.approx(24 * 0.01, abs=0.03)
    np.testing.assert_allclose(np.diff([f.t for f in frames]), 0.01, atol=1e-9)
    assert [f.q[0] for f in frames] == [k % 10 for k in range(25)]


def test_real_time_read_returns_none_when_the_next_frame_is_not_due(tmp_path):
    t = np.array([0.0, 10.0])
    replay = ReplaySource(session_file(tmp_path / "s.h5", t, np.zeros((2, N_JOINTS))),
                          realtime=True)
    assert replay.read(1.0) is not None
    t0 = time.monotonic()
    assert replay.read(0.1) is None
    assert time.monotonic() - t0 == pytest.approx(0.1, abs=0.05)


def test_a_session_file_cut_short_plays_its_complete_rows(tmp_path):
    path = tmp_path / "cut.h5"
    with h5py.File(path, "w") as f:
        f["stream/t"] = np.arange(5.0)
        f["stream/q"] = np.ones((4, N_JOINTS))
    assert len(ReplaySource(path).times) == 4


@pytest.mark.parametrize("content, why", [
    (b"hello world", "none of"),
    (b"", "none of"),
])
def test_unknown_files_are_refused(tmp_path, content, why):
    path = tmp_path / "x.bin"
    path.write_bytes(content)
    with pytest.raises(ReplayError, match=why):
        ReplaySource(path)


def test_hdf5_without_a_stream_is_refused(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["data"] = np.zeros(3)
    with pytest.raises(ReplayError, match="no /stream/t"):
        ReplaySource(path)


def test_a_missing_file_says_so(tmp_path):
    with pytest.raises(ReplayError, match="cannot open the recording"):
        ReplaySource(tmp_path / "absent.mat")


def test_from_config_requires_the_path(tmp_path):
    from core.errors import ConfigError

    with pytest.raises(ConfigError, match="missing key 'glove.replay.path'"):
        ReplaySource.from_config({}, "glove.replay")
    path = session_file(tmp_path / "s.h5", np.arange(3.0), np.zeros((3, N_JOINTS)))
    replay = ReplaySource.from_config({"path": str(path), "loop": True}, "glove.replay",
                                      realtime=False)
    assert replay.loop and replay.virtual_clock
