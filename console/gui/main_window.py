"""The experimenter's main window: setup, then calibration, then the running session.

:class:`MainWindow` holds the :class:`console.gui.setup_form.SetupForm` and the
:class:`console.gui.session_panel.SessionPanel` on a stack. Start on the setup builds the
session (file included) and opens the :class:`console.gui.wizard.CalibrationWizard`; Finish
shows the session panel; cancelling removes the still-empty file. Review windows open from
the File menu, from the setup (interrupted sessions) and after a session.
"""
from __future__ import annotations

import logging
from pathlib import Path

from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QFileDialog, QLabel, QMainWindow, QMessageBox, QStackedWidget, QWizard

from console.gui.bridge import RunnerBridge
from console.gui.glove_monitor import GloveMonitor
from console.gui.review import ReviewWindow
from console.gui.session_panel import PreparedSession, SessionPanel
from console.gui.setup_form import SetupForm
from console.gui.workers import run_in_worker
from console.gui.wizard import CalibrationWizard
from console.log_file import log_path, setup_logging
from core.errors import ConsoleError
from plugins import registry
from sessions.estimation import make_estimator
from sessions.resources import load_postures
from sessions.resume import config_of, resume_session
from sessions.simulate import build_session
from sessions.warmup import warm_up_curricula

log = logging.getLogger(__name__)


QUIT_NOW = 10  #: ``_quitting`` level of a quit without questions (quit_now)


class MainWindow(QMainWindow):
    """The console. ``warm_up``: compile the numba kernels at start-up (Start waits for it)."""

    def __init__(self, warm_up: bool = True, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Curriculum Console")
        self.setup = SetupForm()
        self.status_labels = {k: QLabel() for k in ("glove", "packets", "ess", "planning", "lsl")}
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
        self._quitting = 0  # closes asked for while a session stops (see closeEvent)

        menu = self.menuBar().addMenu("&File")
        open_action = QAction("&Open session file for review...", self)
        open_action.setShortcut(QKeySequence.Open)
        open_action.triggered.connect(self._browse_review)
        menu.addAction(open_action)
        quit_action = QAction("&Quit", self)
        quit_action.setShortcut(QKeySequence.Quit)
        quit_action.triggered.connect(self.close)
        menu.addAction(quit_action)
        setup_logging()
        help_menu = self.menuBar().addMenu("&Help")
        self.log_action = QAction(f"Log file: {log_path()}", self)
        self.log_action.setToolTip("What the console logged (errors with their details); "
                                   "click to copy the path")
        self.log_action.triggered.connect(self._copy_log_path)
        help_menu.addAction(self.log_action)

        self.setup.start_requested.connect(self.begin_session)
        self.setup.resume_requested.connect(self.resume_session)
        self.setup.review_requested.connect(self.open_review)
        self.panel.review_requested.connect(self.open_review)
        self.panel.new_session_requested.connect(self.show_setup)
        self.panel.ended.connect(self._session_ended)
        self.resize(1280, 820)
        self.warmup = None
        if warm_up:
            self.setup.set_warming_up("Preparing the numerical kernels (numba)...")
            self.warmup = run_in_worker(warm_up_curricula, sorted(registry.available()),
                                        name="numba warm-up", on_progress=self.setup.set_warming_up,
                                        on_result=self._warmed_up, on_error=self._warm_up_failed)
        else:
            self.setup.set_warming_up(None)
        self.setup.scan_output_folder()

    def _warmed_up(self, result) -> None:
        seconds, skipped = result
        self.setup.set_warming_up(None)
        note = f"Numerical kernels ready ({seconds:.1f} s)."
        if skipped:
            note += " Not prepared (they compile at first use): " + "; ".join(skipped)
        self.statusBar().showMessage(note, 10000)

    def _warm_up_failed(self, line: str) -> None:
        """Start is enabled all the same: the kernels then compile at first use."""
        self.setup.set_warming_up(None)
        self.setup.show_error(f"Preparing the numerical kernels failed: {line}. Sessions still "
                              "run; their kernels compile at first use.")

    def _copy_log_path(self) -> None:
        from PySide6.QtWidgets import QApplication

        QApplication.clipboard().setText(str(log_path()))
        self.statusBar().showMessage(f"Copied {log_path()}", 5000)

    # -- session life cycle -------------------------------------------------------------------
    def begin_session(self, config, out: Path) -> None:
        """Build the session and open the calibration wizard; errors go back to the setup."""
        try:
            session = build_session(config, out, estimator=make_estimator(config), pause_at_breaks=True)
        except ConsoleError as exc:
            log.warning("session not built: %s", exc)
            self.setup.show_error(str(exc), getattr(exc, "key", ""))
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
        return RunnerBridge(session.runner, parent=self)

    def resume_session(self, old: Path, new: Path) -> None:
        """Continue an interrupted session into ``new`` with its own glove and settings."""
        try:
            config = config_of(old)
            session = resume_session(old, new, estimator=make_estimator(config), pause_at_breaks=True)
        except (ConsoleError, KeyError, ValueError, OSError) as exc:  # also a damaged file's gaps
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
        self._close_lsl()
        self.prepared.discard()
        self.setup.show_info(f"Calibration cancelled: nothing was recorded and {self.prepared.out} "
                             "was removed. The setup is as you left it.")
        self.prepared = None

    def _close_lsl(self) -> None:
        """Close the LSL outlets of the session being left (they stay open after its end so
        that recorders get every sample)."""
        publisher = getattr(self.prepared.runner.source, "publisher", None) if self.prepared else None
        if publisher is not None:
            publisher.close()

    def show_setup(self) -> None:
        self._close_lsl()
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
        """Quit, after a confirmation when a session runs or waits to start. A running session
        is aborted and the window stays until its file is closed with its final status (the
        panel shows what it waits for); closing again cuts the skill filter's catch-up short,
        and a third time quits even if the runner has not stopped."""
        if self._quitting >= QUIT_NOW:
            pass  # a signal from the terminal: no questions (see quit_now)
        elif self.panel.running and self._quitting:
            if self._quitting == 1:
                question = ("The session file is still being closed (the skill filter is catching "
                            "up). Stop waiting for it and quit as soon as the file is closed?")
            else:
                question = ("The session has still not stopped. Quit anyway? Its file may then say "
                            "\"running\"; `curriculum-console inspect` reads it.")
            if QMessageBox.question(self, "Quit", question, QMessageBox.Yes | QMessageBox.No,
                                    QMessageBox.No) != QMessageBox.Yes:
                event.ignore()
                return
            self._quitting += 1
            if self._quitting == 2:
                self.panel.stop_waiting()
                event.ignore()
                return
        elif self.panel.running:
            answer = QMessageBox.question(
                self, "Quit", "A session is running. Abort it and quit? Everything recorded so far "
                "stays in the file.", QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
            if answer != QMessageBox.Yes:
                event.ignore()
                return
            self._quitting = 1
            self.panel.abort()
            self.statusBar().showMessage("Quitting as soon as the session file is closed...")
            event.ignore()  # closed by _session_ended
            return
        elif self.panel.waiting_to_start:
            answer = QMessageBox.question(
                self, "Quit", "The session has not started. Quit and discard it (its calibration "
                "and its still empty file)?", QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
            if answer != QMessageBox.Yes:
                event.ignore()
                return
        if self.wizard is not None and self.wizard.isVisible():
            if self._quitting >= QUIT_NOW:
                QWizard.reject(self.wizard)  # without the wizard's confirmation
            else:
                self.wizard.reject()
            if self.wizard.isVisible():
                event.ignore()
                return
        if not self.panel.shutdown():
            QMessageBox.warning(self, "Quit", "The session did not stop within 10 s; its file may "
                                "still say \"running\". `curriculum-console inspect` reads it.")
        for window in self.reviews:
            window.close()
        self._close_lsl()
        event.accept()

    def quit_now(self) -> None:
        """Quit without questions (Ctrl-C or SIGTERM in the terminal, see
        :func:`console.gui.app.install_signal_handlers`): a running session is aborted with the
        filter's catch-up cut short, and the window closes once its file has its final status;
        a calibrated session not started is discarded."""
        self._quitting = QUIT_NOW
        if self.panel.running:
            self.statusBar().showMessage("Signal received: stopping the session, then quitting...")
            self.panel.abort()
            self.panel.stop_waiting()
            return  # closed by _session_ended
        self.close()

    def _session_ended(self, _status: str) -> None:
        """Quit now if the experimenter asked to while the session stopped."""
        if self._quitting:
            self.panel.thread.join(5.0)  # it ends right after reporting the end
            self.close()
