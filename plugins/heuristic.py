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

This module also holds :func:`read_settings`, the settings validation the packaged plugins share.
"""
from __future__ import annotations

import math

import numpy as np

from core.curriculum import Curriculum, Decision, PlanContext, admissible
from core.errors import ConfigError


def read_settings(settings: dict, spec: dict, plugin: str) -> dict:
    """Validate a plugin's settings table against ``spec`` and fill in the defaults.

    ``spec`` maps each key to ``(default, kind, allowed)``: kind "int" with ``allowed = (lo,
    hi)`` (hi None for no bound), "number" with ``(lo, hi)``, "bool", "str" (any string), or
    "choice" with a tuple of strings. Raises :class:`ConfigError` naming ``curriculum.settings.<key>``.
    """
    unknown = sorted(set(settings) - set(spec))
    if unknown:
        raise ConfigError(f"curriculum.settings: the {plugin} curriculum has no setting "
                          f"{', '.join(unknown)}; known settings: {', '.join(spec)}")
    out = {}
    for key, (default, kind, allowed) in spec.items():
        value = settings.get(key, default)
        where = f"curriculum.settings.{key}"
        if kind in ("int", "number"):
            lo, hi = allowed
            is_int = isinstance(value, int) and not isinstance(value, bool)
            ok = is_int if kind == "int" else (is_int or isinstance(value, float))
            ok = ok and math.isfinite(value) and value >= lo and (hi is None or value <= hi)
            if not ok:
                what = "an integer" if kind == "int" else "a number"
                bound = f"from {lo} to {hi}" if hi is not None else f">= {lo}"
                raise ConfigError(f"{where} must be {what} {bound} for the {plugin} curriculum, "
                                  f"got {value!r}")
            value = int(value) if kind == "int" else float(value)
        elif kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where} must be true or false, got {value!r}")
        elif kind == "str":
            if not isinstance(value, str):
                raise ConfigError(f"{where} must be a string, got {value!r}")
        elif kind == "choice":
            if value not in allowed:
                raise ConfigError(f"{where} must be one of {', '.join(map(repr, allowed))}, "
                                  f"got {value!r}")
        out[key] = value
    return out


SPEC = {
    "window": (0, "int", (0, None)),
    "re_weight": (1.0, "number", (0.0, None)),
    "sot_weight": (10.0, "number", (0.0, None)),
    "plan_ahead": (False, "bool", None),
}


class HeuristicCurriculum(Curriculum):
    """The costliest target pair from the current target next (see the module docstring).

    The decision's ``q_values`` are the pair costs Cost_p (NaN for a pair not played yet);
    ``probabilities`` are 1 for the chosen target (shared equally by exact ties).
    """

    name = "heuristic"

    def __init__(self, settings: dict | None = None):
        super().__init__(settings)
        s = read_settings(self.settings, SPEC, self.name)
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
