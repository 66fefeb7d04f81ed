"""The oracle bound (``leverage``) and the misalignment sweep of ``study --rotations``."""
import csv
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from core.model import fme_synergy, misaligned_w_hat
from sessions.leverage import Learner, PlannerResult, oracle_gain, summary_rows, trials_to_threshold
from sessions.resources import load_preset

W = np.array([[0.0, 1, 0, 0], [0, 0, 1, 0]])
D = np.array([15.2, 8.4, 3.2, 1.7])  # squared synergy norms of the size the ASL calibration gives


def learner(rotation_deg, **params):
    p = load_preset("default").params
    arr = p.as_array()
    for i, name in enumerate(["gamma", "eta", "mu", "k_P", "sigma_u", "sigma_q"]):
        arr[i] = params.get(name, arr[i])
    return Learner("test", arr, W, D, fme_synergy(W, D), np.zeros((2, 2)), misaligned_w_hat(W, rotation_deg))


def test_a_learner_already_below_the_threshold_needs_one_trial_and_one_that_cannot_learn_never_gets_there():
    assert trials_to_threshold(learner(0.0), (1, 4), seed=1, trials=5, threshold=0.2) == 1
    assert trials_to_threshold(learner(90.0, gamma=0.0), None, seed=1, trials=12, threshold=0.2) == 13


def test_the_oracle_beats_random_on_a_misaligned_learner():
    """With the true state known, a greedy one-step search takes fewer trials to FME 0.5 than
    random targets on the same seeds (a misalignment of 90 degrees: the order matters)."""
    fast = learner(90.0, gamma=0.6)
    rnd = [trials_to_threshold(fast, None, s, 200, 0.5) for s in range(1, 7)]
    orc = [trials_to_threshold(fast, (1, 4), s, 200, 0.5) for s in range(1, 7)]
    assert max(rnd) <= 200 and np.mean(orc) < np.mean(rnd)


def test_the_summary_gives_t_intervals_and_gains_against_random():
    results = [PlannerResult("random", np.array([100, 120, 110, 130])),
               PlannerResult("oracle P=1", np.array([80, 90, 85, 95])),
               PlannerResult("oracle P=2", np.array([90, 100, 95, 481]))]
    rows = summary_rows(results, trials=480)
    by = {r["planner"]: r for r in rows}
    assert by["random"]["trials_mean"] == 115 and by["oracle P=1"]["gain_vs_random"] == pytest.approx(1 - 87.5 / 115)
    half = stats.t.ppf(0.975, 3) * np.std([80, 90, 85, 95], ddof=1) / 2
    assert by["oracle P=1"]["trials_ci95"] == pytest.approx(half)
    assert by["oracle P=2"]["reached"] == 3 and by["oracle P=1"]["reached"] == 4
    assert by["oracle P=1"]["bound"] and not by["oracle P=2"]["bound"] and not by["random"]["bound"]
    assert oracle_gain(rows) == pytest.approx(1 - 87.5 / 115)


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


def test_the_leverage_command_writes_its_table_and_figure(tmp_path):
    res = cli("leverage", "--model", "default", "--runs", "2", "--trials", "40", "--threshold", "0.9",
              "--planners", "random,oracle P=1", "--out", str(tmp_path / "lev"), "--quiet")
    assert res.returncode == 0, res.stderr
    rows = list(csv.DictReader(open(tmp_path / "lev" / "leverage.csv")))
    assert [r["planner"] for r in rows] == ["random", "oracle P=1"]
    rnd, orc = (float(r["trials_mean"]) for r in rows)
    assert float(rows[1]["gain_vs_random"]) == pytest.approx(1 - orc / rnd)
    assert (tmp_path / "lev" / "leverage.png").stat().st_size > 5000
    assert "FME at the start 1.414" in res.stdout and "oracle bound: at most" in res.stdout


@pytest.mark.parametrize("args, words", [
    (["leverage", "--model", "nobody"], ["unknown model preset 'nobody'"]),
    (["leverage", "--runs", "0"], ["--runs must be at least 1"]),
    (["leverage", "--planners", "oracle P=1"], ["--planners must include random"]),
    (["leverage", "--threshold", "1.5"], ["--threshold"]),
    (["leverage", "--calibration", "missing.mat"], ["missing.mat does not exist"]),
    (["study", "--rotations", "0,200"], ["--rotations must lie from -180 to 180", "200"]),
    (["study", "--rotations", "ninety"], ["--rotations must be a comma-separated list"]),
    (["study", "--runs", "0"], ["--runs must be at least 1"]),
    (["study", "--model", "nobody", "--rotations", "30"], ["unknown model preset 'nobody'"]),
])
def test_bad_arguments_are_one_line(tmp_path, args, words):
    res = cli(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("curriculum-console: error:"), res.stderr
    assert all(w in lines[0] for w in words), lines[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.csv"))


def test_the_misalignment_sweep_gives_one_row_per_theta(tmp_path):
    out = tmp_path / "sweep"
    res = cli("study", "--curricula", "random", "--rotations", "0,60", "--runs", "2", "--trials", "30",
              "--threshold", "0.9", "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [float(r["theta_deg"]) for r in rows] == [0.0, 60.0]
    # FME at the start |1 - e^(i theta)|: 0 and 1 (the part of C outside Phi is zero here)
    assert float(rows[0]["fme_start"]) == pytest.approx(0.0, abs=1e-9)
    assert float(rows[1]["fme_start"]) == pytest.approx(1.0, rel=1e-6)
    assert float(rows[0]["random trials"]) == 1.0  # already below the threshold after trial 1
    assert np.isfinite(float(rows[1]["oracle_gain"]))
    preset = load_preset(str(out / "presets" / "default-rot60.toml"))
    assert preset.initial.rotation_deg == 60 and preset.params == load_preset("default").params
    assert (out / "sweep.png").stat().st_size > 5000
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert {r["group"] for r in summary} == {"theta=0 random", "theta=60 random"}


def test_leverage_on_the_public_participants_mapping(tmp_path):
    """--calibration FILE.mat: the learner on that participant's C and Phi; the FME at the start
    is the misaligned W_hat(0)'s on that C (independently: ||C - R(90) W Phi||_2 / ||C||_2,
    W = C pinv(Phi)), which counts the part of C outside Phi too."""
    from tests.conftest import DATA

    if not DATA.exists():
        pytest.skip(f"the public participant's data is not at {DATA}")
    from scipy.io import loadmat

    d = loadmat(DATA, squeeze_me=True, struct_as_record=False)["data_save"]
    C, phi = np.asarray(d.C, float), np.asarray(d.Phi, float)
    W = C @ np.linalg.pinv(phi)
    expected = np.linalg.norm(C - misaligned_w_hat(W, 90.0) @ phi, 2) / np.linalg.norm(C, 2)
    res = cli("leverage", "--calibration", str(DATA), "--runs", "1", "--trials", "5", "--threshold", "0.5",
              "--planners", "random,oracle P=1", "--out", str(tmp_path / "lev"), "--quiet")
    assert res.returncode == 0, res.stderr
    assert f"FME at the start {expected:.3f}" in res.stdout
    rows = list(csv.DictReader(open(tmp_path / "lev" / "leverage.csv")))
    assert [r["reached"] for r in rows] == ["0", "0"]  # the floor of this C is above 0.5
