"""Files other readers open (HDF5 1.10 tools), `recover` of a crashed file, one writer per file."""
import shutil
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from core.errors import SessionFileError
from sessions.file_lock import WriterLock, in_use_text, lock_path
from sessions.recovery import recover
from sessions.superblock import clear_write_flags, lookup3, write_flags
from sessions.session_file import SessionWriter, read_session

TOOLS = shutil.which("h5dump") and shutil.which("h5ls")
needs_tools = pytest.mark.skipif(
    not TOOLS, reason="LOUD SKIP: HDF5 1.10 command-line tools (Debian hdf5-tools: h5dump, h5ls) "
    "are not installed; .ci/run installs them as root")

ATTRS = {"participant": "P7", "curriculum": "random", "glove": "test", "seed": 3,
         "config_toml": "", "software_version": "0"}

#: A writer that flushes 3 trials and is killed with SIGKILL before it can close the file.
KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    import numpy as np
    from sessions.session_file import SessionWriter
    w = SessionWriter(sys.argv[1], {attrs!r}, n_joints=20)
    for k in range(3):
        w.append("stream", t=np.arange(150) * 0.01 + k, q=np.full((150, 20), 0.1 * k),
                 x=np.full((150, 2), 2.5), trial=np.full(150, k))
        w.append("trials", trial=[k], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]],
                 t_start=[float(k)], duration=[1.49], captured=[1], re=[0.1 * (k + 1)], sot=[0.2],
                 score=[90], interrupted=[0])
        w.append("events", t=[float(k)], kind=["note"], message=["trial %d" % k])
        w.flush()
    w.append("trials", trial=[3], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]],
             t_start=[3.0], duration=[1.0], captured=[1], re=[9.0], sot=[0.2], score=[1],
             interrupted=[0])  # queued, never flushed: lost with the kill
    os.kill(os.getpid(), signal.SIGKILL)
""").format(attrs=ATTRS)


def killed_file(tmp_path, name="killed.h5"):
    path = tmp_path / name
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path)], capture_output=True,
                          timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()
    return path


def completed_file(tmp_path):
    path = tmp_path / "done.h5"
    w = SessionWriter(path, ATTRS, n_joints=20)
    w.append("trials", trial=[0], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]], t_start=[0.0],
             duration=[1.0], captured=[1], re=[0.25], sot=[0.2], score=[90], interrupted=[0])
    w.append("events", t=[0.0], kind=["note"], message=["hello"])
    w.close("completed")
    return path


def run_tool(*cmd):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_lookup3_reproduces_the_checksum_hdf5_wrote(tmp_path):
    path = completed_file(tmp_path)
    block = path.read_bytes()[:48]  # version 3 superblock with 8-byte offsets: 44 bytes + checksum
    assert block[8] == 3
    assert lookup3(block[:44]) == int.from_bytes(block[44:48], "little")
    assert lookup3(b"") == 0xDEADBEEF  # the hash's defined value for empty input


@needs_tools
def test_a_completed_file_opens_in_the_hdf5_1_10_tools(tmp_path):
    path = completed_file(tmp_path)
    version = run_tool("h5dump", "--version").stdout
    assert "1.10" in version or "1.12" in version or "1.14" in version, version
    dump = run_tool("h5dump", "-d", "/trials/re", str(path))
    assert dump.returncode == 0, dump.stderr
    assert "0.25" in dump.stdout
    ls = run_tool("h5ls", "-r", str(path))
    assert ls.returncode == 0 and "/trials/re" in ls.stdout
    attr = run_tool("h5dump", "-a", "/status", str(path))
    assert attr.returncode == 0 and '"completed"' in attr.stdout


def test_a_killed_file_is_refused_by_plain_readers_until_recovered(tmp_path):
    path = killed_file(tmp_path)
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(path, "r")
    assert write_flags(path) != 0
    before = path.read_bytes()
    lines = recover(path)
    assert "write flags cleared" in lines[0]
    backup = tmp_path / "killed.before-recover.h5"
    assert backup.read_bytes() == before  # the file as it was
    assert write_flags(path) == 0
    with h5py.File(path, "r") as f:  # a plain reader, no SWMR
        assert f.attrs["status"] == "interrupted"
        np.testing.assert_allclose(f["trials/re"][()], [0.1, 0.2, 0.3])
        assert f["stream/t"].shape == (450,)
        assert list(f["events/kind"].asstr()[()]) == ["note", "note", "note", "recovered"]
    d = read_session(path)
    assert d.rows("trials") == 3 and d.problems == []
    assert "nothing to recover" in recover(path)[0]  # a second run changes nothing
    assert not (tmp_path / "killed.before-recover-2.h5").exists()


@needs_tools
def test_a_recovered_file_opens_in_the_hdf5_1_10_tools(tmp_path):
    path = killed_file(tmp_path)
    assert run_tool("h5dump", "-H", str(path)).returncode != 0  # refused while flagged
    recover(path, backup=False)
    assert not (tmp_path / "killed.before-recover.h5").exists()
    dump = run_tool("h5dump", "-d", "/trials/re", str(path))
    assert dump.returncode == 0, dump.stderr
    assert "0.1, 0.2, 0.3" in dump.stdout
    assert run_tool("h5ls", "-r", str(path)).returncode == 0


@pytest.mark.skipif(not shutil.which("h5clear"), reason="LOUD SKIP: h5clear (Debian hdf5-tools) "
                    "is not installed, so the byte-for-byte comparison with it cannot run")
def test_clearing_the_flags_matches_h5clear_byte_for_byte(tmp_path):
    path = killed_file(tmp_path)
    theirs = tmp_path / "theirs.h5"
    shutil.copy(path, theirs)
    assert run_tool("h5clear", "-s", str(theirs)).returncode == 0
    assert clear_write_flags(path) is True
    assert path.read_bytes() == theirs.read_bytes()


def test_a_damaged_superblock_is_reported_and_left_alone(tmp_path):
    path = killed_file(tmp_path)
    raw = bytearray(path.read_bytes())
    raw[30] ^= 0xFF  # inside the superblock's addresses
    path.write_bytes(bytes(raw))
    with pytest.raises(SessionFileError, match="checksum does not match"):
        recover(path)
    assert path.read_bytes() == bytes(raw)


def test_recover_names_damaged_chunks_and_reads_the_rest(tmp_path):
    path = killed_file(tmp_path)
    recover(path, backup=False)
    with h5py.File(path, "r") as f:
        offset = f["stream/q"].id.get_chunk_info(0).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 100] ^= 0x55  # one bit pattern flipped inside the first chunk of /stream/q
    path.write_bytes(bytes(raw))
    with h5py.File(path, "r+") as f:
        f.attrs["status"] = "running"  # as if still unrecovered, so recover checks again
    lines = recover(path, backup=False)
    assert any("/stream/q rows 0-449" in line and "checksum" in line for line in lines), lines
    d = read_session(path)
    np.testing.assert_allclose(d.tables["trials"]["re"], [0.1, 0.2, 0.3])  # other columns intact


def test_recover_cuts_a_flush_left_unequal_by_a_crash(tmp_path):
    path = tmp_path / "cut.h5"
    w = SessionWriter(path, ATTRS, n_joints=20)
    w.append("truth", w_hat=np.zeros((3, 2, 4)), fme=[1.0, 0.9, 0.8])
    w.flush()
    ds = w.f["truth/fme"]
    ds.resize(4, axis=0)
    ds[3] = 0.7
    w.f.flush()
    w.f.close()  # closed without a status: the writer died after a half flush
    w._lock.release()
    lines = recover(path, backup=False)
    assert any("fme cut to the 3 complete rows" in line for line in lines), lines
    with h5py.File(path, "r") as f:
        assert f["truth/fme"].shape == (3,) and f["truth/w_hat"].shape == (3, 2, 4)


def test_a_second_writer_is_refused_and_the_first_file_kept(tmp_path):
    path = tmp_path / "s.h5"
    first = SessionWriter(path, ATTRS, n_joints=20)
    first.append("events", t=[0.0], kind=["note"], message=["first"])
    first.flush()
    assert "pid" in in_use_text(path)
    with pytest.raises(SessionFileError, match=r"in use by pid \d+ on host .*--force never"):
        SessionWriter(path, ATTRS, n_joints=20)
    with pytest.raises(SessionFileError, match="in use"):
        recover(path)
    first.append("events", t=[1.0], kind=["note"], message=["still mine"])
    first.close("completed")
    assert not lock_path(path).exists() and in_use_text(path) is None
    d = read_session(path)
    assert list(d.tables["events"]["message"]) == ["first", "still mine"]
    assert d.attrs["status"] == "completed"


def test_the_lock_of_a_killed_writer_is_free_for_the_next(tmp_path):
    path = killed_file(tmp_path)
    assert lock_path(path).exists()  # left behind by the kill ...
    assert in_use_text(path) is None  # ... but nobody holds it
    lock = WriterLock.acquire(path)
    lock.release()
    w = SessionWriter(path, ATTRS, n_joints=20)  # a new session may overwrite it
    w.close("completed")
    assert read_session(path).rows("trials") == 0


def test_simulate_force_never_truncates_a_file_in_use(tmp_path):
    path = tmp_path / "busy.h5"
    holder = WriterLock.acquire(path)  # held as a running session would
    path.write_bytes(b"precious")
    try:
        proc = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--trials", "2",
                               "--blocks", "1", "--out", str(path), "--force", "--quiet"],
                              capture_output=True, text=True, timeout=300)
    finally:
        holder.release()
    assert proc.returncode == 2
    assert proc.stderr.startswith("curriculum-console: error:") and "in use by pid" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert path.read_bytes() == b"precious"


def test_recover_command_line(tmp_path):
    path = killed_file(tmp_path)
    cli = [sys.executable, "-m", "console.cli"]
    out = subprocess.run([*cli, "inspect", str(path)], capture_output=True, text=True, timeout=120)
    assert "write flags still set" in out.stdout and "recover" in out.stdout
    out = subprocess.run([*cli, "recover", str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "running -> interrupted" in out.stdout
    out = subprocess.run([*cli, "recover", str(tmp_path / "none.h5")], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.startswith("curriculum-console: error:")


def test_a_damaged_chunk_hides_only_its_own_rows(tmp_path):
    path = tmp_path / "s.h5"
    w = SessionWriter(path, ATTRS, n_joints=20)
    t = np.arange(10000) * 0.01  # /stream chunks hold 4096 rows: 3 chunks
    w.append("stream", t=t, q=np.zeros((10000, 20)), x=np.zeros((10000, 2)), trial=np.full(10000, -1))
    w.close("completed")
    with h5py.File(path, "r") as f:
        offset = f["stream/t"].id.get_chunk_info(1).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 8] ^= 0xFF
    path.write_bytes(bytes(raw))
    d = read_session(path)
    got = d.tables["stream"]["t"]
    assert len(got) == 10000
    np.testing.assert_array_equal(got[:4096], t[:4096])
    np.testing.assert_array_equal(got[8192:], t[8192:])
    assert np.isnan(got[4096:8192]).all()
    assert any("stream/t: rows 4096-8191 are lost" in p for p in d.problems), d.problems
