"""SoT statistics: trials to a threshold, the t intervals and the mixed-model contrasts against
independent computations."""
import math

import numpy as np
import pytest

pd = pytest.importorskip("pandas", reason="the stats extra (pandas, statsmodels) is not installed")
pytest.importorskip("statsmodels", reason="the stats extra (pandas, statsmodels) is not installed")

from core.intervals import mean_ci  # noqa: E402
from sessions.analysis import stats  # noqa: E402


def test_trials_to_threshold_uses_the_moving_mean_of_the_pairs_trials():
    trials = np.array([3, 7, 8, 15, 20, 31])
    sot = np.array([0.5, 0.3, 0.2, 0.25, 0.1, 0.4])
    # moving means of 3: (0.333, 0.25, 0.183, 0.25) ending at trials 8, 15, 20, 31
    assert stats.trials_to_sot_threshold(trials, sot, 0.24, window=3) == 20
    assert stats.trials_to_sot_threshold(trials, sot, 0.26, window=3) == 15
    assert stats.trials_to_sot_threshold(trials, sot, 0.26, window=1) == 8
    assert math.isnan(stats.trials_to_sot_threshold(trials, sot, 0.1, window=3))
    assert math.isnan(stats.trials_to_sot_threshold(trials[:2], sot[:2], 0.9, window=3))  # too few trials


def test_threshold_frame_is_per_participant_and_ordered_pair():
    frame = pd.DataFrame({"participant": ["a"] * 4 + ["b"] * 2, "group": ["random"] * 4 + ["snmpc"] * 2,
                          "trial": [1, 2, 3, 4, 1, 2], "pair": ["2->0", "0->2", "2->0", "0->2", "2->0", "2->0"],
                          "sot": [0.5, 0.1, 0.2, 0.5, 0.3, 0.2]})
    th = stats.threshold_frame(frame, thresholds=(0.25,), window=1)
    got = {(r.participant, r.pair): r.trials for r in th.itertuples()}
    assert got[("a", "2->0")] == 3 and math.isnan(got[("a", "0->2")]) is False and got[("a", "0->2")] == 2
    assert got[("b", "2->0")] == 2


def test_mean_ci_is_the_student_t_interval():
    v = np.array([1.0, 2.0, 4.0, 7.0])
    mean, half_width = mean_ci(v)
    lo, hi = mean - half_width, mean + half_width
    half = 3.182446305284263 * np.std(v, ddof=1) / 2  # t(0.975, 3)
    assert mean == pytest.approx(3.5) and lo == pytest.approx(3.5 - half) and hi == pytest.approx(3.5 + half)


def test_contrasts_are_in_the_papers_order():
    assert stats.contrast_pairs(["snmpc", "random", "heuristic"]) == [
        ("snmpc", "random"), ("snmpc", "heuristic"), ("heuristic", "random")]


def test_lmm_contrast_of_a_balanced_design_is_the_t_test_on_participant_means():
    from scipy import stats as sps

    # balanced random-intercept design: REML's group contrast equals the difference of group means,
    # and its standard error the pooled two-sample one on participant means (z instead of t)
    rng = np.random.default_rng(11)
    rows = []
    means = {"random": 0.30, "snmpc": 0.22}
    for g, mu in means.items():
        for i in range(8):
            u = rng.normal(0, 0.04)
            for k in range(12):
                rows.append({"participant": f"{g}{i}", "group": g, "trial": k + 1,
                             "sot": mu + u + rng.normal(0, 0.05)})
    frame = pd.DataFrame(rows)
    (row,) = stats.lmm_contrasts(frame, "sot")
    pm = frame.groupby(["group", "participant"])["sot"].mean()
    a, b = pm["snmpc"].to_numpy(), pm["random"].to_numpy()
    diff = a.mean() - b.mean()
    pooled = np.sqrt(((len(a) - 1) * a.var(ddof=1) + (len(b) - 1) * b.var(ddof=1)) / (len(a) + len(b) - 2))
    se = pooled * np.sqrt(1 / len(a) + 1 / len(b))
    assert row["contrast"] == "snmpc vs random"
    assert row["estimate"] == pytest.approx(diff, rel=1e-6)
    assert row["p"] == pytest.approx(2 * sps.norm.sf(abs(diff / se)), rel=1e-4)
    assert row["p_bonferroni"] == pytest.approx(row["p"])  # a single contrast: m = 1
    assert row["ci_lo"] < diff < row["ci_hi"]


def test_bonferroni_multiplies_by_the_number_of_contrasts():
    rng = np.random.default_rng(2)
    rows = [{"participant": f"{g}{i}", "group": g, "trial": 1, "sot": m + rng.normal(0, 0.02) + 0.01 * k}
            for g, m in (("random", 0.3), ("heuristic", 0.28), ("snmpc", 0.24))
            for i in range(6) for k in range(5)]
    out = stats.lmm_contrasts(pd.DataFrame(rows), "sot")
    assert [r["contrast"] for r in out] == ["snmpc vs random", "snmpc vs heuristic", "heuristic vs random"]
    for r in out:
        assert r["p_bonferroni"] == pytest.approx(min(1.0, 3 * r["p"]))
    assert out[0]["estimate"] < 0  # SNMPC is lower


def test_trials_to_threshold_can_count_the_pairs_own_trials():
    frame = pd.DataFrame({"participant": ["a"] * 5, "group": ["random"] * 5, "trial": [1, 5, 9, 20, 30],
                          "pair": ["2->0", "0->2", "2->0", "0->2", "2->0"], "sot": [0.5, 0.4, 0.3, 0.1, 0.1]})
    th = stats.threshold_frame(frame, thresholds=(0.2,), window=1, count="pair")
    got = {r.pair: r.trials for r in th.itertuples()}
    assert got == {"2->0": 3.0, "0->2": 2.0}  # 3rd trial of 2->0 (session trial 30), 2nd of 0->2 (trial 20)
    session = stats.threshold_frame(frame, thresholds=(0.2,), window=1)
    assert {r.pair: r.trials for r in session.itertuples()} == {"2->0": 30.0, "0->2": 20.0}
