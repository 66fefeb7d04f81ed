"""The start-up progress of the numba kernels: :func:`sessions.warmup.warm_up_curriculum`
(one tiny simulated session per curriculum) in a worker thread, reported as Qt signals, so
that no kernel is compiled for the first time inside a trial and the GUI stays live."""
from __future__ import annotations

import threading
import time

from PySide6.QtCore import QObject, Signal

from core.errors import ConsoleError
from sessions.warmup import warm_up_curriculum


class WarmUp(QObject):
    """Warms up ``curricula`` in a worker thread. ``progress(text)`` before each one,
    ``done(seconds, skipped)`` at the end, ``skipped`` holding "name: why" for curricula whose
    tiny session could not be built with default settings (they compile at first use)."""

    progress = Signal(str)
    done = Signal(float, list)

    def __init__(self, curricula, parent=None):
        super().__init__(parent)
        self.curricula = list(curricula)
        self._thread = threading.Thread(target=self._run, name="numba-warm-up", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        t0 = time.perf_counter()
        skipped = []
        for name in self.curricula:
            self.progress.emit(f"Preparing the numerical kernels (numba) for curriculum '{name}'...")
            try:
                warm_up_curriculum(name)
            except ConsoleError as exc:
                skipped.append(f"{name}: {exc}")
        self.done.emit(time.perf_counter() - t0, skipped)
