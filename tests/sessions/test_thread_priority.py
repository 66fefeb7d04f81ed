"""The estimator and the curriculum's planning run at a lower priority than the threads the
participant depends on (Linux schedules each thread by its own nice value; issue 14)."""
from __future__ import annotations

import os
import sys
import threading

import pytest

from core.curriculum import Curriculum, random_decision
from core.estimator import Estimator
from sessions import config as cfg
from sessions.decision_scheduler import DecisionScheduler
from sessions.estimate_pipeline import EstimatePipeline
from sessions.simulate import build_simulated
from sessions.thread_priority import BACKGROUND_NICE, run_in_background

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice is Linux's")


def nice() -> int:
    """The calling thread's nice value."""
    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


def expected() -> int:
    return min(19, nice() + BACKGROUND_NICE)


def in_new_thread(fn):
    out = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join()
    return out[0]


def test_run_in_background_lowers_only_the_calling_thread():
    before = nice()
    seen = in_new_thread(lambda: (run_in_background(), nice())[1])
    assert seen == min(19, before + BACKGROUND_NICE)
    assert nice() == before  # this thread, and so the process's other threads, unchanged


class NiceEstimator(Estimator):
    """Reports the nice value of the thread its belief is asked in."""

    def begin(self, mapping, seed):
        pass

    def update(self, trial):
        return {}

    def belief(self):
        return nice()


class NiceCurriculum(Curriculum):
    name = "nice"

    def choose(self, context):
        self.seen = nice()
        return random_decision(0, 1)


@pytest.mark.parametrize("background", [True, False])
def test_the_estimator_thread_runs_in_the_background(background):
    pipeline = EstimatePipeline(NiceEstimator(), recorder=None, log=lambda *a: None, deliver=lambda *a: None,
                                background=background)
    try:
        assert pipeline.belief().result(timeout=10) == (expected() if background else nice())
    finally:
        pipeline.shutdown()


@pytest.mark.parametrize("background", [True, False])
def test_planning_runs_in_the_background(background):
    curriculum = NiceCurriculum()
    scheduler = DecisionScheduler(curriculum, 10.0, context=lambda k, current: None, belief=lambda: None,
                                  log=lambda *a: None, check_abort=lambda: None, background=background)
    future = scheduler.submit(0, 0)
    future.result(timeout=10)
    assert curriculum.seen == (expected() if background else nice())


@pytest.mark.parametrize("realtime", [True, False])
def test_only_a_session_on_the_wall_clock_puts_them_in_the_background(realtime):
    config = cfg.resolve({"glove.realtime": realtime}, source="test")
    runner = build_simulated(config, None).runner
    assert runner.decisions.background is realtime
