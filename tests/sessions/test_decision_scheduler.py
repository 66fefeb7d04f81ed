"""The decision scheduler's planner thread: one per session, plans in order, ended with it."""
from __future__ import annotations

import threading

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
