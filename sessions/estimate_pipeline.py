"""The session's estimate pipeline: finished trials go to the estimator in its own thread, and
its estimates come back, in trial order, to the file and to the runner's subscribers.

The estimator may lag the game by many trials (a particle filter on a virtual clock); the
runner collects what is ready after every trial and waits for the rest at the end, unless the
experimenter cuts that catch-up short (:meth:`EstimatePipeline.stop`).
"""
from __future__ import annotations

import concurrent.futures as cf
import threading
from typing import Callable

from core.estimator import Estimator, TrialData
from sessions.recorder import Recorder
from sessions.thread_priority import run_in_background


class EstimatePipeline:
    """Runs ``estimator`` (None: no estimates) off the runner's thread.

    ``log(kind, message)`` records an event; ``deliver(k, row)`` is called for every estimate
    written (in the runner's thread, after the file has it). ``estimates`` holds the rows.
    ``background``: the estimator's thread runs at a lower priority
    (:func:`sessions.thread_priority.run_in_background`). ``all_cores_at_catch_up``: the
    catch-up at the end runs on all cores (:meth:`core.estimator.Estimator.use_all_cores`),
    for a session that has the process to itself (``simulate``; not the sessions of a study,
    which share the cores).
    """

    def __init__(self, estimator: Estimator | None, recorder: Recorder,
                 log: Callable[[str, str], None], deliver: Callable[[int, dict], None],
                 background: bool = False, all_cores_at_catch_up: bool = False):
        self.estimator = estimator
        self.recorder = recorder
        self.log = log
        self.deliver = deliver
        self.all_cores_at_catch_up = all_cores_at_catch_up
        self.estimates: list[dict] = []
        self._pool = cf.ThreadPoolExecutor(1, thread_name_prefix="estimator",
                                           initializer=run_in_background if background else None)
        self._futures: list[tuple[int, cf.Future]] = []
        self._stop = threading.Event()

    @property
    def behind(self) -> int:
        """Finished trials whose estimate has not been written yet."""
        return len(self._futures)

    def stop(self) -> None:
        """Cut the catch-up short: estimates not delivered by then are given up."""
        self._stop.set()

    def begin(self, mapping, seed: int, trials_done: int, state=None) -> None:
        """A new estimate for this mapping; with ``state`` (an interrupted session's
        SessionData) the estimator continues from its checkpoint and the trials it filters
        again are written as estimates."""
        if self.estimator is None:
            return
        self.estimator.begin(mapping, seed)
        if state is None or not self.estimator.restores_checkpoint:
            return
        behind = trials_done - state.rows("estimates")
        if behind > 0:
            self.log("catch-up", f"filtering the {behind} completed trials of the "
                     "interrupted session that have no estimate yet")
        have = set(state.tables.get("estimates", {}).get("trial", ()))
        for k, row in self.estimator.restore(state) or ():
            if k not in have:  # a kill can leave the checkpoint behind its rows
                self._write(k, row)
        if self.recorder.writer is not None:
            self.recorder.fixed(self.estimator.checkpoint())
        self.recorder.flush()

    def belief(self) -> cf.Future | None:
        """The estimator's belief after every trial submitted so far, as a future."""
        if self.estimator is None:
            return None
        return self._pool.submit(self.estimator.belief)

    def submit(self, trial: TrialData) -> None:
        """Estimate a finished trial in the estimator's thread."""
        if self.estimator is not None:
            self._futures.append((trial.index, self._pool.submit(self.estimator.update, trial)))

    def collect(self, block: bool) -> None:
        """Write the estimates that are ready (all of them when ``block``, unless the catch-up
        is cut short, :meth:`stop`), in trial order."""
        while self._futures:
            k, fut = self._futures[0]
            if block and not fut.done() and not self._stop.is_set():
                cf.wait([fut], timeout=0.05)
                continue
            if not fut.done():
                if block:
                    self._give_up()
                break
            self._futures.pop(0)
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - the estimator must not end the session
                self.log("error", f"estimator failed on trial {k + 1}: {type(exc).__name__}: {exc}")
                continue
            self._write(k, row)

    def finish(self) -> None:
        """Wait for the estimator to catch up with every trial done, unless the wait is cut
        short (:meth:`stop`; the estimates not delivered are then given up)."""
        behind = sum(not fut.done() for _, fut in self._futures)
        if behind and not self._stop.is_set():
            where = ""
            if self.all_cores_at_catch_up:
                self.estimator.use_all_cores()
                where = " on all cores"
            self.log("catch-up", f"waiting for the estimator to catch up with {behind} trials{where}")
        try:
            self.collect(block=True)
        except Exception as exc:  # noqa: BLE001
            self.log("error", f"estimates lost at the end: {exc}")

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

    def _give_up(self) -> None:
        first = self._futures[0][0]
        for _, fut in self._futures:
            fut.cancel()
        n = len(self._futures)
        self._futures = []
        self.log("estimator", f"skill estimates stop before trial {first + 1}: the filter's "
                 f"catch-up was cut short, {n} completed trial(s) have no estimate")

    def _write(self, k: int, row: dict) -> None:
        """Trial k's /estimates row (its messages as events) and the checkpoint."""
        messages = row.pop("messages", ())
        self.estimates.append(row)
        for message in messages:
            self.log("estimator", message)
        if self.recorder.writer is not None:
            self.recorder.estimate(k, row, self.estimator.checkpoint())
        self.deliver(k, row)
