"""The experimenter's view of a running session: controls, the game, the skill plots, the log.

A :class:`PreparedSession` is a built session (runner, glove, file) between setup and run.
:class:`SessionPanel` runs it in a :class:`console.gui.bridge.SessionThread` once the
experimenter clicks Start, and then, on a 60 Hz QTimer, reads ``runner.snapshot()`` to draw
the game (a copy here and the participant's window) and to keep the controls and messages
right; per-trial news arrives as queued signals and updates the plots once per trial.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import (QComboBox, QGroupBox, QHBoxLayout, QLabel, QMessageBox,
                               QPlainTextEdit, QPushButton, QSplitter, QVBoxLayout, QWidget)

from console.gui.bridge import RunnerBridge, SessionThread
from console.gui.game_view import GameView, ParticipantWindow, game_state
from console.gui.plots import LivePlots, SkillSeries
from sessions.session_file import read_session

POLL_MS = 16  #: display refresh of the game (about 60 Hz)
STATUS_EVERY = 30  #: polls between status bar refreshes (about 2 Hz)


@dataclass
class PreparedSession:
    """A built session that has not run yet: the session (runner, glove source, writer) from
    :func:`sessions.simulate.build_session` or :func:`sessions.resume.resume_session`, its
    config, the file, the bridge carrying its news, the glove monitor the wizard used (None
    for a resumed session, which keeps its calibration) and, when resumed, the interrupted
    file."""

    session: object
    config: object
    out: Path
    bridge: RunnerBridge
    monitor: object | None = None
    resumed_from: Path | None = None

    @property
    def runner(self):
        return self.session.runner

    def discard(self) -> None:
        """Give up before running: stop the glove, close and remove the file (it holds
        nothing but its attributes and, when resumed, a copy of the interrupted file's data,
        which stays in that file)."""
        if self.monitor is not None:
            self.monitor.stop()
        if self.session.writer is not None:
            self.session.writer.close("aborted")
        self.out.unlink(missing_ok=True)


def messages(snap, familiarization_left: float | None) -> tuple[str, str]:
    """(participant's text, experimenter's text) for a snapshot while the session runs."""
    if snap.phase == "familiarization":
        left = max(0.0, familiarization_left or 0.0)
        return (f"Move freely\n{left:.0f} s",
                f"Familiarization: {left:.1f} s of free movement left")
    if snap.phase == "break" and snap.paused:
        done = snap.block - 1
        return (f"Break\nBlock {snap.block} comes next",
                f"Block {done} done ({snap.trial} of {snap.trials_total} trials). Break: click "
                f"'Continue with block {snap.block}' when the participant is ready.")
    if snap.status == "paused":
        return "Paused", "Paused. Click Resume to continue."
    if snap.status == "disconnected":
        return "Please wait", f"Glove disconnected: {snap.message}"
    if snap.paused:
        return "", "Pausing at the end of this trial..."
    if snap.phase == "training":
        return "", f"Training: block {snap.block}, trial {min(snap.trial + 1, snap.trials_total)} of {snap.trials_total}"
    return "", snap.phase


class SessionPanel(QWidget):
    """Controls, game copy, plots and event log of one session at a time."""

    review_requested = Signal(object)
    new_session_requested = Signal()

    def __init__(self, status_labels: dict[str, QLabel], parent=None):
        super().__init__(parent)
        self.status_labels = status_labels
        self.prepared: PreparedSession | None = None
        self.thread: SessionThread | None = None
        self.final_status: str | None = None
        self.last_score: int | None = None
        self.total_score = 0
        self._fam_t0 = None
        self._polls = 0
        self._ess = None
        self._planning = None

        self.title = QLabel()
        self.title.setWordWrap(True)
        self.progress = QLabel()
        self.message = QLabel()
        self.message.setWordWrap(True)
        self.message.setStyleSheet("font-size: 15px; font-weight: bold")
        self.start_button = QPushButton("Start")
        self.start_button.setToolTip("familiarization, then the training blocks")
        self.pause_button = QPushButton("Pause")
        self.resume_button = QPushButton("Resume")
        self.abort_button = QPushButton("Abort...")
        self.skip_button = QPushButton("Skip to next block")
        self.skip_button.setToolTip("end this block after the running trial; its remaining trials are not run")
        self.review_button = QPushButton("Review this session")
        self.new_button = QPushButton("New session")
        self.start_button.clicked.connect(self.start)
        self.pause_button.clicked.connect(self.pause)
        self.resume_button.clicked.connect(self.resume)
        self.abort_button.clicked.connect(self.confirm_abort)
        self.skip_button.clicked.connect(self.skip_block)
        self.review_button.clicked.connect(lambda: self.review_requested.emit(self.prepared.out))
        self.new_button.clicked.connect(self.request_new_session)
        controls = QHBoxLayout()
        for b in (self.start_button, self.pause_button, self.resume_button, self.skip_button,
                  self.abort_button):
            controls.addWidget(b)
        after = QHBoxLayout()
        after.addWidget(self.review_button)
        after.addWidget(self.new_button)

        self.screen_choice = QComboBox()
        self.show_participant = QPushButton("Show participant window")
        self.show_participant.clicked.connect(self.open_participant_window)
        screen_row = QHBoxLayout()
        screen_row.addWidget(QLabel("Participant screen"))
        screen_row.addWidget(self.screen_choice, 1)
        screen_row.addWidget(self.show_participant)
        self.participant_window = ParticipantWindow()

        self.game = GameView()
        self.game.setMinimumSize(260, 260)
        self.log = QPlainTextEdit()
        self.log.setReadOnly(True)
        self.log.setMaximumBlockCount(5000)

        left = QVBoxLayout()
        left.addWidget(self.title)
        left.addWidget(self.progress)
        left.addWidget(self.message)
        left.addLayout(controls)
        left.addLayout(after)
        left.addLayout(screen_row)
        left.addWidget(self.game, 1)
        left_widget = QWidget()
        left_widget.setLayout(left)
        log_box = QGroupBox("Event log")
        QVBoxLayout(log_box).addWidget(self.log)
        self.plots_holder = QVBoxLayout()
        right = QSplitter(Qt.Vertical)
        plots_widget = QWidget()
        plots_widget.setLayout(self.plots_holder)
        right.addWidget(plots_widget)
        right.addWidget(log_box)
        right.setSizes([640, 160])
        split = QSplitter(Qt.Horizontal)
        split.addWidget(left_widget)
        split.addWidget(right)
        split.setSizes([420, 860])
        layout = QVBoxLayout(self)
        layout.addWidget(split)
        self.plots: LivePlots | None = None

        self.timer = QTimer(self)
        self.timer.setInterval(POLL_MS)
        self.timer.setTimerType(Qt.PreciseTimer)
        self.timer.timeout.connect(self.poll)

    # -- life cycle ---------------------------------------------------------------------------
    def prepare(self, prepared: PreparedSession) -> None:
        """Show a calibrated (or resumed) session, ready to start."""
        self.prepared = prepared
        self.thread = None
        self.final_status = None
        self.last_score, self.total_score = None, 0
        self._fam_t0 = self._ess = self._planning = None
        c = prepared.config
        self.title.setText(
            f"<b>Participant {c['session.participant']}</b>, curriculum {c['session.curriculum']}, "
            f"glove {prepared.runner.source.describe()}<br>file {prepared.out}")
        if self.plots is not None:
            self.plots_holder.removeWidget(self.plots)
            self.plots.deleteLater()
        self.plots = LivePlots(estimator=prepared.runner.estimator is not None)
        self.plots_holder.addWidget(self.plots)
        if prepared.resumed_from is not None:
            self.plots.show_series(SkillSeries.from_session(read_session(prepared.resumed_from)))
        b = prepared.bridge
        b.trial.connect(self._trial, Qt.QueuedConnection)
        b.estimate.connect(self._estimate, Qt.QueuedConnection)
        b.decision.connect(self._decision, Qt.QueuedConnection)
        b.event.connect(self._event, Qt.QueuedConnection)
        b.finished.connect(self._finished, Qt.QueuedConnection)
        b.failed.connect(self._failed, Qt.QueuedConnection)
        self.screen_choice.clear()
        for screen in QGuiApplication.screens():
            g = screen.geometry()
            self.screen_choice.addItem(f"{screen.name()} ({g.width()} x {g.height()})", screen)
        if self.screen_choice.count() > 1:
            self.screen_choice.setCurrentIndex(1)  # a second screen is usually the participant's
        self.log.clear()
        m = prepared.runner.mapping
        if prepared.resumed_from is not None:
            done = len(prepared.runner.history)
            self.note(f"resuming {prepared.resumed_from.name} after {done} completed trials")
            self.message.setText(f"Resuming after {done} completed trials (no calibration, no "
                                 "familiarization). Show the participant window, then click Start.")
        else:
            self.note(f"calibrated: 4 synergies explain {m.explained:.1%} of the variance")
            self.message.setText("Calibration done. Show the participant window, then click Start.")
        self.progress.setText(f"{c['protocol.blocks']} blocks x {c['protocol.trials_per_block']} trials")
        self._set_buttons(started=False, running=False, paused=False, phase="idle")
        self.game.show_state(game_state(prepared.runner.snapshot(), "", "Get ready"))

    def start(self) -> None:
        """Run the session: familiarization, then training, in the runner's thread."""
        p = self.prepared
        self.thread = SessionThread(p.runner, p.bridge, before=p.monitor.stop if p.monitor else None)
        self.note("session started")
        self.thread.start()
        self.timer.start()
        self._set_buttons(started=True, running=True, paused=False, phase="familiarization")

    def pause(self) -> None:
        self.prepared.runner.pause()
        self.note("pause requested (takes effect at the end of the running trial)")
        self.poll()

    def resume(self) -> None:
        self.prepared.runner.resume()
        self.poll()

    def skip_block(self) -> None:
        self.prepared.runner.skip_block()
        self.note("skip requested: this block ends after the running trial")
        self.skip_button.setEnabled(False)

    def confirm_abort(self) -> None:
        answer = QMessageBox.question(
            self, "Abort the session",
            "Abort the session now? Everything recorded so far stays in the file, which is "
            "marked \"aborted\".", QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
        if answer == QMessageBox.Yes:
            self.abort()

    def abort(self) -> None:
        self.note("abort requested")
        self.prepared.runner.abort()

    def request_new_session(self) -> None:
        """Back to the setup; a calibrated session not started yet is discarded (confirmed)."""
        if self.waiting_to_start:
            answer = QMessageBox.question(
                self, "New session", "This session has not started. Discard it (its calibration "
                "and its still empty file)?", QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
            if answer != QMessageBox.Yes:
                return
            self.prepared.discard()
            self.prepared = None
        self.new_session_requested.emit()

    @property
    def running(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    @property
    def waiting_to_start(self) -> bool:
        return self.prepared is not None and self.thread is None

    def shutdown(self, timeout: float = 10.0) -> bool:
        """Stop whatever runs (the app is closing): abort a running session and wait for its
        file to close, or discard a calibrated session not started. True when all stopped."""
        self.timer.stop()
        self.participant_window.close()
        if self.running:
            self.prepared.runner.abort()
            return self.thread.join(timeout)
        if self.waiting_to_start:
            self.prepared.discard()
            self.prepared = None
        return True

    def open_participant_window(self) -> None:
        screen = self.screen_choice.currentData() or QGuiApplication.primaryScreen()
        full = QGuiApplication.platformName() != "offscreen"
        self.participant_window.show_on(screen, full_screen=full)

    # -- news from the runner -----------------------------------------------------------------
    def note(self, text: str) -> None:
        """A line in the event log from the console itself."""
        self.log.appendPlainText(f"{time.strftime('%H:%M:%S')}  console     {text}")

    def _event(self, event) -> None:
        t, kind, message = event
        self.log.appendPlainText(f"{t:10.2f} s  {kind:<11} {message}")

    def _trial(self, news) -> None:
        self.last_score = news.score
        self.total_score += news.score
        self.plots.add_trial(news)

    def _estimate(self, estimate) -> None:
        self._ess = estimate[1].get("ess")
        self.plots.add_estimate(estimate)

    def _decision(self, news) -> None:
        self._planning = (news[2], news[3])
        self.plots.show_decision(news)

    def _finished(self, status: str) -> None:
        self._end(status, None)

    def _failed(self, message: str) -> None:
        self._end("aborted", message)

    def _end(self, status, error):
        self.timer.stop()
        self.plots.flush()
        self.final_status = status
        self.poll()
        n = len(self.prepared.runner.history)
        if error:
            self.message.setStyleSheet("font-size: 15px; font-weight: bold; color: #b00000")
            self.message.setText(f"The session stopped with an error: {error}. The {n} trials "
                                 f"completed before it are saved in {self.prepared.out}.")
            self.note(f"error: {error}")
        else:
            self.message.setStyleSheet("font-size: 15px; font-weight: bold")
            self.message.setText(f"Session {status}: {n} trials; saved to {self.prepared.out}.")
        self.note(f"session {status}; file {self.prepared.out} closed")
        text = "Thank you! The session is over." if status == "completed" else "The session has ended."
        state = game_state(self.prepared.runner.snapshot(), self._score_text(), text)
        self.game.show_state(state)
        self.participant_window.view.show_state(state)
        self._set_buttons(started=True, running=False, paused=False, phase="done")

    # -- the 60 Hz display --------------------------------------------------------------------
    def _score_text(self) -> str:
        if self.last_score is None:
            return ""
        return f"Score {self.last_score}   total {self.total_score}"

    def poll(self) -> None:
        """Draw the runner's latest state (called at about 60 Hz while the session runs)."""
        snap = self.prepared.runner.snapshot()
        if snap.phase == "familiarization" and self._fam_t0 is None:
            self._fam_t0 = time.monotonic()
        fam_left = None
        if self._fam_t0 is not None:
            fam_left = self.prepared.config["protocol.familiarization_s"] - (time.monotonic() - self._fam_t0)
        if self.final_status is None:
            participant_text, experimenter_text = messages(snap, fam_left)
            self.message.setText(experimenter_text)
            state = game_state(snap, self._score_text(), participant_text)
            self.game.show_state(state)
            if self.participant_window.isVisible():
                self.participant_window.view.show_state(state)
            self._set_buttons(started=True, running=self.running, paused=snap.paused, phase=snap.phase,
                              block=snap.block)
        self.progress.setText(f"block {min(snap.block, self.prepared.config['protocol.blocks'])} of "
                              f"{self.prepared.config['protocol.blocks']}, {snap.trial} of "
                              f"{snap.trials_total} trials done")
        self._polls += 1
        if self._polls % STATUS_EVERY == 1 or self.final_status is not None:
            self._update_status()

    def _update_status(self) -> None:
        source = self.prepared.runner.source
        st = source.status()
        state = ("released (session over)" if self.final_status is not None
                 else "connected" if st.connected else "DISCONNECTED")
        self.status_labels["glove"].setText(f"glove: {source.describe()}, {state}")
        self.status_labels["packets"].setText(
            f"packets/s: {st.packets_per_s:.0f}" if st.frames else
            ("packets/s: virtual clock" if source.virtual_clock else "packets/s: not reported"))
        self.status_labels["ess"].setText(
            "ESS: no estimator" if self.prepared.runner.estimator is None else
            (f"ESS: {self._ess:.0f}" if self._ess is not None and np.isfinite(self._ess) else "ESS: -"))
        if self._planning is None:
            self.status_labels["planning"].setText("planning: -")
        else:
            planning, waited = self._planning
            shown = f"{planning:.0f} ms" if np.isfinite(planning) else "none (fallback)"
            self.status_labels["planning"].setText(f"planning: {shown}, game waited {waited:.0f} ms")

    def _set_buttons(self, started, running, paused, phase, block=1) -> None:
        self.start_button.setEnabled(not started)
        self.pause_button.setEnabled(running and not paused and phase in ("familiarization", "training"))
        self.resume_button.setEnabled(running and paused)
        self.resume_button.setText(f"Continue with block {block}" if phase == "break" else "Resume")
        self.abort_button.setEnabled(running)
        self.skip_button.setEnabled(running and not paused and phase == "training")
        self.review_button.setEnabled(phase == "done")
        self.new_button.setEnabled(not running)
