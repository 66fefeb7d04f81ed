"""What a running session appends to its file (layout in docs/session-file.md).

:class:`Recorder` turns the runner's news into rows of the session file's tables through a
:class:`sessions.session_file.SessionWriter`; without a writer (quick tests, studies) every
call does nothing. It runs in the runner's thread only.
"""
from __future__ import annotations

import numpy as np

from core.curriculum import Decision
from sessions.session_file import MAX_CANDIDATES, SessionWriter

FLUSH_EVERY = 100  #: glove samples recorded outside trials between flushes


class Recorder:
    """The session file's rows as the session runs; ``writer`` None records nothing."""

    def __init__(self, writer: SessionWriter | None):
        self.writer = writer
        self._pending = 0  # samples outside trials since the last flush

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()
        self._pending = 0

    def event(self, t: float, kind: str, message: str) -> None:
        if self.writer is not None:
            self.writer.append("events", t=[t], kind=[kind], message=[message])

    def stream(self, t, q, x, trial) -> None:
        """Glove samples: t (T,) s, q (T, n) rad, x (T, 2) game units, trial (T,) (-1 outside)."""
        if self.writer is not None:
            self.writer.append("stream", t=t, q=q, x=x, trial=trial)

    def loose_sample(self, t: float, q: np.ndarray, x: np.ndarray) -> None:
        """One sample outside trials (trial = -1); flushed every FLUSH_EVERY of them."""
        self.stream([t], q[None], x[None], [-1])
        self._pending += 1
        if self._pending >= FLUSH_EVERY:
            self.flush()

    def trial(self, k: int, block: int, start, target, ts, qs, xs, captured: bool,
              interrupted: bool, re: float, sot: float, score: int) -> None:
        """Trial k's samples and its /trials row."""
        self.stream(ts, qs, xs, np.full(len(ts), k, dtype=np.int32))
        if self.writer is not None:
            self.writer.append("trials", trial=[k], block=[block], target=target[None], start=start[None],
                               t_start=[ts[0]], duration=[float(ts[-1] - ts[0])],
                               captured=[int(captured)], re=[re], sot=[sot], score=[score],
                               interrupted=[int(interrupted)])

    def truth(self, w_hat: np.ndarray, fme: float) -> None:
        """The simulated participant's true state after a trial (/truth)."""
        if self.writer is not None:
            self.writer.append("truth", w_hat=w_hat[None], fme=[fme])

    def decision(self, k: int, decision: Decision, planning_ms: float, waited_ms: float) -> None:
        if self.writer is None:
            return
        n = MAX_CANDIDATES
        cand = np.full(n, -1, dtype=np.int32)
        qv = np.full(n, np.nan)
        pr = np.full(n, np.nan)
        m = len(decision.candidates)
        cand[:m] = decision.candidates
        pr[:m] = decision.probabilities
        if decision.q_values:
            qv[:m] = decision.q_values
        self.writer.append("decisions", trial=[k], chosen=[decision.chosen], candidates=cand[None],
                           q_values=qv[None], probabilities=pr[None], planning_ms=[planning_ms],
                           waited_ms=[waited_ms], fallback=[int(decision.fallback)])

    def estimate(self, k: int, row: dict, checkpoint: dict) -> None:
        """Trial k's /estimates row, then the estimator's checkpoint ({path: array})."""
        if self.writer is not None:
            self.writer.append("estimates", trial=[k], **{c: [v] for c, v in row.items()})
            self.fixed(checkpoint)

    def fixed(self, values: dict) -> None:
        """Values of fixed datasets ({path: array})."""
        if self.writer is not None:
            for name, value in values.items():
                self.writer.write_fixed(name, value)

    def calibration(self, samples: np.ndarray, labels, mapping) -> None:
        """/calibration: the posture samples and the mapping computed from them."""
        if self.writer is None:
            return
        m = mapping
        self.writer.append("calibration", q=samples, labels=labels)
        self.fixed({f"calibration/{key}": value for key, value in (
            ("Phi", m.phi), ("W", m.W), ("C", m.C), ("q_mean", m.q_mean), ("unit", m.unit),
            ("eigenvalues", m.eigenvalues), ("explained", m.explained))})
        self.flush()

    def close(self, status: str, attrs: dict) -> None:
        if self.writer is not None:
            self.writer.close(status, attrs)
