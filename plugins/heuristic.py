"""The performance-heuristic curriculum of the paper (Sec. 3.3.1, the "manual" group).

For every target pair p = (current target, next target) it keeps the average reaching error
RE (game units) and straightness SoT (dimensionless) of the finished trials of that pair, and
the next target is the one of the costliest pair from the current target::

    Cost_p = re_weight * RE_avg,p + sot_weight * SoT_avg,p      (defaults 1 and 10, the paper's)

A pair that has not been played yet has no average and goes first (the heuristic has to see
every movement before it can rank it); ties are broken at random with the decision's seed.

Settings (``[curriculum.settings]``):

- ``window`` (int >= 0, default 0): average over the last ``window`` trials of each pair;
  0 averages over all of them (the paper's running average).
- ``re_weight``, ``sot_weight`` (numbers >= 0, defaults 1 and 10).
- ``plan_ahead`` (bool, default false): the heuristic takes microseconds, so by default it is
  asked when the trial before has ended and sees its result, as in the paper; with true it
  chooses while that trial runs, from the trials before it.

Settings are declared in :data:`SPEC` and checked with :func:`core.settings.validate_table`.
"""
from __future__ import annotations


import numpy as np

from core.curriculum import Curriculum, Decision, PlanContext, admissible
from core.settings import Setting, validate_table


SPEC = {
    "window": Setting("int", 0, lo=0, help="trials per pair averaged; 0 = all"),
    "re_weight": Setting("number", 1.0, lo=0.0),
    "sot_weight": Setting("number", 10.0, lo=0.0),
    "plan_ahead": Setting("bool", False),
}


class HeuristicCurriculum(Curriculum):
    """The costliest target pair from the current target next (see the module docstring).

    The decision's ``q_values`` are the pair costs Cost_p (NaN for a pair not played yet);
    ``probabilities`` are 1 for the chosen target (shared equally by exact ties).
    """

    name = "heuristic"

    def __init__(self, settings: dict | None = None):
        super().__init__(settings)
        s = validate_table(self.settings, SPEC, "curriculum.settings.")
        self.window = s["window"]
        self.re_weight = s["re_weight"]
        self.sot_weight = s["sot_weight"]
        self.plan_ahead = s["plan_ahead"]

    def pair_costs(self, current: int, history) -> np.ndarray:
        """Cost_p of the pairs (current, c) for the candidates c = admissible(current)."""
        costs = []
        for c in admissible(current):
            trials = [t for t in history if t.start == current and t.target == c]
            if self.window:
                trials = trials[-self.window:]
            if not trials:
                costs.append(np.nan)
                continue
            re = np.mean([t.re for t in trials])
            sot = np.mean([t.sot for t in trials])
            costs.append(self.re_weight * re + self.sot_weight * sot)
        return np.array(costs)

    def choose(self, context: PlanContext) -> Decision:
        candidates = admissible(context.current)
        costs = self.pair_costs(context.current, context.history)
        unseen = np.isnan(costs)
        best = unseen if unseen.any() else costs == costs.max()
        probabilities = best / best.sum()
        rng = np.random.default_rng(context.seed)
        chosen = candidates[int(rng.choice(len(candidates), p=probabilities))]
        return Decision(chosen, candidates, tuple(float(p) for p in probabilities),
                        tuple(float(c) for c in costs))
