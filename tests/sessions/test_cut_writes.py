"""A flush whose chunk write ``kill -9`` cut short: told from damage, its earlier rows kept.

The cut is made the way the kernel makes it: the chunk's bytes on disk are the new version up
to a cut point and the previous version after it (both versions taken from HDF5 itself).
"""
import shutil
import subprocess

import h5py
import numpy as np
import pytest

from sessions.cut_writes import fletcher32, fletcher_sums, is_unwritten, previous_rows, unwritten
from sessions.recovery import recover
from sessions.session_file import SessionWriter, read_session

ATTRS = {"participant": "P7", "curriculum": "random", "glove": "test", "seed": 3,
         "config_toml": "", "software_version": "0"}


def stream_rows(rng, n, t0, trial):
    return dict(t=t0 + np.arange(n) * 0.01, q=rng.normal(size=(n, 20)), x=rng.normal(size=(n, 2)),
                trial=np.full(n, trial))


def trial_row(k):
    return dict(trial=[k], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]], t_start=[float(k)],
                duration=[1.0], captured=[k % 2], re=[0.1 * (k + 1)], sot=[0.2], score=[90],
                interrupted=[0])


def write_then_cut(path, column, cut):
    """Two flushes (100 + 50 stream rows, trials 0 and 1), then the last write of ``column``'s
    first chunk cut after ``cut`` bytes; returns what the first flush wrote."""
    rng = np.random.default_rng(1)
    w = SessionWriter(path, ATTRS, n_joints=20)
    first = stream_rows(rng, 100, 0.0, 0)
    w.append("stream", **first)
    w.append("trials", **trial_row(0))
    w.flush()
    ds = w.f[column]
    offset = (0,) * ds.ndim
    _, before = ds.id.read_direct_chunk(offset)
    w.append("stream", **stream_rows(rng, 50, 1.0, 1))
    w.append("trials", **trial_row(1))
    w.flush()
    info = ds.id.get_chunk_info_by_coord(offset)
    w.f.close()  # no status set, as when killed
    w._lock.release()
    raw = bytearray(path.read_bytes())
    where = slice(info.byte_offset, info.byte_offset + info.size)
    after = bytes(raw[where])
    assert len(after) == len(before) and after != before  # rewritten in place, same size
    raw[where] = after[:cut] + before[cut:]
    path.write_bytes(bytes(raw))
    return first


def test_the_checksum_sums_are_hdf5s(tmp_path):
    with h5py.File(tmp_path / "c.h5", "w") as f:
        for dtype, data in (("f8", np.linspace(-3, 7, 999)), ("u1", np.arange(77) % 5),
                            ("i4", np.zeros(40, int)), ("u2", np.full(3, 65535))):
            ds = f.create_dataset(dtype, data=data, chunks=(len(data),), fletcher32=True)
            _, raw = ds.id.read_direct_chunk((0,))
            stored = int.from_bytes(raw[-4:], "little")
            assert fletcher32(raw[:-4]) == stored
            s1, s2 = fletcher_sums(raw[:-4])
            assert (stored & 0xFFFF) % 65535 == s1 and (stored >> 16) % 65535 == s2


@pytest.mark.parametrize("column, cut, refused", [
    ("stream/q", 100 * 80 + 4096 - 7, True),   # inside the rows of the cut flush, not on a row
    ("stream/q", 80 * 4096 - 100, True),       # every row written, the checksum not
    ("stream/t", 100 * 8 + 1, True),           # just past the earlier rows
    ("stream/t", 100 * 8, False),              # not a byte changed: the previous version
    ("trials/captured", 1, False),             # one-byte rows: the cut flush's row unreached
])
def test_a_cut_write_keeps_exactly_the_rows_flushed_before(tmp_path, column, cut, refused):
    path = tmp_path / "cut.h5"
    first = write_then_cut(path, column, cut)
    with h5py.File(path, "r") as f:
        if refused:
            with pytest.raises(OSError):
                f[column][()]  # HDF5 itself refuses the chunk: its checksum fails
        else:
            assert len(f[column]) == (150 if column.startswith("stream") else 2)
    d = read_session(path)
    group = column.split("/")[0]
    assert d.rows(group) == (100 if group == "stream" else 1)
    assert any(column in p and "cut off by a kill" in p for p in d.problems), d.problems
    assert any(f"/{group} columns have unequal lengths" in p for p in d.problems)
    np.testing.assert_array_equal(d.tables["stream"]["q"][:100], first["q"].astype("f4"))
    if group == "trials":
        assert list(d.tables["trials"]["captured"]) == [0]

    lines = recover(path, backup=False)
    assert any("mended" in line and column in line for line in lines), lines
    with h5py.File(path, "r") as f:
        values = f[column][()]  # the chunk's checksum holds again
    assert len(values) == (100 if group == "stream" else 1)
    assert read_session(path).problems == []
    if shutil.which("h5dump"):  # HDF5 1.10's own tool reads the mended chunk (CI installs it)
        out = subprocess.run(["h5dump", "-d", f"/{column}", str(path)], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr


def test_damage_in_the_last_chunk_is_still_damage(tmp_path):
    path = tmp_path / "flip.h5"
    write_then_cut(path, "stream/t", 10**6)  # no cut: the whole new version
    with h5py.File(path, "r") as f:
        offset = f["stream/t"].id.get_chunk_info(0).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 8 * 120 + 3] ^= 0x10  # one bit of row 120
    path.write_bytes(bytes(raw))
    d = read_session(path)
    assert any("stream/t: rows 0-149 are lost" in p for p in d.problems), d.problems
    assert np.isnan(d.tables["stream"]["t"]).all()


def test_previous_rows_finds_the_largest_matching_count():
    fill = np.full(64, unwritten("f8")).tobytes()
    data = np.arange(64, dtype="f8")
    old = np.concatenate([data[:10], np.full(54, unwritten("f8"))]).tobytes()
    stored = fletcher32(old)
    torn = data.tobytes()[:200] + old[200:]  # rows 0-24 new
    assert previous_rows(torn, fill, 8, stored, 64) == 10
    assert previous_rows(torn, fill, 8, stored ^ 1, 64) is None
    assert unwritten("i4") == -2**31 and unwritten("u1") == 255 and np.isnan(unwritten("f8"))
    assert not is_unwritten(np.array([np.nan, 0.0, -np.nan, np.inf])).any()  # NaNs we compute
