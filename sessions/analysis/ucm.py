"""Uncontrolled Manifold (UCM) analysis of trial-to-trial joint variability, as in the paper's Methods.

Joint angles q (n, rad) are the elemental variables, the cursor the performance variable, and
the mapping C (2 x n, game units per rad) the Jacobian between them. For one participant, one
phase and one target pair:

1. every trial's joint trajectory is time-normalised: resampled by linear interpolation at
   ``grid`` points of normalised time tau = (t - t_0) / (t_end - t_0) in [0, 1] (the paper's
   0.1 % increments are ``grid = 1001``);
2. at every tau the deviations from the mean trajectory over the N trials, ``dev_i``, are
   projected on the null space of C (the UCM, n - 2 dimensions) and on its orthogonal
   complement (the row space of C, 2 dimensions);
3. ``V_UCM = sum_i |P_UCM dev_i|^2 / ((n - 2) N)`` and ``V_ORT = sum_i |P_ORT dev_i|^2 / (2 N)``
   (rad^2 per degree of freedom), and the fraction ``F_UCM = V_UCM / (V_UCM + V_ORT)``, so that
   the task-space fraction is ``1 - F_UCM`` as in the paper.

A participant's curve for a phase is the mean of ``F_UCM`` over its target pairs (pairs with
fewer than ``min_trials`` trials in the phase are left out); its "total" fraction for the phase
is the mean of that curve over normalised time. Phase 1 = blocks 1-3, phase 2 = blocks 4-6
(0-based blocks 0-2 and 3-5). The bases come from :func:`scipy.linalg.null_space` and
:func:`scipy.linalg.orth`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sessions.analysis.data import Participant, Trial, unique_times

PHASES = {1: (0, 1, 2), 2: (3, 4, 5)}  #: phase -> 0-based blocks
GRID = 1001  #: 0.1 % increments of normalised time
MIN_TRIALS = 2  #: fewest trials of a pair in a phase for its variability to count


@dataclass
class UCMResult:
    """Variance per degree of freedom along normalised time ``tau`` (grid,): ``v_ucm``,
    ``v_ort`` (rad^2), ``fraction`` = V_UCM / (V_UCM + V_ORT); ``n_trials`` used."""

    tau: np.ndarray
    v_ucm: np.ndarray
    v_ort: np.ndarray
    fraction: np.ndarray
    n_trials: int


def subspaces(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal bases (n x (n - r), n x r) of the null space of C and of its complement."""
    from scipy.linalg import null_space, orth

    C = np.asarray(C, dtype=float)
    return null_space(C), orth(C.T)


def time_normalise(t: np.ndarray, q: np.ndarray, grid: int = GRID) -> np.ndarray:
    """Joint trajectory (T, n) resampled at ``grid`` points of normalised time (grid, n)."""
    t, q = unique_times(t, q)
    if len(t) < 2:
        return np.repeat(np.atleast_2d(q[:1]), grid, axis=0)
    tau = (t - t[0]) / (t[-1] - t[0])
    out = np.linspace(0.0, 1.0, grid)
    return np.column_stack([np.interp(out, tau, q[:, j]) for j in range(q.shape[1])])


def ucm_variance(trajectories: list[np.ndarray], C: np.ndarray) -> UCMResult:
    """UCM decomposition of time-normalised trajectories (each (grid, n), rad) under mapping C."""
    Q = np.stack([np.asarray(tr, dtype=float) for tr in trajectories])  # (N, grid, n)
    N, grid, n = Q.shape
    null, rng = subspaces(C)
    dev = Q - Q.mean(axis=0)
    ss_ucm = np.einsum("kgn,nm->kgm", dev, null) ** 2
    ss_ort = np.einsum("kgn,nm->kgm", dev, rng) ** 2
    v_ucm = ss_ucm.sum(axis=(0, 2)) / (null.shape[1] * N)
    v_ort = ss_ort.sum(axis=(0, 2)) / (rng.shape[1] * N)
    total = v_ucm + v_ort
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0, v_ucm / total, np.nan)
    return UCMResult(np.linspace(0.0, 1.0, grid), v_ucm, v_ort, frac, N)


def trials_by_pair(trials: list[Trial], blocks) -> dict[str, list[Trial]]:
    """Trials of the given 0-based blocks grouped by target pair ("start->target")."""
    out: dict[str, list[Trial]] = {}
    for tr in trials:
        if tr.block in blocks:
            out.setdefault(tr.pair, []).append(tr)
    return out


def participant_ucm(p: Participant, phase: int, grid: int = GRID,
                    min_trials: int = MIN_TRIALS) -> dict[str, UCMResult]:
    """UCM result per target pair of one participant in one phase (pairs with enough trials)."""
    out = {}
    for pair, trs in sorted(trials_by_pair(p.trials, PHASES[phase]).items()):
        if len(trs) < min_trials:
            continue
        out[pair] = ucm_variance([time_normalise(tr.t, tr.q, grid) for tr in trs], p.C)
    return out


def participant_curve(per_pair: dict[str, UCMResult]) -> np.ndarray | None:
    """The participant's F_UCM curve for a phase: the mean over its target pairs (None if none)."""
    if not per_pair:
        return None
    return np.nanmean(np.stack([r.fraction for r in per_pair.values()]), axis=0)


def mixed_anova(frame) -> list[dict]:
    """Phase (within, 2 levels) x group (between) mixed-design ANOVA of one value per
    participant and phase.

    ``frame``: a DataFrame with columns participant, group, phase, value; participants without
    both phases are dropped. With two within levels the classical split-plot F tests are exact
    one-way analyses done with statsmodels OLS: the group effect on each participant's mean of
    the two phases, the phase effect as the intercept (sum-coded groups, i.e. the unweighted
    mean) of the phase difference, and the interaction as the group effect on that difference.
    Each test has denominator degrees of freedom N - k (N participants, k groups). Returns rows
    {source, df_num, df_den, F, p}.
    """
    import statsmodels.formula.api as smf
    from statsmodels.stats.anova import anova_lm

    wide = frame.pivot_table(index=["participant", "group"], columns="phase", values="value").dropna()
    phases = sorted(frame["phase"].unique())
    if len(phases) != 2:
        raise ValueError("the mixed ANOVA needs exactly two phases")
    wide = wide.reset_index()
    wide["mean"] = (wide[phases[0]] + wide[phases[1]]) / 2.0
    wide["diff"] = wide[phases[1]] - wide[phases[0]]
    n, k = len(wide), wide["group"].nunique()
    if n - k < 1:
        raise ValueError(f"{n} participants in {k} groups leave no residual degrees of freedom")
    rows = []
    if k > 1:
        between = anova_lm(smf.ols("mean ~ C(group, Sum)", wide).fit(), typ=2)
        inter = anova_lm(smf.ols("diff ~ C(group, Sum)", wide).fit(), typ=2)
        within = smf.ols("diff ~ C(group, Sum)", wide).fit()
    else:
        within = smf.ols("diff ~ 1", wide).fit()
    tt = within.t_test(np.eye(len(within.params))[0])
    f_phase = float(np.asarray(tt.tvalue).ravel()[0] ** 2)
    rows.append({"source": "phase", "df_num": 1, "df_den": int(within.df_resid), "F": f_phase,
                 "p": float(np.asarray(tt.pvalue).ravel()[0])})
    if k > 1:
        for source, table in (("group", between), ("phase x group", inter)):
            r = table.loc["C(group, Sum)"]
            rows.append({"source": source, "df_num": int(r["df"]), "df_den": int(table.loc["Residual", "df"]),
                         "F": float(r["F"]), "p": float(r["PR(>F)"])})
    return rows
