"""The decision scheduler: one planner thread per session, plans in order, ended with it; and
what a trial behind a late call gets, in real time and on a virtual clock."""
from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np

from core.curriculum import Curriculum, random_decision
from sessions.decision_scheduler import DecisionScheduler


class WhereAmI(Curriculum):
    """Records the thread and the trial of every plan it makes."""

    name = "where"

    def __init__(self):
        self.calls = []

    def choose(self, context):
        self.calls.append((threading.current_thread(), context))
        return random_decision(context, 1)


def test_every_plan_of_a_session_runs_in_order_in_one_planner_thread_that_ends_with_it():
    curriculum = WhereAmI()
    scheduler = DecisionScheduler(curriculum, 10.0, context=lambda k, current: k, belief=lambda: None,
                                  log=lambda *a: None, check_abort=lambda: None)
    futures = [scheduler.submit(k, 0) for k in range(6)]
    assert [f.result(timeout=10)[0].chosen for f in futures] == [random_decision(k, 1).chosen for k in range(6)]
    threads = {t for t, _ in curriculum.calls}
    assert [k for _, k in curriculum.calls] == list(range(6))
    assert len(threads) == 1 and threading.current_thread() not in threads
    (planner,) = threads
    assert planner.daemon  # a hung plugin cannot keep the process alive
    scheduler.shutdown()
    planner.join(timeout=10)
    assert not planner.is_alive()


class HangsOnTrial0(Curriculum):
    """Trial 0's plan blocks until ``release`` is set; the others return at once."""

    name = "hangs"

    def __init__(self):
        self.release = threading.Event()

    def choose(self, context):
        if context.trial_index == 0:
            self.release.wait(30)
        return random_decision(context.current, context.seed)


def late_scheduler():
    """A scheduler whose trial-0 call has missed its 0.2 s deadline and still runs, with trial
    1's plan queued behind it; then the deadline is raised to 30 s, so that a take that gives up
    within seconds has not waited out the deadline. Returns (scheduler, curriculum, trial 1's
    future, logged messages)."""
    curriculum, messages = HangsOnTrial0(), []
    def context(k, current):
        return SimpleNamespace(trial_index=k, current=current, seed=k)

    scheduler = DecisionScheduler(curriculum, 0.2, context, belief=lambda: None, check_abort=lambda: None,
                                  log=lambda kind, message: messages.append(message))
    decision, _, _ = scheduler.take(0, 0, scheduler.submit(0, 0))
    assert decision.fallback and scheduler.running_late and "missed the 0.2 s deadline" in messages[0]
    scheduler.deadline_s = 30.0
    return scheduler, curriculum, scheduler.submit(1, 0), messages


def test_in_real_time_a_trial_behind_a_late_call_gets_the_fallback_at_once():
    scheduler, curriculum, future, messages = late_scheduler()
    try:
        decision, planning_ms, waited_ms = scheduler.take(1, 0, future)
    finally:
        curriculum.release.set()
    assert decision.fallback and np.isnan(planning_ms) and waited_ms < 5000  # not the 30 s deadline
    assert future.cancelled() and "still busy with an earlier plan" in messages[-1]


def test_on_a_virtual_clock_a_late_call_that_returns_within_the_trial_lets_the_next_plan_decide():
    """The late call returns 0.3 s into a wait of 20 s of glove time (as it would have during
    that trial in real time): the queued plan then runs, and its own decision is played."""
    scheduler, curriculum, future, messages = late_scheduler()
    threading.Timer(0.3, curriculum.release.set).start()
    decision, planning_ms, waited_ms = scheduler.take(1, 0, future, planned_beside_s=20.0)
    assert not decision.fallback and decision.chosen == random_decision(0, 1).chosen
    assert np.isfinite(planning_ms) and 300 <= waited_ms < 20_000
    assert not scheduler.running_late and len(messages) == 1  # only trial 0's warning


def test_on_a_virtual_clock_a_late_call_that_outlasts_the_trial_gives_the_fallback_after_it():
    scheduler, curriculum, future, messages = late_scheduler()
    try:
        decision, planning_ms, waited_ms = scheduler.take(1, 0, future, planned_beside_s=0.4)
    finally:
        curriculum.release.set()
    assert decision.fallback and np.isnan(planning_ms)
    assert 400 <= waited_ms < 5000  # the trial's 0.4 s of glove time, not the 30 s deadline
    assert future.cancelled() and "still busy with an earlier plan" in messages[-1]
