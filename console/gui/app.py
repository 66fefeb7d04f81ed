"""Entry point of the GUI: ``curriculum-console`` without a subcommand calls :func:`run_gui`."""
from __future__ import annotations

import gc
import signal
import sys


_collector = None  #: the GUI-thread garbage collector of make_app (kept alive here)


def collect_garbage_in_gui_thread():
    """Run Python's cyclic garbage collector only in the GUI thread, on a 1 s timer
    (pyqtgraph's ``GarbageCollector``), and return it (``collector.timer.stop()`` and
    ``gc.enable()`` undo it).

    Why: automatic collection runs in whichever thread happens to allocate. When a worker (a
    planner thread compiling numba kernels, the runner) collects a cycle that holds a Qt
    wrapper, Qt destroys that object in the worker, which takes Qt's signal-slot mutex and then
    waits for the GIL, while the GUI thread holds the GIL and waits for the same mutex: the
    console freezes for good. The test suite hung that way on a CI machine."""
    from pyqtgraph.util.garbage_collector import GarbageCollector

    return GarbageCollector(interval=1.0)


def freeze_garbage() -> None:
    """Collect all garbage now, then exclude every object that survives from later collections
    (``gc.freeze``): called when a session starts, so that the GUI thread's collections during
    the session traverse only what the session made. A full collection of a running console's
    200,000 objects took 75 to 100 ms (186 ms beside a busy loop), and the collector of
    :func:`collect_garbage_in_gui_thread` ran one every minute or so in training: the game
    view lost up to ten frames. The objects frozen by an earlier session are unfrozen first,
    so that its garbage is collected now, between sessions."""
    gc.unfreeze()
    gc.collect()
    gc.freeze()


def make_app():
    """The QApplication (the existing one when there is one) with the console's settings,
    collecting garbage in the GUI thread only (:func:`collect_garbage_in_gui_thread`)."""
    global _collector
    import pyqtgraph as pg
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Curriculum Console")
    pg.setConfigOptions(antialias=False)  # plots repaint about 3 x faster (see console.gui.plots)
    if _collector is None:
        _collector = collect_garbage_in_gui_thread()
    return app


SIGNAL_POLL_MS = 200  #: how often Python gets the chance to run a signal handler


def install_signal_handlers(window):
    """Ctrl-C (SIGINT) and SIGTERM quit the console like File > Quit without its questions
    (:meth:`console.gui.main_window.MainWindow.quit_now`), so that a running session's file
    gets its final status. Qt's event loop runs in C, where Python cannot run a handler, so a
    timer hands control back to Python every :data:`SIGNAL_POLL_MS` ms. Returns the timer."""
    from PySide6.QtCore import QTimer

    def handler(_signum, _frame):
        QTimer.singleShot(0, window.quit_now)

    for which in (signal.SIGINT, signal.SIGTERM):
        signal.signal(which, handler)
    timer = QTimer(window)
    timer.timeout.connect(lambda: None)
    timer.start(SIGNAL_POLL_MS)
    return timer


def run_gui() -> int:
    """Open the main window and run the event loop until it closes; the exit status."""
    from console.gui.main_window import MainWindow

    app = make_app()
    window = MainWindow()
    install_signal_handlers(window)
    window.show()
    return int(app.exec())
