"""The experimenter's main window: setup, then calibration, then the running session.

:class:`MainWindow` holds the :class:`console.gui.setup_form.SetupForm` and the
:class:`console.gui.session_panel.SessionPanel` on a stack. Start on the setup builds the
session (file included) and opens the :class:`console.gui.wizard.CalibrationWizard`; Finish
shows the session panel; cancelling removes the still-empty file. Review windows open from
the File menu, from the setup (interrupted sessions) and after a session.
"""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QFileDialog, QLabel, QMainWindow, QMessageBox, QStackedWidget

from console.gui.bridge import RunnerBridge
from console.gui.glove_monitor import GloveMonitor
from console.gui.review import ReviewWindow
from console.gui.session_panel import PreparedSession, SessionPanel
from console.gui.setup_form import SetupForm
from console.gui.warmup import WarmUp
from console.gui.wizard import CalibrationWizard
from core.errors import ConsoleError
from plugins import registry
from sessions.estimation import make_estimator
from sessions.resources import load_postures
from sessions.resume import config_of, resume_session
from sessions.simulate import build_session


class MainWindow(QMainWindow):
    """The console. ``warm_up``: compile the numba kernels at start-up (Start waits for it)."""

    def __init__(self, warm_up: bool = True, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Curriculum Console")
        self.setup = SetupForm()
        self.status_labels = {k: QLabel() for k in ("glove", "packets", "ess", "planning")}
        for label in self.status_labels.values():
            self.statusBar().addPermanentWidget(label)
        self.panel = SessionPanel(self.status_labels)
        self.stack = QStackedWidget()
        self.stack.addWidget(self.setup)
        self.stack.addWidget(self.panel)
        self.setCentralWidget(self.stack)
        self.wizard: CalibrationWizard | None = None
        self.reviews: list[ReviewWindow] = []
        self.prepared: PreparedSession | None = None

        menu = self.menuBar().addMenu("&File")
        open_action = QAction("&Open session file for review...", self)
        open_action.setShortcut(QKeySequence.Open)
        open_action.triggered.connect(self._browse_review)
        menu.addAction(open_action)
        quit_action = QAction("&Quit", self)
        quit_action.setShortcut(QKeySequence.Quit)
        quit_action.triggered.connect(self.close)
        menu.addAction(quit_action)

        self.setup.start_requested.connect(self.begin_session)
        self.setup.resume_requested.connect(self.resume_session)
        self.setup.review_requested.connect(self.open_review)
        self.panel.review_requested.connect(self.open_review)
        self.panel.new_session_requested.connect(self.show_setup)
        self.resize(1280, 820)
        self.warmup = None
        if warm_up:
            self.warmup = WarmUp(sorted(registry.available()), self)
            self.warmup.progress.connect(self.setup.set_warming_up, Qt.QueuedConnection)
            self.warmup.done.connect(self._warmed_up, Qt.QueuedConnection)
            self.setup.set_warming_up("Preparing the numerical kernels (numba)...")
            self.warmup.start()
        else:
            self.setup.set_warming_up(None)
        self.setup.scan_output_folder()

    def _warmed_up(self, seconds: float, skipped: list) -> None:
        self.setup.set_warming_up(None)
        note = f"Numerical kernels ready ({seconds:.1f} s)."
        if skipped:
            note += " Not prepared (they compile at first use): " + "; ".join(skipped)
        self.statusBar().showMessage(note, 10000)

    # -- session life cycle -------------------------------------------------------------------
    def begin_session(self, config, out: Path) -> None:
        """Build the session and open the calibration wizard; errors go back to the setup."""
        try:
            session = build_session(config, out, estimator=make_estimator(config), pause_at_breaks=True)
        except ConsoleError as exc:
            self.setup.show_error(str(exc))
            return
        bridge = self._bridge(session)
        monitor = GloveMonitor(session.source, config["calibration.settle_s"],
                               config["calibration.hold_s"], config["glove.read_timeout_s"])
        self.prepared = PreparedSession(session, config, out, bridge, monitor)
        self.wizard = CalibrationWizard(session.runner, monitor, load_postures(),
                                        config["calibration.postures"], parent=self)
        self.wizard.accepted.connect(self._calibrated)
        self.wizard.rejected.connect(self._calibration_cancelled)
        self.setup.setEnabled(False)
        self.wizard.start()

    def _bridge(self, session) -> RunnerBridge:
        """Connect a built session's news to the GUI as signals (with the simulated
        participant's truth when it has one)."""
        bridge = RunnerBridge(truth=getattr(session.source, "truth", None), parent=self)
        session.runner.listeners.append(bridge.listener)
        return bridge

    def resume_session(self, old: Path, new: Path) -> None:
        """Continue an interrupted session into ``new`` with its own glove and settings."""
        try:
            config = config_of(old)
            session = resume_session(old, new, estimator=make_estimator(config), pause_at_breaks=True)
        except ConsoleError as exc:
            self.setup.show_error(f"{old.name} cannot be resumed: {exc}")
            return
        bridge = self._bridge(session)
        self.prepared = PreparedSession(session, config, new, bridge, resumed_from=old)
        self._show_prepared()

    def _calibrated(self) -> None:
        self.setup.setEnabled(True)
        self._show_prepared()

    def _show_prepared(self) -> None:
        self.panel.prepare(self.prepared)
        self.stack.setCurrentWidget(self.panel)

    def _calibration_cancelled(self) -> None:
        self.setup.setEnabled(True)
        self.prepared.discard()
        self.setup.show_info(f"Calibration cancelled: nothing was recorded and {self.prepared.out} "
                             "was removed. The setup is as you left it.")
        self.prepared = None

    def show_setup(self) -> None:
        self.prepared = None
        self.stack.setCurrentWidget(self.setup)
        self.setup.suggest_output()
        self.setup.scan_output_folder()

    # -- review -------------------------------------------------------------------------------
    def _browse_review(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open session file", "", "Session files (*.h5)")
        if path:
            self.open_review(path)

    def open_review(self, path) -> ReviewWindow:
        window = ReviewWindow(path)
        window.show()
        self.reviews.append(window)
        return window

    # -- closing ------------------------------------------------------------------------------
    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        question = None
        if self.panel.running:
            question = ("A session is running. Abort it and quit? Everything recorded so far "
                        "stays in the file.")
        elif self.panel.waiting_to_start:
            question = ("The session has not started. Quit and discard it (its calibration "
                        "and its still empty file)?")
        if question is not None:
            answer = QMessageBox.question(self, "Quit", question, QMessageBox.Yes | QMessageBox.No,
                                          QMessageBox.No)
            if answer != QMessageBox.Yes:
                event.ignore()
                return
        if self.wizard is not None and self.wizard.isVisible():
            self.wizard.reject()
            if self.wizard.isVisible():
                event.ignore()
                return
        if not self.panel.shutdown():
            QMessageBox.warning(self, "Quit", "The session did not stop within 10 s; its file may "
                                "still say \"running\". `curriculum-console inspect` reads it.")
        for window in self.reviews:
            window.close()
        event.accept()
