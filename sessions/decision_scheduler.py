"""When the curriculum decides: planning ahead, the decision deadline and the fallback.

The curriculum plans trial k+1 in the scheduler's planner thread (a daemon thread, started
at the first plan and ended by :meth:`DecisionScheduler.shutdown`) while trial k runs (or, with
``plan_ahead = False``, once trial k has ended); the game takes the decision when trial k+1
starts, waiting at most the deadline (``protocol.decision_deadline_s``, seconds). A plugin that
is late, fails or returns something that is not an admissible :class:`Decision` is replaced by
its ``fallback`` curriculum (loaded from the registry; "random" is the last resort), and the
decision is marked as a fallback. Calls to the plugin never overlap: while a late call still
runs, later plans wait for it (:attr:`DecisionScheduler.running_late`). In real time such a
trial gets the fallback at once, since the trial it was planned beside has already given the
late call its seconds; on a virtual clock, where that trial took milliseconds, it first waits
that trial's glove time for the late call, as the trial would have in real time.
"""
from __future__ import annotations

import concurrent.futures as cf
import queue
import threading
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from core.curriculum import Curriculum, Decision, PlanContext, admissible, random_decision
from core.errors import PluginError, SessionAborted
from plugins import registry
from sessions.thread_priority import run_in_background


class DecisionScheduler:
    """Plans the curriculum's decisions for the runner.

    ``context(k, current)`` builds the PlanContext of trial k (without the belief);
    ``belief()`` returns the estimator's belief as a future (None without an estimator);
    ``log(kind, message)`` records an event; ``check_abort()`` raises when the session is being
    aborted (a wait for a decision honours it within 0.1 s). ``background``: the planner
    thread runs at a lower priority (:func:`sessions.thread_priority.run_in_background`).
    """

    def __init__(self, curriculum: Curriculum, deadline_s: float,
                 context: Callable[[int, int], PlanContext], belief: Callable[[], cf.Future | None],
                 log: Callable[[str, str], None], check_abort: Callable[[], None],
                 background: bool = False):
        self.curriculum = curriculum
        self.deadline_s = deadline_s
        self.context = context
        self.belief = belief
        self.log = log
        self.check_abort = check_abort
        self.background = background
        # plans wait here for the one planner thread, so calls never overlap (see _plan)
        self._plans: queue.SimpleQueue = queue.SimpleQueue()
        self._planner: threading.Thread | None = None
        self._late: cf.Future | None = None  # a plan that missed its deadline

    @property
    def running_late(self) -> bool:
        """True while a curriculum call that missed its deadline still runs: until it returns,
        later plans cannot start, and their trials get the fallback (see :meth:`take`)."""
        late = self._late
        return late is not None and not late.done()

    def submit(self, k: int, current: int, deferred: bool = True) -> cf.Future | None:
        """Queue the plan of trial k (from target ``current``) for the planner thread and
        return its future. A curriculum with ``plan_ahead = False`` is planned only when the
        trial before has ended: then this returns None and :meth:`take` submits."""
        if deferred and not self.curriculum.plan_ahead:
            return None
        belief = self.belief() if self.curriculum.uses_belief else None
        future = cf.Future()
        self._plans.put((future, self.context(k, current), belief))
        if self._planner is None:
            # a daemon thread, so that a hung plugin cannot keep the process alive; one for the
            # session, not one per trial (starting a thread cost the runner about 1 ms a trial)
            self._planner = threading.Thread(target=self._plan_all, name="curriculum-planner", daemon=True)
            self._planner.start()
        return future

    def shutdown(self) -> None:
        """End the planner thread once the plans queued before have run (it does not wait: a
        hung plugin's thread is left to the process's exit)."""
        if self._planner is not None:
            self._plans.put(None)
            self._planner = None

    @staticmethod
    def repeat(decision: Decision) -> cf.Future:
        """A future already holding ``decision`` (an interrupted trial is run again)."""
        future = cf.Future()
        future.set_result((decision, 0.0))
        return future

    def take(self, k: int, current: int, future: cf.Future | None,
             planned_beside_s: float = 0.0) -> tuple[Decision, float, float]:
        """The decision for trial k, waiting at most the deadline, otherwise the fallback:
        (decision, planning_ms, waited_ms).

        ``planned_beside_s`` (s): on a virtual clock, the glove time of the trial the plan ran
        beside. A real session gives a planning-ahead curriculum that trial's duration plus the
        deadline; the virtual clock plays the trial in a few milliseconds, so the wait gets
        that duration on top of the deadline, and the planner (and the filter whose belief it
        waits for) has the time it would have had in real time. Without it a co-adapted filter
        at 4000 particles (about 80 ms a trial) fell behind the virtual game, and every later
        plan waited for its belief past the deadline: 58 of 60 SNMPC decisions were fallbacks.

        While an earlier late call still runs, this plan has not started. In real time the
        trial beside which it was queued has already given that call its seconds, so the trial
        gets the fallback at once. On a virtual clock the wait first gives the late call that
        trial's glove time; if it returns within it, this plan runs with what is left of the
        deadline plus that time. Without that wait, the trials given the fallback took
        milliseconds, the game ran ahead of a lagging filter for good, and 478 of 480 SNMPC
        decisions were fallbacks (the co-adapted filter's tempered start, 2026-12-25)."""
        t = time.perf_counter()
        if future is None:
            future = self.submit(k, current, deferred=False)
            planned_beside_s = 0.0  # planned only now: a real session gives it the deadline alone
        deadline = self.deadline_s + planned_beside_s
        planning_ms = np.nan
        name = self.curriculum.name
        fallback = self.curriculum.fallback
        try:
            if self.running_late:
                self._wait(self._late, planned_beside_s)  # at once in real time (0 s)
                if self.running_late and future.cancel():
                    raise cf.TimeoutError
            if not self._wait(future, deadline - (time.perf_counter() - t)):
                raise cf.TimeoutError
            decision, planning_ms = future.result()
            if not isinstance(decision, Decision) or decision.chosen not in admissible(current):
                raise PluginError(f"returned {decision!r}, not a Decision among {admissible(current)}")
        except cf.TimeoutError:
            if future.cancelled() or future.cancel():  # never started: an earlier plan ran late
                why = "is still busy with an earlier plan that missed its deadline"
            else:
                why = f"missed the {self.deadline_s:g} s deadline" + (
                    f" (plus the {planned_beside_s:.2f} s of the trial it was planned beside)"
                    if planned_beside_s > 0 else "")
                self._late = future
            self.log("warning", f"curriculum '{name}' {why} for trial {k + 1}; "
                     f"the {fallback} fallback chose the target")
            decision = self._fallback(k, current)
        except SessionAborted:
            raise
        except Exception as exc:  # noqa: BLE001 - a failing plugin must not end the session
            self._failed(k, exc)
            decision = self._fallback(k, current)
        waited_ms = (time.perf_counter() - t) * 1e3
        return decision, planning_ms, waited_ms

    def _failed(self, k, exc):
        self.log("error", f"curriculum '{self.curriculum.name}' failed for trial {k + 1} "
                 f"({type(exc).__name__}: {exc}); the {self.curriculum.fallback} fallback chose the target")

    def _fallback(self, k: int, current: int) -> Decision:
        """The curriculum's configured fallback, marked as a fallback."""
        context = self.context(k, current)
        name = self.curriculum.fallback
        if name != "random":
            try:
                return replace(registry.load(name)().choose(context), fallback=True)
            except Exception as exc:  # noqa: BLE001 - then random, the fallback of last resort
                self.log("error", f"{name} fallback failed for trial {k + 1} "
                         f"({type(exc).__name__}: {exc}); a random target was used")
        return random_decision(current, context.seed, fallback=True)

    def _wait(self, future: cf.Future, timeout: float) -> bool:
        """Wait at most ``timeout`` (s) for ``future`` to be done, in slices of 0.1 s so that an
        abort is honoured; whether it is done."""
        end = time.monotonic() + timeout
        while True:
            self.check_abort()
            if future.done():
                return True
            left = end - time.monotonic()
            if left <= 0:
                return False
            cf.wait((future,), timeout=min(0.1, left))

    def _plan_all(self) -> None:
        """The planner thread: runs the queued plans one after another until :meth:`shutdown`."""
        if self.background:
            run_in_background()
        while (job := self._plans.get()) is not None:
            self._plan(*job)

    def _plan(self, future: cf.Future, context: PlanContext, belief: cf.Future | None) -> None:
        """Run the plugin for one plan, unless it was given up while a late earlier call ran;
        ``belief`` is the estimator's belief as a future of the estimator thread, i.e. after
        every trial in ``context.history``."""
        if not future.set_running_or_notify_cancel():
            return
        t = time.perf_counter()
        try:
            if belief is not None:
                context = replace(context, belief=belief.result())
            decision = self.curriculum.choose(context)
        except BaseException as exc:  # noqa: BLE001 - handed to take()
            future.set_exception(exc)
        else:
            future.set_result((decision, (time.perf_counter() - t) * 1e3))
