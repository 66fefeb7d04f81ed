"""The HDF5 session file: written, read back, and read when damaged."""
import contextlib
import fcntl
import os
import subprocess
import sys
import textwrap
import threading
import time

import h5py
import numpy as np
import pytest

from core.errors import SessionFileError
from sessions import session_file
from sessions.session_file import FORMAT, SessionWriter, read_session


def _writer(path):
    return SessionWriter(path, {"participant": "P7", "curriculum": "random", "glove": "test",
                                "seed": 3, "config_toml": "", "software_version": "0"}, n_joints=20)


def test_rows_are_appended_and_read_back(tmp_path):
    path = tmp_path / "s.h5"
    w = _writer(path)
    rng = np.random.default_rng(0)
    q = rng.standard_normal((250, 20))
    w.append("stream", t=np.arange(250) * 0.01, q=q, x=q[:, :2], trial=np.full(250, -1))
    w.flush()
    w.append("stream", t=[2.5], q=q[:1], x=q[:1, :2], trial=[0])
    w.append("events", t=[1.0], kind=["pause"], message=["session paused"])
    w.write_fixed("calibration/unit", 0.25)
    w.close("completed")
    d = read_session(path)
    assert d.attrs["format"] == FORMAT and d.attrs["status"] == "completed"
    assert d.attrs["participant"] == "P7" and d.attrs["seed"] == 3
    assert d.rows("stream") == 251
    np.testing.assert_array_equal(d.tables["stream"]["q"][:250], q.astype("f4"))  # stored float32
    assert d.tables["stream"]["trial"][-1] == 0
    assert list(d.tables["events"]["message"]) == ["session paused"]
    assert d.fixed["calibration/unit"] == 0.25
    assert np.isnan(d.fixed["calibration/Phi"]).all()  # never written: NaN, not garbage
    assert d.problems == []


def test_an_unfinished_file_is_readable_while_and_after_writing(tmp_path):
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append("trials", trial=[0], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]], t_start=[0.0],
             duration=[1.0], captured=[1], re=[0.1], sot=[0.2], score=[90], interrupted=[0])
    w.flush()
    d = read_session(path)  # a second reader while the writer is open (SWMR)
    assert d.attrs["status"] == "running" and d.rows("trials") == 1
    w.f.close()  # as if the process died: status never set
    assert read_session(path).attrs["status"] == "running"


def test_unequal_columns_are_cut_to_the_complete_rows(tmp_path):
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append("truth", w_hat=np.zeros((3, 2, 4)), fme=[1.0, 0.9, 0.8])
    w.flush()
    ds = w.f["truth/fme"]
    ds.resize(4, axis=0)  # a flush cut off between two columns
    ds[3] = 0.7
    w.close("aborted")
    d = read_session(path)
    assert d.rows("truth") == 3
    assert any("unequal lengths" in p for p in d.problems)


def test_missing_foreign_and_corrupt_files(tmp_path):
    with pytest.raises(SessionFileError, match="does not exist"):
        read_session(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 4)
    with pytest.raises(SessionFileError, match="not a readable HDF5"):
        read_session(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(SessionFileError, match="not a Curriculum Console session"):
        read_session(other)


def test_cannot_create_in_a_missing_folder(tmp_path):
    with pytest.raises(SessionFileError, match="cannot create"):
        _writer(tmp_path / "no" / "such" / "dir.h5")


@contextlib.contextmanager
def a_reader_holds_the_lock(path, for_s):
    """What any program opening ``path`` does (h5py, h5dump, HDFView): HDF5's shared advisory
    lock (``flock``) on the file, here held for ``for_s`` seconds, then let go."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_SH)
    timer = threading.Timer(for_s, fcntl.flock, (fd, fcntl.LOCK_UN))
    timer.start()
    try:
        yield
    finally:
        timer.join()
        os.close(fd)


def test_a_reader_holding_the_lock_as_a_session_starts_is_waited_for(tmp_path):
    path = tmp_path / "s.h5"
    path.write_bytes(b"an earlier run's file")  # overwritten by this run (--force)
    t = time.monotonic()
    with a_reader_holds_the_lock(path, for_s=0.3):
        _writer(path).close("completed")
    assert time.monotonic() - t >= 0.3  # it waited for the reader instead of failing
    assert read_session(path).attrs["status"] == "completed"


#: A monitoring script: opens the file again and again, as fast as it can, until told to stop.
POLLING_READER = textwrap.dedent("""
    import os, sys, h5py
    path, stop = sys.argv[1], sys.argv[2]
    print("polling", flush=True)
    while not os.path.exists(stop):
        try:
            h5py.File(path, "r").close()
        except OSError:
            pass  # not there yet, or open for write: poll again
""")


def test_sessions_start_while_another_program_polls_their_file(tmp_path):
    # The reader's shared lock can land in the moment the writer creates the file, or in the
    # moment its switch to SWMR mode lets go of its exclusive lock and takes it again (the
    # fault tests' SIGINT run failed in CI on the second). Real processes, so both can happen.
    path, stop = tmp_path / "s.h5", tmp_path / "stop"
    reader = subprocess.Popen([sys.executable, "-c", POLLING_READER, str(path), str(stop)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert reader.stdout.readline() == "polling\n"
        for k in range(30):
            w = _writer(path)
            w.append("events", t=[float(k)], kind=["pause"], message=[f"start {k}"])
            w.close("completed")
            assert list(read_session(path).tables["events"]["message"]) == [f"start {k}"]
    finally:
        stop.touch()
        reader.wait(timeout=30)


def test_a_lock_held_on_is_named_and_the_file_is_free_again_after(tmp_path, monkeypatch):
    monkeypatch.setattr(session_file, "LOCK_WAIT_S", 0.2)
    path = tmp_path / "s.h5"
    path.write_bytes(b"an earlier run's file")
    with a_reader_holds_the_lock(path, for_s=1.0):
        with pytest.raises(SessionFileError, match="another program keeps the file locked"):
            _writer(path)
    _writer(path).close("completed")  # the failed start left no writer lock behind
    assert read_session(path).attrs["status"] == "completed"
