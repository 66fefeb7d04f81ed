"""``analyze`` end to end: session files written here with known joint trajectories, the
command's UCM tables checked against hand-computed values; the report, figures and errors."""
import csv

import numpy as np
import pytest

from console.cli import main
from core.game import TARGETS
from sessions.session_file import SessionWriter
from tests.conftest import DATA

pytest.importorskip("pandas", reason="the stats extra (pandas, statsmodels) is not installed")
pytest.importorskip("statsmodels", reason="the stats extra (pandas, statsmodels) is not installed")

# C reads joints 1 and 2 (task space, 2 DoF); joints 3..5 are the UCM (3 DoF)
C5 = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0]])
PHI5 = np.eye(4, 5)
# pair 2->0: three constant postures; mean 0; ORT squares 2 / (2 x 3), UCM squares 10 / (3 x 3)
PAIR_A = [(1.0, 0, 2, 0, 0), (-1.0, 0, 0, 1, 0), (0.0, 0, -2, -1, 0)]
# pair 0->2: two postures; mean (0,0,0,0,2); ORT 2 / (2 x 2) = 1/2, UCM 2 / (3 x 2) = 1/3
PAIR_B = [(0.0, 1, 0, 0, 3), (0.0, -1, 0, 0, 1)]
FRAC_A, FRAC_B = (10 / 9) / (10 / 9 + 1 / 3), (1 / 3) / (1 / 3 + 1 / 2)


def write_session(path, curriculum, trials, participant="T", scale=1.0):
    """A session file whose trials are (block, start, target, q rows (T, 5), sot, interrupted)."""
    w = SessionWriter(path, {"participant": participant, "curriculum": curriculum, "glove": "test",
                             "seed": 1, "config_toml": "", "software_version": "0"}, n_joints=5)
    w.write_fixed("calibration/C", C5)
    w.write_fixed("calibration/Phi", PHI5)
    w.write_fixed("calibration/W", np.eye(2, 4))
    t0, k = 0.0, 0
    for block, start, target, q, sot, interrupted in trials:
        q = np.asarray(q, dtype=float) * scale
        n = len(q)
        t = t0 + np.arange(n) * 0.01
        x = q @ C5.T + 2.5
        w.append("stream", t=t, q=q, x=x, trial=np.full(n, k))
        w.append("trials", trial=[k], block=[block], target=TARGETS[target][None], start=TARGETS[start][None],
                 t_start=[t[0]], duration=[t[-1] - t[0]], captured=[1], re=[0.1], sot=[sot], score=[80],
                 interrupted=[int(interrupted)])
        t0 = t[-1] + 0.5
        if not interrupted:
            k += 1
    w.close("completed")


def hand_case_trials(offset=0.0):
    """Blocks 0 (phase 1) and 3 (phase 2), the two pairs above, each trial held for 30 samples;
    an interrupted attempt with wild angles before the first trial (it must be left out)."""
    out = [(0, 2, 0, np.full((12, 5), 50.0), 0.9, True)]
    for block in (0, 3):
        for v in PAIR_A:
            out.append((block, 2, 0, np.tile(v, (30, 1)), 0.3 - offset, False))
        for v in PAIR_B:
            out.append((block, 0, 2, np.tile(v, (30, 1)), 0.2 - offset, False))
    return out


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_analyze_reports_the_hand_computed_ucm_numbers(tmp_path):
    files = []
    for i, (curr, off) in enumerate([("random", 0.0), ("random", 0.01), ("snmpc", 0.05), ("snmpc", 0.06)]):
        files.append(tmp_path / f"s{i}.h5")
        write_session(files[-1], curr, hand_case_trials(off), participant=f"P{i}")
    out = tmp_path / "report"
    assert main(["analyze", *map(str, files), "--out", str(out), "--grid", "21", "--window", "1"]) == 0
    pairs = read_csv(out / "ucm_pairs.csv")
    assert len(pairs) == 4 * 2 * 2  # participants x phases x pairs
    for r in pairs:
        if r["pair"] == "2->0":
            assert int(r["n_trials"]) == 3  # the interrupted attempt is not a trial
            assert float(r["v_ort"]) == pytest.approx(1 / 3)
            assert float(r["v_ucm"]) == pytest.approx(10 / 9)
            assert float(r["fraction"]) == pytest.approx(FRAC_A)
        else:
            assert r["pair"] == "0->2" and int(r["n_trials"]) == 2
            assert float(r["v_ort"]) == pytest.approx(1 / 2)
            assert float(r["v_ucm"]) == pytest.approx(1 / 3)
            assert float(r["fraction"]) == pytest.approx(FRAC_B)
    totals = read_csv(out / "ucm_totals.csv")
    assert len(totals) == 8
    for r in totals:
        assert float(r["total_fraction"]) == pytest.approx((FRAC_A + FRAC_B) / 2)
    curves = read_csv(out / "ucm_curves.csv")
    assert {(r["group"], r["phase"]) for r in curves} == {("random", "1"), ("random", "2"),
                                                        ("snmpc", "1"), ("snmpc", "2")}
    assert all(float(r["mean"]) == pytest.approx((FRAC_A + FRAC_B) / 2) for r in curves)
    # trials to a threshold: SoT of pair 2->0 is 0.3 - offset, reached at its first trial (trial 1)
    th = read_csv(out / "thresholds.csv")
    p2 = [r for r in th if r["participant"] == "P2" and r["pair"] == "2->0"]
    assert {r["threshold"]: r["trials"] for r in p2} == {"0.24": "", "0.29": "1.0", "0.34": "1.0", "0.39": "1.0"}
    report = (out / "report.md").read_text()
    assert "![Figure 4](figure4.png)" in report and "snmpc vs random" in report
    assert "Phase x group mixed ANOVA" in report
    for fig in ("figure3.png", "figure4.png"):
        assert (out / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = read_csv(out / "table1.csv")
    sot_row = next(r for r in table if r["label"] == "SoT values" and r["contrast"] == "snmpc vs random")
    # the SoT of the snmpc sessions is 0.05 (0.06) lower in every trial than random's 0 (0.01)
    assert float(sot_row["estimate"]) == pytest.approx(-0.05, abs=1e-6)


def test_a_scaled_posture_set_has_the_same_fraction_and_scaled_variances(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    write_session(a, "random", hand_case_trials(), participant="A")
    write_session(b, "random", hand_case_trials(), participant="B", scale=3.0)
    out = tmp_path / "r"
    assert main(["analyze", str(a), str(b), "--out", str(out), "--grid", "5"]) == 0
    rows = {(r["participant"], r["phase"], r["pair"]): r for r in read_csv(out / "ucm_pairs.csv")}
    ra, rb = rows[("A", "1", "2->0")], rows[("B", "1", "2->0")]
    assert float(rb["v_ucm"]) == pytest.approx(9 * float(ra["v_ucm"]))
    assert float(rb["fraction"]) == pytest.approx(float(ra["fraction"]))
    assert "only one group" in (out / "report.md").read_text()


def test_analyze_reads_the_public_mat_data(tmp_path):
    if not DATA.exists():
        pytest.skip(f"real data not found at {DATA}")
    out = tmp_path / "real"
    assert main(["analyze", str(DATA), "--out", str(out), "--grid", "101"]) == 0
    trials = read_csv(out / "trials.csv")
    assert len(trials) == 480 and {r["group"] for r in trials} == {"random"}
    pairs = read_csv(out / "ucm_pairs.csv")
    # 12 ordered pairs, all played in both phases (16 to 64 times in the session)
    assert len(pairs) == 24
    assert all(0.0 < float(r["fraction"]) < 1.0 for r in pairs)


def test_mistakes_are_one_line(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not exist" in err
    (tmp_path / "afile").write_text("x")
    assert main(["analyze", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "afile")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["analyze", "x.h5", "--out", str(tmp_path / "o"), "--thresholds", "a,b"]) == 2
    assert "--thresholds" in capsys.readouterr().err


def test_a_missing_stats_extra_is_one_clear_line(monkeypatch, tmp_path, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "statsmodels", None)  # as if it were not installed
    assert main(["analyze", "x.h5", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip() == (
        "curriculum-console: error: analyze needs the stats extra: pip install curriculum-console[stats]")
