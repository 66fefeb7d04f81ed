"""The experimenter's view of a running session: controls, the game, the skill plots, the log.

A :class:`PreparedSession` is a built session (runner, glove, file) between setup and run.
:class:`SessionPanel` runs it in a :class:`console.gui.bridge.SessionThread` once the
experimenter clicks Start, and then, on a 60 Hz QTimer, reads ``runner.snapshot()`` to draw
the game (a copy here and the participant's window) and to keep the controls and messages
right; per-trial news arrives as queued signals and updates the plots once per trial.
"""
from __future__ import annotations

import errno
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import (QComboBox, QGroupBox, QHBoxLayout, QLabel, QMessageBox,
                               QPlainTextEdit, QPushButton, QSplitter, QVBoxLayout, QWidget)

from console.gui import live_views
from console.gui.app import freeze_garbage
from console.gui.bridge import RunnerBridge, SessionThread
from console.gui.game_view import GameView, ParticipantWindow, game_state
from console.gui.plots import LivePlots, SkillSeries
from sessions.events import DecisionMade, EstimateReady, LogEntry, TrialFinished
from sessions.session_file import read_session

POLL_MS = 16  #: display refresh of the game (about 60 Hz)
#: a poll in training that found no new sample looks again this much later (ms), until the
#: next poll is due: a sample the runner delivered a few ms late (a busy machine) is then shown
#: at once, not a whole poll later, which lost two frames in a row beside a busy loop (issue 14)
LOOK_AGAIN_MS = 4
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


def disk_full(message: str) -> bool:
    """Whether an error message says the disk is full (ENOSPC, as the OS or HDF5 word it)."""
    text = message.lower()
    return any(w in text for w in ("no space left", "disk is full", "disk full", "enospc",
                                   f"errno {errno.ENOSPC}]", "not enough space"))


def carried_score(data) -> tuple[int | None, int]:
    """(last score, total score) of an interrupted session's completed trials, which a
    resumed session carries on from (None, 0 without any)."""
    trials = data.tables.get("trials", {})
    if "score" not in trials or "interrupted" not in trials:
        return None, 0
    scores = np.asarray(trials["score"])[np.asarray(trials["interrupted"]) == 0]
    return (int(scores[-1]) if len(scores) else None), int(scores.sum())


def messages(snap, familiarization_left: float | None, behind_at_end: int = 0) -> tuple[str, str]:
    """(participant's text, experimenter's text) for a snapshot while the session runs;
    ``behind_at_end``: trials the estimator was behind when the session ended."""
    if snap.status == "finishing" and snap.estimates_behind:
        total = max(behind_at_end, snap.estimates_behind)
        return ("Please wait",
                f"Closing the session file: waiting for the skill filter to catch up, "
                f"{total - snap.estimates_behind} of {total} trials estimated. 'Stop waiting' "
                "ends the estimates here (the file's events say after which trial).")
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
        then = ("stays paused when the glove is back (Resume takes the pause back)" if snap.paused
                else "goes on by itself when the glove is back (Pause keeps it paused then)")
        return "Please wait", f"On hold: {snap.message}. The session {then}."
    if snap.paused:
        return "", "Pausing at the end of this trial..."
    back = " (glove reconnected)" if snap.message.startswith("glove reconnected") else ""
    if snap.phase == "training":
        return "", (f"Training: block {snap.block}, trial {min(snap.trial + 1, snap.trials_total)} "
                    f"of {snap.trials_total}{back}")
    return "", snap.phase + back


class SessionPanel(QWidget):
    """Controls, game copy, plots and event log of one session at a time."""

    review_requested = Signal(object)
    new_session_requested = Signal()
    ended = Signal(str)  #: the session's file is closed, with this status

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
        self.stop_wait_button = QPushButton("Stop waiting")
        self.stop_wait_button.setToolTip("give up the skill estimates the filter has not delivered yet "
                                         "and close the file now")
        self.stop_wait_button.clicked.connect(self.stop_waiting)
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
                  self.abort_button, self.stop_wait_button):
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
        self.extra_views: list[QWidget] = []  # the registered live views (console.gui.live_views)

        self.timer = QTimer(self)
        self.timer.setInterval(POLL_MS)
        self.timer.setTimerType(Qt.PreciseTimer)
        self.timer.timeout.connect(self.poll)
        self._look_again = QTimer(self)
        self._look_again.setSingleShot(True)
        self._look_again.setInterval(LOOK_AGAIN_MS)
        self._look_again.setTimerType(Qt.PreciseTimer)
        self._look_again.timeout.connect(self._late_frame)

    # -- life cycle ---------------------------------------------------------------------------
    def prepare(self, prepared: PreparedSession) -> None:
        """Show a calibrated (or resumed) session, ready to start."""
        self.prepared = prepared
        self.thread = None
        self.final_status = None
        self.last_score, self.total_score = None, 0
        self._fam_t0 = self._ess = self._planning = None
        self._behind_at_end = 0
        c = prepared.config
        self.title.setText(
            f"<b>Participant {c['session.participant']}</b>, curriculum {c['session.curriculum']}, "
            f"glove {prepared.runner.source.describe()}<br>file {prepared.out}")
        if self.plots is not None:
            self.plots_holder.removeWidget(self.plots)
            self.plots.deleteLater()
        self.plots = LivePlots(estimator=prepared.runner.estimator is not None)
        self.plots.follow_frames()  # their redraws start right after a game frame (poll)
        self.plots_holder.addWidget(self.plots)
        for view in self.extra_views:
            self.plots_holder.removeWidget(view)
            view.deleteLater()
        self.extra_views, view_problems = live_views.build(prepared.bridge, self)
        for view in self.extra_views:
            self.plots_holder.addWidget(view)
        if prepared.resumed_from is not None:
            earlier = read_session(prepared.resumed_from)
            self.plots.show_series(SkillSeries.from_session(earlier))
            self.last_score, self.total_score = carried_score(earlier)
        b = prepared.bridge
        b.subscribe(TrialFinished, self._trial)
        b.subscribe(EstimateReady, self._estimate)
        b.subscribe(DecisionMade, self._decision)
        b.subscribe(LogEntry, self._event)
        b.finished.connect(self._finished, Qt.QueuedConnection)
        b.failed.connect(self._failed, Qt.QueuedConnection)
        self.screen_choice.clear()
        for screen in QGuiApplication.screens():
            g = screen.geometry()
            self.screen_choice.addItem(f"{screen.name()} ({g.width()} x {g.height()})", screen)
        if self.screen_choice.count() > 1:
            self.screen_choice.setCurrentIndex(1)  # a second screen is usually the participant's
        self.log.clear()
        for problem in view_problems:
            self.note(problem)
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
        freeze_garbage()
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
        """Ask, then end the block after the running trial (in the last block: the session,
        marked "aborted" so that it can be resumed later)."""
        snap = self.prepared.runner.snapshot()
        blocks = self.prepared.config["protocol.blocks"]
        if snap.block >= blocks:
            question = (f"Block {snap.block} is the last block: skipping it ends the session now, "
                        f"after {snap.trial} of {snap.trials_total} trials. The file keeps "
                        "everything and is marked \"aborted\" (it can be resumed later). End the "
                        "session?")
        else:
            question = (f"End block {snap.block} after the running trial and go on with block "
                        f"{snap.block + 1}? Its remaining trials are not run.")
        answer = QMessageBox.question(self, "Skip to next block", question,
                                      QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
        if answer != QMessageBox.Yes or not self.running:
            return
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

    def stop_waiting(self) -> None:
        """Cut the skill filter's catch-up short; the file closes with the estimates so far."""
        self.note("stop waiting for the skill filter: the estimates end here")
        self.prepared.runner.stop_estimating()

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
        self._look_again.stop()
        self.participant_window.close()
        if self.running:
            self.prepared.runner.abort()
            return self.thread.join(timeout)
        if self.waiting_to_start:
            self.prepared.discard()
            self.prepared = None
        return True

    def open_participant_window(self) -> None:
        """Show the game on the chosen screen, with what the participant should see now. Full
        screen on a screen of its own; on the console's own screen a window beside the
        console's controls, so that it never hides them."""
        screen = self.screen_choice.currentData() or QGuiApplication.primaryScreen()
        shared = screen is self.window().screen()
        full = QGuiApplication.platformName() != "offscreen" and not shared
        self.participant_window.show_on(screen, full_screen=full, beside=shared)
        self.participant_window.view.show_state(self.game.state)
        if shared:
            self.note("the participant window is on the console's screen: a window, not full screen")

    # -- news from the runner -----------------------------------------------------------------
    def note(self, text: str) -> None:
        """A line in the event log from the console itself."""
        self.log.appendPlainText(f"{time.strftime('%H:%M:%S')}  console     {text}")

    def _event(self, event: LogEntry) -> None:
        self.log.appendPlainText(f"{event.t:10.2f} s  {event.kind:<11} {event.message}")

    def _trial(self, event: TrialFinished) -> None:
        self.last_score = event.score
        self.total_score += event.score
        self.plots.add_trial(event)

    def _estimate(self, event: EstimateReady) -> None:
        self._ess = event.row.get("ess")
        self.plots.add_estimate(event)

    def _decision(self, event: DecisionMade) -> None:
        self._planning = (event.planning_ms, event.waited_ms)
        self.plots.show_decision(event)

    def _finished(self, status: str) -> None:
        self._end(status, None)

    def _failed(self, message: str) -> None:
        self._end("aborted", message)
        self._show_error_dialog(message)

    def _show_error_dialog(self, message: str) -> None:
        """A dialog (not blocking the GUI) for a session stopped by an error; a full disk is
        recognised by its error text and said in plain words."""
        out = self.prepared.out
        n = len(self.prepared.runner.history)
        if disk_full(message):
            try:
                free = f" ({shutil.disk_usage(out.parent).free / 1e6:.0f} MB free now)"
            except OSError:
                free = ""
            text = (f"The disk holding {out} is full{free}. The session was stopped after {n} "
                    "completed trials; what reached the disk before is kept in the file "
                    "(`curriculum-console inspect` lists it, and it can be resumed from the setup). "
                    "Free some space before the next session.")
        else:
            text = (f"The session stopped with an error: {message}. The {n} trials completed "
                    f"before it are kept in {out}.")
        self.error_box = QMessageBox(QMessageBox.Critical, "Session stopped", text, QMessageBox.Ok, self)
        self.error_box.open()

    def _end(self, status, error):
        self.timer.stop()
        self._look_again.stop()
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
        self.ended.emit(status)

    # -- the 60 Hz display --------------------------------------------------------------------
    def _score_text(self) -> str:
        if self.last_score is None:
            return ""
        return f"Score {self.last_score}   total {self.total_score}"

    def poll(self) -> None:
        """Draw the runner's latest state (called at about 60 Hz while the session runs)."""
        alive = self.running  # before the snapshot: a session ending after it is still running in it
        snap = self.prepared.runner.snapshot()
        if snap.phase == "familiarization" and self._fam_t0 is None:
            self._fam_t0 = time.monotonic()
        if self.final_status is None:
            if snap.status == "finishing":
                self._behind_at_end = max(self._behind_at_end, snap.estimates_behind)
            if not self._show_game(snap, alive) and snap.phase == "training":
                self._look_again.start()
            self.plots.frame()
        self.progress.setText(f"block {min(snap.block, self.prepared.config['protocol.blocks'])} of "
                              f"{self.prepared.config['protocol.blocks']}, {snap.trial} of "
                              f"{snap.trials_total} trials done")
        self._polls += 1
        if self._polls % STATUS_EVERY == 1 or self.final_status is not None:
            self._update_status()

    def _show_game(self, snap, alive: bool) -> bool:
        """Hand the game views the state of ``snap`` (they paint it if it changed), and set the
        buttons from the same snapshot, so that a text and the buttons it names never disagree
        (``alive``: the session thread ran when the snapshot was taken); True if it changed."""
        self._set_buttons(started=True, running=alive, paused=snap.paused, phase=snap.phase,
                          block=snap.block, finishing=snap.status == "finishing")
        fam_left = None
        if self._fam_t0 is not None:
            fam_left = self.prepared.config["protocol.familiarization_s"] - (time.monotonic() - self._fam_t0)
        participant_text, experimenter_text = messages(snap, fam_left, self._behind_at_end)
        self.message.setText(experimenter_text)
        state = game_state(snap, self._score_text(), participant_text)
        if self.participant_window.isVisible():
            self.participant_window.view.show_state(state)
        return self.game.show_state(state)

    def _late_frame(self) -> None:
        """The poll found no new sample: look again, and again until the next poll is due."""
        if self.final_status is not None or not self.timer.isActive():
            return
        alive = self.running  # before the snapshot, as in poll
        if not self._show_game(self.prepared.runner.snapshot(), alive) \
                and self.timer.remainingTime() > LOOK_AGAIN_MS:
            self._look_again.start()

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
        if "lsl" in self.status_labels:
            publisher = getattr(source, "publisher", None)
            self.status_labels["lsl"].setText(publisher.status_text() if publisher else "LSL off")
        for label in self.status_labels.values():  # a narrow window must not cut a state short
            label.setMinimumWidth(label.sizeHint().width())

    def _set_buttons(self, started, running, paused, phase, block=1, finishing=False) -> None:
        running_on = running and not finishing
        self.start_button.setEnabled(not started)
        self.pause_button.setEnabled(running_on and not paused and phase in ("familiarization", "training"))
        self.resume_button.setEnabled(running_on and paused)
        self.resume_button.setText(f"Continue with block {block}" if phase == "break" else "Resume")
        self.abort_button.setEnabled(running_on)
        self.skip_button.setEnabled(running_on and not paused and phase == "training")
        self.stop_wait_button.setVisible(running and finishing)
        self.review_button.setEnabled(phase == "done")
        self.new_button.setEnabled(not running)
