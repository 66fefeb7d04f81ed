"""How much could *any* curriculum speed a learner up? The oracle bound of ``leverage``.

A real curriculum sees the learner only through the particle filter. Here the planner is
handed the simulated learner's *true* state (cursor and W_hat) after every trial, so what it
cannot gain no estimator can give it: the gain of the best oracle planner over the random
curriculum bounds what SNMPC (or any other plugin) can achieve for this learner and mapping.

Both the random curriculum and the oracle planners play the HML model in the synergy reduction
(:func:`core.rollout.synergy_trial`, no glove noise) on the mapping of the chosen calibration:
the synthetic ASL calibration of the simulated participant, or the public participant's C and
Phi (:func:`sessions.study.real_mapping`). An oracle planner is a greedy tree search (tau = 0)
of depth P on the paper's skill error ``||W_hat - W||_2`` (:func:`core.planning.tree_costs`,
the SNMPC kernel), from the true state repeated over ``M`` noise draws: M = 16 for P = 1 and
8 for deeper searches (the cost of P = 3 with M = 8 is about that of P = 1 with M = 216).

Run ``r`` uses seed ``seed0 + r`` for every planner, so planners face the same participant
noise at the start; "trials to the threshold" is the 1-based index of the first trial after
which the true FME is below it (``trials + 1`` if never, reported as not reached).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.curriculum import admissible
from core.errors import ConfigError
from core.game import TARGETS
from core.filter.kernels import fme_cloud
from core.intervals import mean_ci
from core.model import DT
from core.planning import N_BRANCH, q_values, re_index, softmin, tree_costs
from core.rollout import synergy_trial

#: A simulated trial ends after 30 s whatever happens (protocol.max_trial_s).
MAX_STEPS = 3001
#: The planner's rollout limit, the SNMPC plugin's default of 10 s.
PLAN_STEPS = 1001
#: Cost weights of the oracle's tree search: the skill error alone (beta_W = 100, beta_P = 1).
ORACLE_BETAS = np.array([100.0, 0.0, 0.0, 1.0])
#: Oracle planner name -> (depth P, samples M); "random" is the reference.
PLANNERS = {"random": None, "oracle P=1": (1, 16), "oracle P=2": (2, 8), "oracle P=3": (3, 8)}


@dataclass(frozen=True)
class Learner:
    """A learner on a mapping: packed HML parameters ``p``, synergy weights ``W`` (2 x 4),
    squared synergy norms ``D`` (4), ``c_norm`` = ||C||_2 (game units per rad), ``rrt`` = R R^T
    (2 x 2) of the part R = C - W Phi of C outside the synergies (zero on our calibrations) and
    W_hat(0)."""

    name: str
    p: np.ndarray
    W: np.ndarray
    D: np.ndarray
    c_norm: float
    rrt: np.ndarray
    w_hat0: np.ndarray

    def fme(self, w_hat) -> float:
        """``||C - W_hat Phi||_2 / ||C||_2``, the part R of C outside Phi included
        (:func:`core.filter.kernels.fme_cloud`, the particle filter's, for one W_hat)."""
        out = np.empty(1)
        fme_cloud(np.asarray(w_hat, dtype=float)[None], self.W, self.D, self.rrt, self.c_norm, out)
        return float(out[0])


def learner_for(model: str, calibration: str = "synthetic", seed: int = 1) -> Learner:
    """The learner ``model`` (preset name or .toml path) on the mapping of ``calibration``:
    "synthetic" runs the simulated participant's calibration (seed ``seed``, as ``simulate``
    does), a ``.mat`` path takes the public participant's C and Phi."""
    from sessions.config import resolve
    from sessions.resources import load_preset
    from sessions.simulate import build_simulated
    from sessions.study import SYNTHETIC, real_mapping

    preset = load_preset(model)
    if calibration == SYNTHETIC:
        config = resolve({"session.model": model, "session.seed": seed, "protocol.blocks": 1,
                          "protocol.trials_per_block": 1, "protocol.familiarization_s": 0.0,
                          "estimator.enabled": False})
        session = build_simulated(config, None)
        session.runner.run()
        mapping = session.runner.mapping
    else:
        mapping = real_mapping(calibration)
    W, D = np.asarray(mapping.W, float), np.asarray(mapping.D, float)
    C, phi = np.asarray(mapping.C, float), np.asarray(mapping.phi, float)
    R = C - W @ phi
    return Learner(preset.name, preset.params.as_array(), W, D, float(np.linalg.norm(C, 2)), R @ R.T,
                   preset.w_hat0(W))


def trials_to_threshold(learner: Learner, planner, seed: int, trials: int, threshold: float) -> int:
    """Trials until the true FME first falls below ``threshold`` (``trials + 1`` if never)
    with ``planner`` = None (random) or (P, M), the greedy oracle tree search."""
    rng = np.random.default_rng(seed)
    p, W, D = learner.p, learner.W, learner.D
    x, w, cur = TARGETS[2].copy(), learner.w_hat0.copy(), 2
    buf = np.empty((MAX_STEPS, 2))
    ones = np.ones(4)
    for k in range(trials):
        candidates = admissible(cur)
        if planner is None:
            nxt = candidates[rng.integers(N_BRANCH)]
        else:
            horizon, m = planner
            seeds = rng.integers(0, 2**31 - 1, size=(m, horizon))
            costs = np.empty((m, N_BRANCH**horizon))
            tree_costs(p, W, D, ones, np.tile(x, (m, 1)), np.tile(w, (m, 1, 1)), cur, horizon, seeds,
                       PLAN_STEPS, ORACLE_BETAS, re_index(p[DT]), costs)
            nxt = candidates[int(np.argmax(softmin(q_values(costs), 0.0)))]
        synergy_trial(p, W, D, x, w, TARGETS[nxt].copy(), int(rng.integers(2**31 - 1)), MAX_STEPS, buf)
        cur = nxt
        if learner.fme(w) < threshold:
            return k + 1
    return trials + 1


@dataclass(frozen=True)
class PlannerResult:
    """Trials to the threshold of one planner over the runs (``trials + 1`` = not reached)."""

    name: str
    trials: np.ndarray

    def reached(self, limit: int) -> int:
        return int(np.sum(self.trials <= limit))


def check_arguments(runs: int, trials: int, threshold: float, planners) -> None:
    """ConfigError for arguments no run could use."""
    if runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    if trials < 1:
        raise ConfigError(f"--trials must be at least 1, got {trials}")
    if not 0 < threshold < 1:
        raise ConfigError(f"--threshold must be between 0 and 1, got {threshold:g}")
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown or "random" not in planners:
        raise ConfigError(f"--planners must include random and name only {', '.join(PLANNERS)}; "
                          f"got {', '.join(planners)}")


def run_leverage(learner: Learner, runs: int, trials: int = 480, threshold: float = 0.2,
                 planners=tuple(PLANNERS), seed0: int = 1, workers: int = 0,
                 progress: bool = False) -> list[PlannerResult]:
    """Every planner on seeds ``seed0 .. seed0 + runs - 1``, ``workers`` threads at a time
    (0 = one per core; the kernels release the GIL), with a progress bar on stderr when
    ``progress``."""
    from sessions.distributed import ThreadExecutor

    check_arguments(runs, trials, threshold, planners)
    jobs = [(name, seed) for name in planners for seed in range(seed0, seed0 + runs)]
    n = len(jobs)
    with ThreadExecutor(workers, progress=progress) as ex:
        done = ex.map(trials_to_threshold, [learner] * n, [PLANNERS[name] for name, _ in jobs],
                      [seed for _, seed in jobs], [trials] * n, [threshold] * n, desc="leverage runs")
    return [PlannerResult(name, np.array([d for (j, _), d in zip(jobs, done) if j == name], dtype=int))
            for name in planners]


def summary_rows(results: list[PlannerResult], trials: int) -> list[dict]:
    """One row per planner: mean trials with a 95 % t interval, median, runs that reached the
    threshold (a run that did not counts as ``trials + 1``), and the gain against random
    (``1 - mean / mean_random``). The best oracle's row is marked as the bound."""
    base = next(r for r in results if r.name == "random").trials.mean()
    rows = []
    for r in results:
        mean, half = mean_ci(r.trials)
        rows.append({"planner": r.name, "runs": len(r.trials), "reached": r.reached(trials),
                     "trials_mean": float(mean), "trials_ci95": float(half),
                     "trials_median": float(np.median(r.trials)), "gain_vs_random": 1 - float(mean) / base})
    oracles = [row for row in rows if row["planner"] != "random"]
    best = max(oracles, key=lambda row: row["gain_vs_random"]) if oracles else None
    for row in rows:
        row["bound"] = row is best
    return rows


def oracle_gain(rows: list[dict]) -> float:
    """The oracle bound: the largest gain of an oracle planner against random (NaN if none ran)."""
    gains = [row["gain_vs_random"] for row in rows if row["planner"] != "random"]
    return max(gains) if gains else math.nan


def plot_leverage(rows: list[dict], path: str | Path, title: str, threshold: float) -> None:
    """Bars of the mean trials to the threshold with their 95 % intervals, the bound marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    names = [row["planner"] for row in rows]
    means = [row["trials_mean"] for row in rows]
    halves = [0 if not math.isfinite(row["trials_ci95"]) else row["trials_ci95"] for row in rows]
    colors = ["0.55" if n == "random" else ("C3" if row["bound"] else "C0") for n, row in zip(names, rows)]
    ax.bar(names, means, yerr=halves, capsize=4, color=colors)
    for i, row in enumerate(rows):
        if row["planner"] != "random":
            ax.annotate(f"{row['gain_vs_random']:+.0%}", (i, row["trials_mean"]), ha="center",
                        va="bottom", xytext=(0, 6), textcoords="offset points", fontsize=8)
    ax.set(ylabel=f"trials to FME {threshold:g} (mean, 95 % CI)", title=title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
