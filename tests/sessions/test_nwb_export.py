"""NWB export: read back with pynwb against the session file, and checked by the NWB inspector."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from console.cli import main
from tests.conftest import trials_written
from sessions.session_file import read_session

pynwb = pytest.importorskip("pynwb", reason="the nwb extra is not installed: pip install -e .[nwb]")
nwbinspector = pytest.importorskip("nwbinspector", reason="nwbinspector (extra nwb) is not installed")


def serious_findings(path):
    """The inspector's messages that are errors (anything above a best-practice suggestion)."""
    from nwbinspector import Importance, inspect_nwbfile

    return [f"{m.importance.name}: {m.check_function_name}: {m.message}"
            for m in inspect_nwbfile(nwbfile_path=str(path))
            if m.importance in (Importance.ERROR, Importance.CRITICAL, Importance.BEST_PRACTICE_VIOLATION)]


def times_of(series):
    if series.timestamps is not None:
        return np.asarray(series.timestamps[:])
    return series.starting_time + np.arange(series.data.shape[0]) / series.rate


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("nwb") / "s.h5"
    assert main(["simulate", "--trials", "12", "--blocks", "2", "--seed", "4", "--out", str(path),
                 "--quiet", "--force"]) == 0
    return path


def test_full_session_round_trip(session_file, tmp_path, capsys):
    out = tmp_path / "s.nwb"
    assert main(["export", str(session_file), "--nwb", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    d = read_session(session_file)
    st, tr = d.tables["stream"], d.tables["trials"]
    t0 = st["t"][0]
    with pynwb.NWBHDF5IO(str(out), "r") as io:
        nwb = io.read()
        assert nwb.subject.subject_id == d.attrs["participant"] and nwb.subject.species == "Homo sapiens"
        assert nwb.subject.age == "P18Y/"
        q = nwb.acquisition["joint_angles"]
        assert q.unit == "radians" and q.data.shape == st["q"].shape
        np.testing.assert_array_equal(q.data[:], st["q"])
        np.testing.assert_allclose(times_of(q), st["t"] - t0, atol=1e-9)
        np.testing.assert_array_equal(nwb.acquisition["cursor"].data[:], st["x"])
        np.testing.assert_array_equal(nwb.acquisition["trial_index"].data[:], st["trial"])
        trials = nwb.trials.to_dataframe()
        assert len(trials) == d.rows("trials") == 12
        np.testing.assert_array_equal(trials["re"], tr["re"])
        np.testing.assert_array_equal(trials["sot"], tr["sot"])
        np.testing.assert_array_equal(trials["score"], tr["score"])
        np.testing.assert_array_equal(trials[["target_x", "target_y"]].to_numpy(), tr["target"])
        np.testing.assert_allclose(trials["start_time"], tr["t_start"] - t0)
        np.testing.assert_allclose(trials["stop_time"] - trials["start_time"], tr["duration"])
        est = nwb.processing["estimation"]["estimates"]
        np.testing.assert_array_equal(est["fme_mean"].data[:], d.tables["estimates"]["fme_mean"])
        np.testing.assert_array_equal(est["w_hat_mean"].data[:], d.tables["estimates"]["w_hat_mean"])
        np.testing.assert_array_equal(nwb.processing["estimation"]["truth"]["fme"].data[:],
                                      d.tables["truth"]["fme"])
        dec = nwb.processing["curriculum"]["decisions"]
        np.testing.assert_array_equal(dec["chosen"].data[:], d.tables["decisions"]["chosen"])
        cal = nwb.processing["calibration"]
        np.testing.assert_array_equal(cal["mapping"]["C"].data[:], d.fixed["calibration/C"])
        np.testing.assert_array_equal(cal["synergies"]["phi"].data[:], d.fixed["calibration/Phi"])
        assert len(cal["posture_samples"]) == d.rows("calibration")
        assert d.attrs["config_toml"] in nwb.notes and nwb.protocol.startswith("curriculum random")
    assert serious_findings(out) == []


@pytest.mark.slow
def test_interrupted_session_exports_what_it_holds(tmp_path):
    """A simulate process killed with SIGKILL after a few trials: the export holds exactly them."""
    path = tmp_path / "killed.h5"
    proc = subprocess.Popen([sys.executable, "-m", "console.cli", "simulate", "--trials", "240",
                             "--seed", "5", "--out", str(path), "--quiet", "--force"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if trials_written(path) >= 3:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    d = read_session(path)
    assert d.attrs["status"] == "running"
    out = tmp_path / "killed.nwb"
    assert main(["export", str(path), "--nwb", str(out)]) == 0
    with pynwb.NWBHDF5IO(str(out), "r") as io:
        nwb = io.read()
        assert nwb.session_description.startswith("interrupted session")
        assert len(nwb.trials) == d.rows("trials")
        np.testing.assert_array_equal(nwb.trials["re"].data[:], d.tables["trials"]["re"])
        assert nwb.acquisition["joint_angles"].data.shape[0] == d.rows("stream")
    assert serious_findings(out) == []


def test_public_participant(real_session, tmp_path):
    from tests.conftest import DATA
    from core.game import TARGETS, reach_error

    out = tmp_path / "s01.nwb"
    assert main(["export", str(DATA), "--nwb", str(out), "--age", "P30Y/P40Y"]) == 0
    grid = np.atleast_2d(real_session.data_all)
    with pynwb.NWBHDF5IO(str(out), "r") as io:
        nwb = io.read()
        assert nwb.subject.age == "P30Y/P40Y"
        assert nwb.session_start_time.year == 2023  # the MAT-file header's creation date
        trials = nwb.trials.to_dataframe()
        assert len(trials) == grid.size == 480
        q = nwb.acquisition["joint_angles"]
        t = times_of(q)
        assert q.data.shape[1] == 19 and np.all(np.diff(t) >= 0)
        k = 61  # block 1, trial 1
        tr = grid[1, 1]
        rows = nwb.acquisition["trial_index"].data[:] == k
        np.testing.assert_array_equal(q.data[rows], np.asarray(tr.q).T)
        x = np.asarray(tr.x).T
        np.testing.assert_array_equal(nwb.acquisition["cursor"].data[rows], x)
        assert trials["re"][k] == pytest.approx(reach_error(tr.time - tr.time[0], x, tr.endPt))
        assert (trials["target_x"][k], trials["target_y"][k]) == tuple(tr.endPt)
        assert trials["block"][k] == 1 and tuple(tr.endPt) in {tuple(p) for p in TARGETS}
        np.testing.assert_allclose(nwb.processing["calibration"]["mapping"]["C"].data[:], real_session.C)
    assert serious_findings(out) == []


def test_mistakes_give_one_line(session_file, tmp_path, capsys, monkeypatch):
    assert main(["export", str(tmp_path / "nope.h5"), "--nwb", str(tmp_path / "o.nwb")]) == 2
    assert capsys.readouterr().err.startswith("curriculum-console: error: ")
    assert main(["export", str(session_file), "--nwb", str(tmp_path / "o.nwb"), "--age", "27"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ISO 8601" in err and not (tmp_path / "o.nwb").exists()
    monkeypatch.setitem(sys.modules, "pynwb", None)  # as if the extra were not installed
    assert main(["export", str(session_file), "--nwb", str(tmp_path / "o.nwb")]) == 2
    assert capsys.readouterr().err == ("curriculum-console: error: export --nwb needs the nwb extra: "
                                       "pip install curriculum-console[nwb]\n")
