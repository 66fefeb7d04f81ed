"""Task performance statistics: SoT per trial per group, trials to SoT thresholds, and the
linear mixed models of the paper's Table 1 (statsmodels, REML, Bonferroni).

Choices (the paper is terse here):

- Groups are curricula, ordered random (control), heuristic (manual), snmpc, then any other
  name alphabetically. A contrast "A vs B" estimates mean(A) - mean(B); its two-tailed p-value
  tests a difference in either direction (the sign of the estimate tells which group is lower;
  the paper marks the reverse direction with a star).
- Bonferroni: within one row of the table (one response), over every pairwise contrast reported
  (3 for three groups; the paper's "two comparisons" were the two SNMPC contrasts).
- SoT values: ``sot ~ C(group) + trial`` with a random intercept per participant, REML; trial
  is the 1-based session trial number, so the group contrasts are adjusted for the common trend.
- Trials to a threshold: for each participant and ordered target pair, the first trial of that
  pair at which the mean SoT of that pair's last ``window`` trials (default 3) is below the
  threshold, counted as its 1-based session trial number (``count="session"``, default) or as
  the number of trials of that pair so far (``count="pair"``); pairs that never get there are
  left out (and counted). Model ``trials ~ C(group)`` with a random intercept per participant
  (repeated over target pairs), REML.
- 95 % intervals of the mean curves: Student t over participants (:func:`core.intervals.mean_ci`).
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from core.intervals import mean_ci
from sessions.analysis.data import Participant

THRESHOLDS = (0.24, 0.29, 0.34, 0.39)  #: the paper's SoT thresholds
WINDOW = 3  #: trials of a pair averaged before comparing with a threshold
KNOWN_ORDER = ("random", "heuristic", "snmpc")


def group_order(groups) -> list[str]:
    """Curricula in the paper's order (control, manual, SNMPC), then the rest alphabetically."""
    groups = set(groups)
    return [g for g in KNOWN_ORDER if g in groups] + sorted(groups - set(KNOWN_ORDER))


def trial_frame(participants: list[Participant]):
    """One row per trial: participant, group, trial (1-based), block (0-based), pair, sot, re."""
    import pandas as pd

    rows = [{"participant": p.name, "group": p.group, "trial": t.index + 1, "block": t.block,
             "pair": t.pair, "sot": t.sot, "re": t.re} for p in participants for t in p.trials]
    return pd.DataFrame(rows)


def curves(frame, value: str = "sot"):
    """Per group and trial: mean of ``value`` over participants, its 95 % t interval and n."""
    import pandas as pd

    rows = []
    for (group, trial), cell in frame.groupby(["group", "trial"], sort=False):
        mean, half = mean_ci(cell[value].to_numpy())
        rows.append({"group": group, "trial": int(trial), "mean": mean, "ci_lo": mean - half, "ci_hi": mean + half,
                     "n": int(cell[value].notna().sum())})
    out = pd.DataFrame(rows)
    order = {g: i for i, g in enumerate(group_order(out["group"]))}
    return out.sort_values(["group", "trial"], key=lambda s: s.map(order) if s.name == "group" else s,
                           ignore_index=True)


def trials_to_sot_threshold(trial_numbers: np.ndarray, sot: np.ndarray, threshold: float,
                        window: int = WINDOW) -> float:
    """Session trial number at which the mean SoT of the last ``window`` trials (of one pair, in
    order) first falls below ``threshold``; NaN if it never does (the studies' FME criterion is
    :func:`sessions.study.trials_to_fme_threshold`)."""
    sot = np.asarray(sot, dtype=float)
    if len(sot) < window:
        return math.nan
    run = np.convolve(sot, np.ones(window) / window, mode="valid")  # run[i] ends at trial i+window-1
    below = np.flatnonzero(run < threshold)
    return float(np.asarray(trial_numbers)[below[0] + window - 1]) if len(below) else math.nan


COUNTS = ("session", "pair")


def threshold_frame(frame, thresholds=THRESHOLDS, window: int = WINDOW, count: str = "session"):
    """One row per participant x ordered target pair x threshold: trials to reach it (NaN: never),
    as session trial numbers (``count="session"``) or the pair's own trials (``"pair"``)."""
    import pandas as pd

    if count not in COUNTS:
        raise ValueError(f"count must be one of {COUNTS}")
    rows = []
    for (part, group, pair), cell in frame.sort_values("trial").groupby(["participant", "group", "pair"]):
        numbers = cell["trial"].to_numpy() if count == "session" else np.arange(1, len(cell) + 1)
        for th in thresholds:
            rows.append({"participant": part, "group": group, "pair": pair, "threshold": th,
                         "trials": trials_to_sot_threshold(numbers, cell["sot"].to_numpy(), th, window)})
    return pd.DataFrame(rows)


def contrast_pairs(groups) -> list[tuple[str, str]]:
    """Pairwise contrasts (A, B) = "A vs B", later groups against earlier ones, as in Table 1:
    snmpc vs random, snmpc vs heuristic, heuristic vs random."""
    order = group_order(groups)
    return [(order[j], order[i]) for j in range(len(order) - 1, 0, -1) for i in range(j)]


def lmm_contrasts(frame, response: str, covariates: str = "", label: str = "") -> list[dict]:
    """Fit ``response ~ C(group) [+ covariates]`` with a random intercept per participant (REML)
    and test every pairwise group contrast (two-tailed Wald z, Bonferroni within the family).

    Returns one row per contrast: label, contrast, estimate, ci_lo, ci_hi, p, p_bonferroni,
    n_obs, n_participants, note. A model that cannot be fitted gives rows with NaN and the
    reason in ``note`` instead of an exception.
    """
    import statsmodels.formula.api as smf
    from statsmodels.stats.multitest import multipletests

    data = frame.dropna(subset=[response])
    groups = group_order(data["group"].unique())
    pairs = contrast_pairs(groups)
    base = {"label": label or response, "n_obs": int(len(data)),
            "n_participants": int(data["participant"].nunique())}
    if len(groups) < 2:
        return []
    ref = groups[0]
    term = f"C(group, Treatment(reference={ref!r}))"
    formula = f"{response} ~ {term}" + (f" + {covariates}" if covariates else "")
    note = ""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = smf.mixedlm(formula, data, groups=data["participant"]).fit(reml=True)
        msgs = sorted({str(w.message).split("\n")[0] for w in caught
                       if "converge" in str(w.message).lower() or "singular" in str(w.message).lower()
                       or "boundary" in str(w.message).lower()})
        note = "; ".join(msgs)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return [{**base, "contrast": f"{a} vs {b}", "estimate": math.nan, "ci_lo": math.nan,
                 "ci_hi": math.nan, "p": math.nan, "p_bonferroni": math.nan,
                 "note": f"not estimable: {exc}"} for a, b in pairs]
    names = list(result.fe_params.index)

    def coef(g):
        v = np.zeros(len(names))
        if g != ref:
            v[names.index(f"{term}[T.{g}]")] = 1.0
        return v

    rows, pvals = [], []
    for a, b in pairs:
        tt = result.t_test((coef(a) - coef(b))[None, :])
        lo, hi = np.asarray(tt.conf_int()).ravel()[:2]
        p = float(np.asarray(tt.pvalue).ravel()[0])
        pvals.append(p)
        rows.append({**base, "contrast": f"{a} vs {b}", "estimate": float(np.asarray(tt.effect).ravel()[0]),
                     "ci_lo": float(lo), "ci_hi": float(hi), "p": p, "note": note})
    finite = np.isfinite(pvals)
    adj = np.full(len(pvals), math.nan)
    if finite.any():
        adj[finite] = multipletests(np.asarray(pvals)[finite], method="bonferroni")[1]
    for r, pa in zip(rows, adj):
        r["p_bonferroni"] = float(pa)
    return rows


def table1(frame, thresholds_frame) -> list[dict]:
    """The rows of Table 1: SoT values across trials, then each SoT threshold."""
    rows = lmm_contrasts(frame, "sot", covariates="trial", label="SoT values")
    for th, cell in thresholds_frame.groupby("threshold"):
        rows += lmm_contrasts(cell, "trials", label=f"SoT threshold {th:g}")
    return rows
