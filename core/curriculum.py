"""The curriculum plugin interface: what a plugin gets and what it must return.

A curriculum chooses the next target. The runner calls :meth:`Curriculum.choose` in a worker
thread while the current trial runs, with a :class:`PlanContext` describing the session so far,
and uses the returned :class:`Decision` for the trial after it. Plugins are discovered through
the entry-point group ``curriculum_console.curricula`` (see docs/plugins.md).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from core.game import TARGETS
from core.model import HMLParams


@dataclass(frozen=True)
class TrialSummary:
    """A finished trial as a curriculum sees it. Targets are indices into core.game.TARGETS;
    duration in s, re in game units, sot dimensionless."""

    index: int
    block: int
    start: int
    target: int
    duration: float
    captured: bool
    re: float
    sot: float


@dataclass(frozen=True)
class PlanContext:
    """Everything a plugin may use to choose the target of trial ``trial_index``.

    ``current`` is the target the participant is at when that trial starts (the target of the
    trial running now). ``history`` holds the finished trials. ``belief`` is the estimator's
    belief (for the particle filter: a :class:`core.curriculum.Belief`) or None.
    ``W``/``D`` describe the calibrated mapping in synergy space, ``params`` the model preset
    the estimator uses, ``seed`` a seed for this decision (repeatable decisions).
    """

    trial_index: int
    current: int
    history: tuple[TrialSummary, ...]
    seed: int
    belief: "Belief | None" = None
    W: np.ndarray | None = None
    D: np.ndarray | None = None
    params: HMLParams | None = None
    cursor: tuple[float, float] | None = None


@dataclass(frozen=True)
class Belief:
    """A weighted particle cloud over W_hat: ``w_hat`` (N x 2 x 4), ``weights`` (N, sum 1);
    from a co-adapted filter also each particle's HML parameters ``params`` (N x 8, packed as
    :meth:`core.model.HMLParams.as_array`), to be sampled jointly with its W_hat."""

    w_hat: np.ndarray
    weights: np.ndarray
    params: np.ndarray | None = None


@dataclass(frozen=True)
class Decision:
    """A plugin's choice: ``chosen`` is a target index among ``candidates``; ``q_values`` (NaN
    where the plugin has none) and ``probabilities`` align with ``candidates``."""

    chosen: int
    candidates: tuple[int, ...]
    probabilities: tuple[float, ...]
    q_values: tuple[float, ...] = field(default=())
    fallback: bool = False

    def __post_init__(self):
        if self.chosen not in self.candidates:
            raise ValueError(f"decision chose {self.chosen}, not one of {self.candidates}")
        if len(self.probabilities) != len(self.candidates):
            raise ValueError("decision needs one probability per candidate")
        if self.q_values and len(self.q_values) != len(self.candidates):
            raise ValueError("decision needs one Q value per candidate (or none)")


def admissible(current: int) -> tuple[int, ...]:
    """Targets that may follow ``current``: every target but the current one."""
    return tuple(k for k in range(len(TARGETS)) if k != current)


class Curriculum(ABC):
    """Base class of curriculum plugins.

    ``settings`` is the plugin's table from the session configuration (already TOML-parsed);
    a plugin validates it in ``__init__`` and raises :class:`core.errors.ConfigError` naming the
    key. ``uses_belief`` tells the runner whether the plugin needs the estimator's belief.
    ``plan_ahead`` False asks the runner to plan a trial only once the trial before has ended
    (the paper's mode) instead of while it runs. ``fallback`` names the registered curriculum
    that decides when this one is late or fails ("random" by default).
    """

    name = "curriculum"
    uses_belief = False
    plan_ahead = True
    fallback = "random"

    def __init__(self, settings: dict | None = None):
        self.settings = dict(settings or {})

    @abstractmethod
    def choose(self, context: PlanContext) -> Decision:
        """Choose the target of ``context.trial_index``; runs in a worker thread."""


def random_decision(current: int, seed: int, fallback: bool = False) -> Decision:
    """A uniform choice among the admissible targets (the random curriculum and the fallback)."""
    candidates = admissible(current)
    rng = np.random.default_rng(seed)
    chosen = candidates[int(rng.integers(len(candidates)))]
    p = 1.0 / len(candidates)
    return Decision(chosen, candidates, tuple(p for _ in candidates),
                    tuple(np.nan for _ in candidates), fallback=fallback)
