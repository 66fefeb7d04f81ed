"""The completed trials of a session file with their samples: the one reader that analysis,
the estimator's resume, the review window, the resume itself and the skill plots use.

A completed trial is a ``/trials`` row whose ``interrupted`` flag is 0 (an interrupted
attempt is repeated by the runner under the same trial number). Its samples are the
``/stream`` rows with that trial number and a time stamp at or after the row's ``t_start``:
an interrupted attempt of the same trial comes earlier in the stream and is left out.
Trial numbers are the session's own (``/trials/trial``; they jump over the trials of a block
the experimenter skipped); files without that column are numbered in order.

A damaged file can lack whole ``/trials`` columns (then no trial is usable) or, when its
reader filled unreadable rows with NaN, have rows with missing values: those are skipped and
named in the notes, and the other trials are still given.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.curriculum import TrialSummary
from core.game import target_index

#: The /trials columns a completed trial is read with.
TRIAL_COLUMNS = ("block", "start", "target", "t_start", "duration", "captured", "re", "sot",
                 "score", "interrupted")
T_START_TOLERANCE_S = 1e-9  #: a sample this much before ``t_start`` still belongs to the trial


@dataclass(frozen=True)
class CompletedTrial:
    """One completed trial. ``k``: the session's trial number (0-based); ``order``: its place
    among the completed trials (0-based; /truth and /estimates rows follow it); ``row``: its
    /trials row; ``block`` 0-based; ``start``/``target`` indices into core.game.TARGETS;
    ``t_start`` and ``t`` (T,) s of the glove clock, ``x`` (T, 2) game units, ``q`` (T, n) rad
    (empty when samples were not asked for or are missing; ``q`` (T, 0) when only /stream/q
    is damaged); ``duration`` s, ``re`` game units,
    ``sot`` dimensionless, ``score`` points."""

    k: int
    order: int
    row: int
    block: int
    start: int
    target: int
    t_start: float
    duration: float
    captured: bool
    re: float
    sot: float
    score: int
    t: np.ndarray
    x: np.ndarray
    q: np.ndarray

    def summary(self) -> TrialSummary:
        """The trial as a curriculum sees it."""
        return TrialSummary(index=self.k, block=self.block, start=self.start, target=self.target,
                            duration=self.duration, captured=self.captured, re=self.re, sot=self.sot)


def completed_rows(data) -> tuple[list[int], list[str]]:
    """The /trials rows of the completed trials that can be read, in order, and notes on what
    was skipped (see the module's docstring)."""
    trials = data.tables.get("trials", {})
    if not trials:
        return [], []
    missing = [c for c in TRIAL_COLUMNS if c not in trials]
    if missing:
        return [], [f"no trial can be shown: /trials {', '.join(missing)} cannot be read"]
    rows, bad = [], []
    for i in range(data.rows("trials")):
        try:
            values = [np.asarray(trials[c][i], dtype=float) for c in TRIAL_COLUMNS]
            ok = all(np.all(np.isfinite(v)) for v in values)
            if ok and not trials["interrupted"][i]:
                target_index(trials["start"][i]), target_index(trials["target"][i])
        except (TypeError, ValueError):
            ok = False
        if not ok:
            bad.append(i)
        elif not trials["interrupted"][i]:
            rows.append(i)
    notes = [f"/trials rows {', '.join(str(i + 1) for i in bad)} are damaged and not shown"] if bad else []
    return rows, notes


class _Samples:
    """The /stream rows grouped by trial number (sorted once, then found by bisection)."""

    def __init__(self, stream: dict):
        self.ok = all(c in stream for c in ("trial", "t", "x"))
        if self.ok:
            trial = np.asarray(stream["trial"])
            # float64 for the kernels (the file stores the cursor and joint angles as float32)
            self.t, self.x = np.asarray(stream["t"], dtype=float), np.asarray(stream["x"], dtype=float)
        else:
            trial, self.t, self.x = np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 2))
        # the joint angles of a damaged /stream/q are left empty (the cursor is still shown)
        self.q = np.asarray(stream["q"], dtype=float) if "q" in stream else np.zeros((len(self.t), 0))
        self.order = np.argsort(trial, kind="stable")
        self.sorted = trial[self.order]

    def of(self, k: int, t_start: float) -> np.ndarray:
        """Indices (in stream order) of trial ``k``'s samples from ``t_start`` on."""
        lo, hi = np.searchsorted(self.sorted, [k, k + 1])
        idx = self.order[lo:hi]
        return idx[self.t[idx] >= t_start - T_START_TOLERANCE_S]


def completed_trials(data, samples: bool = True) -> tuple[list[CompletedTrial], list[str]]:
    """The completed trials of a :class:`sessions.session_file.SessionData`, in order, with
    their samples when ``samples``, and notes on what a damaged file could not give (rows
    skipped, trajectories missing)."""
    rows, notes = completed_rows(data)
    trials = data.tables.get("trials", {})
    stream = data.tables.get("stream", {})
    found = _Samples(stream if samples else {})
    if samples and rows and not found.ok:
        notes.append("the trajectories cannot be read (/stream is damaged)")
    numbers = trials.get("trial")
    out = []
    for order, i in enumerate(rows):
        k = order
        if numbers is not None and np.isfinite(numbers[i]):
            k = int(numbers[i])
        t_start = float(trials["t_start"][i])
        idx = found.of(k, t_start)
        out.append(CompletedTrial(
            k=k, order=order, row=i, block=int(trials["block"][i]),
            start=target_index(trials["start"][i]), target=target_index(trials["target"][i]),
            t_start=t_start, duration=float(trials["duration"][i]),
            captured=bool(trials["captured"][i]), re=float(trials["re"][i]),
            sot=float(trials["sot"][i]), score=int(trials["score"][i]),
            t=found.t[idx], x=found.x[idx], q=found.q[idx]))
    return out, notes
