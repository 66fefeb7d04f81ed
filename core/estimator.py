"""The interface between the session runner and a skill estimator (the particle filter of
:mod:`sessions.estimation` implements it), and the trial data an estimator receives.

Only :meth:`Estimator.begin` and :meth:`Estimator.update` are required; the optional members
have defaults here that do nothing, so the runner calls them on any estimator without probing.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrialData:
    """The samples of one finished trial, as the estimator receives them.
    t (T,) s; q (T, n) rad; x (T, 2) game units; start/target: centres in game units."""

    index: int
    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    start: np.ndarray
    target: np.ndarray
    interrupted: bool


class Estimator(ABC):
    """Base class of skill estimators.

    ``params`` are the HML parameters the estimator assumes (planning plugins read them from
    their context), or None. ``restores_checkpoint`` says that :meth:`restore` continues from a
    checkpoint in an interrupted session's file; the runner then announces the catch-up.
    """

    params = None
    restores_checkpoint = False

    @abstractmethod
    def begin(self, mapping, seed: int) -> None:
        """A new session with this participant's mapping (a core.calibration.Mapping)."""

    @abstractmethod
    def update(self, trial: TrialData) -> dict:
        """Filter one finished trial; returns one /estimates row (without "trial"). An optional
        "messages" entry (strings) is logged as events of kind "estimator" instead."""

    def belief(self):
        """The current belief (a core.curriculum.Belief) for planning plugins, or None."""
        return None

    def use_all_cores(self) -> None:
        """A hint, from another thread, that nothing else needs the machine's cores any more
        (a session on a virtual clock waiting at its end for the estimator to catch up): an
        estimator that can spread its work over them may do so from its next update on, with
        the same results. Ignored by default."""

    def reserved_datasets(self, n_joints: int) -> dict:
        """Fixed datasets the writer creates up front for :meth:`checkpoint`:
        {path: (dtype, shape)}. None by default."""
        return {}

    def reserved_columns(self) -> dict:
        """Extra appendable columns the writer creates: {path: (dtype, row shape, attrs)}
        (the co-adapted filter's parameter posterior under /estimates). None by default."""
        return {}

    def checkpoint(self) -> dict:
        """{path: array} written into the reserved datasets after every estimate, so that a
        resumed session continues from the estimator's state. Nothing by default."""
        return {}

    def restore(self, state) -> list[tuple[int, dict]]:
        """Continue from an interrupted session's file (a sessions.session_file.SessionData),
        after :meth:`begin`; returns (trial, /estimates row) for trials it filtered again.
        By default nothing is restored."""
        return []
