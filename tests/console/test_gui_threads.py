"""Garbage is collected in the GUI thread only: a worker thread that collected a cycle holding
a Qt wrapper would destroy the Qt object there and could deadlock with the GUI thread (Qt's
signal-slot mutex against the GIL), as a CI run of this suite once did."""
from __future__ import annotations

import gc
import threading
import weakref

from console.gui.app import collect_garbage_in_gui_thread


class Node:
    pass


def test_a_busy_worker_thread_never_collects_and_the_gui_thread_collects_on_its_timer(qtbot):
    gc.enable()  # as without the collector: automatic collection in whatever thread allocates
    collectors = []

    def note(phase, _info):
        if phase == "start":
            collectors.append(threading.current_thread().name)

    gc.callbacks.append(note)
    try:
        def allocate():
            for _ in range(50_000):
                a = []
                a.append(a)  # a cycle: reference counting alone never frees it

        unguarded = threading.Thread(target=allocate, name="unguarded-worker")
        unguarded.start()
        unguarded.join(30)
        assert "unguarded-worker" in collectors  # the hazard is real without the collector

        collector = collect_garbage_in_gui_thread()
        collectors.clear()
        cycle = Node()
        cycle.me = cycle
        ref = weakref.ref(cycle)
        del cycle
        worker = threading.Thread(target=allocate, name="worker")
        worker.start()
        worker.join(30)
        assert collectors == [] and ref() is not None  # 50,000 cycles and no collection in the worker
        qtbot.waitUntil(lambda: ref() is None, timeout=5000)  # the GUI thread's timer collects
        assert set(collectors) == {threading.main_thread().name}
        collector.timer.stop()
    finally:
        gc.callbacks.remove(note)
