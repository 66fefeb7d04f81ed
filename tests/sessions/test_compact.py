"""A closed session file is compressed in place, and nothing is lost when that fails."""
import logging
import shutil
import subprocess

import h5py
import numpy as np
import pytest

import sessions.compact
import sessions.session_file
from sessions.session_file import LIBVER, SessionWriter, read_session
from tests.conftest import small_disk

ATTRS = {"participant": "P7", "curriculum": "random", "glove": "test", "seed": 3,
         "config_toml": "", "software_version": "0"}


def write_session(path, rng, close=True):
    w = SessionWriter(path, ATTRS, n_joints=20)
    q = np.cumsum(rng.normal(scale=1e-3, size=(3000, 20)), axis=0)  # smooth, like joint angles
    w.append("stream", t=np.arange(3000) / 300, q=q, x=q[:, :2], trial=np.repeat(np.arange(3), 1000))
    for k in range(3):
        w.append("trials", trial=[k], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]],
                 t_start=[float(k)], duration=[3.3], captured=[1], re=[(0.1, 0.2, 0.3)[k]], sot=[0.2],
                 score=[90], interrupted=[0])
    w.append("events", t=[0.5], kind=["note"], message=["hello"])
    w.write_fixed("calibration/W", np.arange(8.0).reshape(2, 4))
    if close:
        w.close("completed")
    else:
        w.flush()
    return w, q


def test_a_closed_file_is_compressed_and_reads_back_the_same(tmp_path, monkeypatch):
    monkeypatch.setattr(sessions.compact, "BLOCK_ROWS", 700)  # several blocks, a partial last one
    rng = np.random.default_rng(0)
    path = tmp_path / "s.h5"
    _, q = write_session(path, rng)
    d = read_session(path)
    assert d.problems == [] and d.attrs["status"] == "completed" and d.attrs["participant"] == "P7"
    np.testing.assert_array_equal(d.tables["stream"]["q"], q.astype("f4"))
    np.testing.assert_array_equal(d.tables["trials"]["re"], [0.1, 0.2, 0.3])
    assert list(d.tables["events"]["message"]) == ["hello"]
    np.testing.assert_array_equal(d.fixed["calibration/W"], np.arange(8.0).reshape(2, 4))
    with h5py.File(path, "r") as f:
        q_ds = f["stream/q"]
        assert (q_ds.compression, q_ds.shuffle, q_ds.fletcher32) == ("gzip", True, True)
        assert q_ds.maxshape == (None, 20) and q_ds.chunks == (4096, 20)
        stored = q_ds.id.get_storage_size()
    assert stored < 0.8 * q.astype("f4").nbytes  # smooth joint angles compress
    assert not list(tmp_path.glob(".*compacting"))
    if shutil.which("h5dump"):  # HDF5 1.10's tool reads the compressed file (CI installs it)
        out = subprocess.run(["h5dump", "-d", "/stream/q", str(path)], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr


def test_a_compaction_that_fails_leaves_the_complete_file(tmp_path, monkeypatch, caplog):
    rng = np.random.default_rng(1)
    path = tmp_path / "s.h5"
    w, q = write_session(path, rng, close=False)
    copied = []

    def copy_then_fail(ds, group, name):
        copied.append(name)
        if len(copied) == 5:
            raise OSError(28, "No space left on device")
        real_copy(ds, group, name)

    real_copy = sessions.compact._copy_dataset
    monkeypatch.setattr(sessions.compact, "_copy_dataset", copy_then_fail)
    with caplog.at_level(logging.WARNING):
        w.close("completed")
    assert "left uncompressed (" in caplog.text and "No space left" in caplog.text
    assert not list(tmp_path.glob(".*compacting"))  # the partial copy is gone
    d = read_session(path)
    assert d.problems == [] and d.attrs["status"] == "completed"
    np.testing.assert_array_equal(d.tables["stream"]["q"], q.astype("f4"))
    with h5py.File(path, "r") as f:
        assert f["stream/q"].compression is None
    with pytest.raises(FileNotFoundError):
        (tmp_path / ".s.h5.compacting").stat()


def test_a_copy_that_does_not_read_back_equal_never_replaces_the_file(tmp_path, monkeypatch, caplog):
    """h5py swallows the errors of a file's last writes at close (a full disk, an I/O error):
    such a copy must be caught by reading it back, whatever went wrong in it."""
    rng = np.random.default_rng(2)
    path = tmp_path / "s.h5"
    w, q = write_session(path, rng, close=False)
    real_copy = sessions.compact._copy_dataset

    def copy_and_spoil(ds, group, name):
        real_copy(ds, group, name)
        if name == "trials/re":
            group[name][1] = 0.25  # one value of the copy differs, silently

    monkeypatch.setattr(sessions.compact, "_copy_dataset", copy_and_spoil)
    with caplog.at_level(logging.WARNING):
        w.close("completed")
    assert "does not read back equal to the original (trials/re)" in caplog.text
    d = read_session(path)
    np.testing.assert_array_equal(d.tables["trials"]["re"], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(d.tables["stream"]["q"], q.astype("f4"))
    assert d.attrs["status"] == "completed" and not list(tmp_path.glob(".*compacting"))


def test_a_disk_too_full_for_the_copy_keeps_the_complete_file(tmp_path, monkeypatch, caplog):
    """On a real full disk (a tmpfs), compaction fails and the closed file stays as it was."""
    monkeypatch.setattr(sessions.session_file, "RESERVE_BYTES", 2**16)  # the reserve, to scale
    rng = np.random.default_rng(3)
    with small_disk(tmp_path / "disk", 4) as disk:
        path = disk / "s.h5"
        w, q = write_session(path, rng, close=False)
        free = shutil.disk_usage(disk).free
        (disk / "filler").write_bytes(b"\0" * (free - 100_000))  # another program fills the disk
        with caplog.at_level(logging.WARNING):
            w.close("completed")
        assert "left uncompressed" in caplog.text and "too little free space" in caplog.text
        d = read_session(path)
        assert d.attrs["status"] == "completed" and d.problems == []
        np.testing.assert_array_equal(d.tables["stream"]["q"], q.astype("f4"))
        # and without the check of the free space, the copy itself fails and is not used
        with pytest.raises(OSError, match="No space left"):
            sessions.compact.compact(path, LIBVER)
        d = read_session(path)
        np.testing.assert_array_equal(d.tables["stream"]["q"], q.astype("f4"))
        assert not list(disk.glob(".*compacting"))
