"""The HDF5 session file: written, read back, and read when damaged."""
import h5py
import numpy as np
import pytest

from core.errors import SessionFileError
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
