"""The calibration wizard: one page per ASL posture, then the mapping and its quality.

Each posture page shows the posture's name and a schematic hand drawn from the posture
library's joint angles (with the live glove hand over it), a bar display of the 20 live joint
angles against the posture's, a hold-still indicator and the recording countdown. "Record"
asks the :class:`console.gui.glove_monitor.GloveMonitor` to record the posture (the settle
time is not recorded, then the hold time is). After the last posture the mapping page
calibrates (:meth:`sessions.runner.SessionRunner.use_calibration`, so the session's own
settings apply and the samples go into the session file) and shows the variance explained,
the game unit and where each posture lands on the 5 x 5 grid. A
:class:`core.errors.CalibrationError` is shown with the postures it names, each with a
"Redo" button that goes back to just that posture; once redone, Next returns to the mapping.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, QTimer
from PySide6.QtGui import QColor, QPainter, QPen
from PySide6.QtWidgets import (QComboBox, QGridLayout, QHBoxLayout, QLabel, QMessageBox,
                               QProgressBar, QPushButton, QVBoxLayout, QWidget, QWizard,
                               QWizardPage)

from core.errors import CalibrationError
from core.game import HALF_SQUARE, TARGETS, WINDOW

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
#: Drawing of the hand, seen from the back with the fingers up: finger base (x, y) on the
#: palm, base direction (degrees from +x) and segment lengths (proximal, middle, distal).
FINGER_GEOMETRY = (
    ((-0.55, -0.55), 150.0, (0.45, 0.35, 0.30)),
    ((-0.36, 0.35), 98.0, (0.55, 0.35, 0.25)),
    ((-0.12, 0.40), 90.0, (0.60, 0.38, 0.27)),
    ((0.12, 0.37), 84.0, (0.55, 0.35, 0.25)),
    ((0.34, 0.30), 76.0, (0.45, 0.28, 0.22)),
)
ANGLE_RANGE = (-0.6, 1.8)  #: rad shown by the joint bars
POLL_MS = 33  #: live display refresh (about 30 Hz)
REDO_COLUMNS = 8  #: "Redo X" buttons per row on the mapping page


def finger_polylines(q: np.ndarray) -> list[list[tuple[float, float]]]:
    """The schematic hand for joint angles ``q`` (20, rad; per finger splay then three
    flexions, the posture library's order): one polyline per finger in hand coordinates.
    Each segment's drawn length is its length times the cosine of the flexion accumulated up
    to it, so a flexed finger folds back over the palm as seen from the back of the hand."""
    lines = []
    for f, ((bx, by), base_deg, lengths) in enumerate(FINGER_GEOMETRY):
        splay, *flex = q[4 * f: 4 * f + 4]
        direction = np.deg2rad(base_deg) + splay
        x, y, bend = bx, by, 0.0
        points = [(x, y)]
        for length, angle in zip(lengths, flex):
            bend += angle
            step = length * np.cos(bend)
            x, y = x + step * np.cos(direction), y + step * np.sin(direction)
            points.append((float(x), float(y)))
        lines.append(points)
    return lines


class HandDrawing(QWidget):
    """The target posture (grey) and the live glove hand (blue) as schematic hands."""

    def __init__(self, target: np.ndarray, parent=None):
        super().__init__(parent)
        self.target = np.asarray(target, dtype=float)
        self.live: np.ndarray | None = None
        self.setMinimumSize(220, 240)

    def set_live(self, q) -> None:
        self.live = None if q is None else np.asarray(q, dtype=float)
        self.update()

    def paintEvent(self, event):  # noqa: N802 - Qt API
        p = QPainter(self)
        p.setRenderHint(QPainter.Antialiasing)
        p.fillRect(self.rect(), QColor("white"))
        scale = min(self.width(), self.height() - 40) / 2.6
        cx, cy = self.width() / 2, self.height() * 0.58

        def pt(x, y):
            return QPointF(cx + x * scale, cy - y * scale)

        p.setPen(QPen(QColor(200, 200, 200), 1))
        p.setBrush(QColor(235, 235, 235))
        p.drawRoundedRect(int(cx - 0.5 * scale), int(cy - 0.42 * scale), int(1.0 * scale), int(1.15 * scale), 12, 12)
        for q, color, width in ((self.target, QColor(150, 150, 150), 0.14),
                                (self.live, QColor(30, 100, 220), 0.06)):
            if q is None or not np.all(np.isfinite(q)):
                continue
            pen = QPen(color, width * scale)
            pen.setCapStyle(Qt.RoundCap)
            pen.setJoinStyle(Qt.RoundJoin)
            p.setPen(pen)
            for line in finger_polylines(q):
                p.drawPolyline([pt(x, y) for x, y in line])
        p.setPen(QColor(90, 90, 90))
        p.drawText(self.rect().adjusted(4, 4, -4, -4), Qt.AlignBottom | Qt.AlignLeft,
                   "grey: the posture (library)\nblue: the glove now")
        p.end()


class JointBars(QWidget):
    """The 20 live joint angles as bars, grouped by finger, with the posture's angles as ticks."""

    def __init__(self, target: np.ndarray, parent=None):
        super().__init__(parent)
        self.target = np.asarray(target, dtype=float)
        self.live: np.ndarray | None = None
        self.setMinimumSize(320, 200)

    def set_live(self, q) -> None:
        self.live = None if q is None else np.asarray(q, dtype=float)
        self.update()

    def paintEvent(self, event):  # noqa: N802 - Qt API
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("white"))
        n = len(self.target)
        left, bottom, top = 34, self.height() - 34, 10
        width = (self.width() - left - 6) / (n + len(FINGERS) - 1)
        lo, hi = ANGLE_RANGE

        def y(v):
            v = min(max(v, lo), hi)
            return bottom - (v - lo) / (hi - lo) * (bottom - top)

        p.setPen(QColor(180, 180, 180))
        for v in (0.0, 1.0):
            p.drawLine(left, int(y(v)), self.width() - 6, int(y(v)))
            p.drawText(2, int(y(v)) + 4, f"{v:.0f} rad")
        for j in range(n):
            x = left + (j + j // 4) * width
            if self.live is not None and np.isfinite(self.live[j]):
                p.fillRect(int(x + 1), int(min(y(0), y(self.live[j]))), max(1, int(width - 2)),
                           max(1, int(abs(y(self.live[j]) - y(0)))), QColor(30, 100, 220))
            p.setPen(QPen(QColor(20, 20, 20), 2))
            p.drawLine(int(x), int(y(self.target[j])), int(x + width), int(y(self.target[j])))
            if j % 4 == 0:
                p.setPen(QColor(60, 60, 60))
                p.drawText(int(x), self.height() - 18, FINGERS[j // 4])
        p.setPen(QColor(90, 90, 90))
        p.drawText(left, self.height() - 4, "bars: glove now, ticks: posture; per finger splay, then 3 flexions")
        p.end()


class PosturePage(QWizardPage):
    """One posture: the drawing, the live bars, the hold indicator, Record and its countdown."""

    def __init__(self, index: int, total: int, name: str, target: np.ndarray, hold_tol: float):
        super().__init__()
        self.index = index
        self.name = name
        self.hold_tol = hold_tol
        self.samples: np.ndarray | None = None
        self.recording = False
        self.setTitle(f"Posture {index + 1} of {total}: {name}")
        self.setSubTitle("Ask the participant to form the posture, then click Record; keep the "
                         "hand still until the countdown ends.")
        self.hand = HandDrawing(target)
        self.bars = JointBars(target)
        self.letter = QLabel(f"<span style='font-size:64px; font-weight:bold'>{name}</span>")
        self.letter.setAlignment(Qt.AlignCenter)
        self.hold = QLabel("waiting for the glove...")
        self.countdown = QLabel("")
        self.progress = QProgressBar()
        self.progress.setRange(0, 100)
        self.record = QPushButton("&Record")
        self.record.clicked.connect(self._record)
        self.setFocusPolicy(Qt.ClickFocus)  # holds the focus while Record is disabled
        self.status = QLabel("not recorded yet")
        self.status.setWordWrap(True)
        grid = QGridLayout(self)
        left = QVBoxLayout()
        left.addWidget(self.letter)
        left.addWidget(self.hand, 1)
        grid.addLayout(left, 0, 0)
        grid.addWidget(self.bars, 0, 1)
        row = QHBoxLayout()
        row.addWidget(self.record)
        row.addWidget(self.progress, 1)
        row.addWidget(self.countdown)
        grid.addWidget(self.hold, 1, 0, 1, 2)
        grid.addLayout(row, 2, 0, 1, 2)
        grid.addWidget(self.status, 3, 0, 1, 2)
        grid.setColumnStretch(1, 1)

    def isComplete(self) -> bool:  # noqa: N802 - Qt API
        return self.samples is not None and not self.recording

    def nextId(self) -> int:  # noqa: N802 - Qt API
        wizard = self.wizard()
        if wizard is not None and wizard.mapping_page_seen:
            return wizard.next_pending_id(self.index)
        return super().nextId()

    def _record(self):
        """Record this posture; the wizard's navigation is locked until it is in (and the focus
        kept off Back and Cancel, so that Enter does nothing meanwhile)."""
        self.recording = True
        self.setFocus()
        self.record.setEnabled(False)
        self.status.setText(f"recording {self.name}...")
        self.completeChanged.emit()
        self.wizard().lock_navigation()
        self.wizard().monitor.record(self.name)

    def _recording_over(self, focus) -> None:
        self.recording = False
        self.record.setEnabled(True)
        self.completeChanged.emit()
        wizard = self.wizard()
        if wizard is not None and wizard.currentPage() is self:
            focus = wizard.button(QWizard.NextButton) if focus is None else focus
            focus.setFocus()

    def show_live(self, state, glove_running: bool = True) -> None:
        """Show the monitor's state (called by the wizard's display timer); without a running
        glove reader nothing can be recorded and the page says why."""
        self.hand.set_live(state.q)
        self.bars.set_live(state.q)
        if state.hold_rms is not None:
            still = state.hold_rms <= self.hold_tol
            self.hold.setStyleSheet(f"color: {'#1a7a1a' if still else '#c07000'}; font-weight: bold")
            self.hold.setText(("holding still" if still else "moving") +
                              f" (joint RMS {state.hold_rms:.3f} rad, limit {self.hold_tol:g})")
        if state.recording == self.name:
            self.progress.setValue(int(100 * state.progress))
            what = "recording starts in" if state.stage == "settle" else "hold still:"
            self.countdown.setText(f"{what} {state.remaining_s:.1f} s")
        if state.error and self.recording and state.recording is None:
            self._recording_over(self.record)
        if state.error:
            self.status.setStyleSheet("color: #b00000")
            self.status.setText(state.error)
        if not glove_running:
            self.recording = False
            self.record.setEnabled(False)
            self.status.setStyleSheet("color: #b00000")
            self.status.setText(f"{state.error or 'the glove is not being read'}. Check the glove, "
                                "then Cancel and start the session again.")

    def set_samples(self, samples: np.ndarray) -> None:
        """The posture is recorded: Next (focused) moves on, "Record again" replaces it."""
        self.samples = samples
        self.record.setText("&Record again")
        self.progress.setValue(100)
        self.countdown.setText("done")
        self.status.setStyleSheet("")
        self.status.setText(f"recorded {len(samples)} samples of {self.name}")
        self._recording_over(None)

    def clear_samples(self) -> None:
        self.samples = None
        self.progress.setValue(0)
        self.countdown.setText("")
        self.status.setStyleSheet("color: #b00000")
        self.status.setText(f"record {self.name} again")
        self.completeChanged.emit()


class MappingPage(QWizardPage):
    """The result: the mapping's quality and the postures on the grid, or what to redo."""

    def __init__(self, names):
        super().__init__()
        self.setTitle("Mapping")
        self.result = QLabel()
        self.result.setWordWrap(True)
        self.result.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.redo_row = QGridLayout()  # REDO_COLUMNS a row: 16 buttons keep the wizard narrow
        self.redo_buttons: list[QPushButton] = []
        self.grid_plot = pg.PlotWidget(background="w")
        self.grid_plot.setAspectLocked(True)
        self.grid_plot.setXRange(-0.5, WINDOW + 0.5)
        self.grid_plot.setYRange(-0.5, WINDOW + 0.5)
        self.grid_plot.setMinimumHeight(260)
        self.points = pg.ScatterPlotItem(size=8, brush="#1f77b4")
        self.grid_plot.addItem(self.points)
        self.point_labels: list[pg.TextItem] = []
        for i in range(int(WINDOW) + 1):
            for line in ([i, i], [0, WINDOW]), ([0, WINDOW], [i, i]):
                self.grid_plot.plot(*line, pen=pg.mkPen("#cccccc"))
        for k, (x, y) in enumerate(TARGETS):
            self.grid_plot.plot([x - HALF_SQUARE, x + HALF_SQUARE, x + HALF_SQUARE, x - HALF_SQUARE, x - HALF_SQUARE],
                                [y - HALF_SQUARE, y - HALF_SQUARE, y + HALF_SQUARE, y + HALF_SQUARE, y - HALF_SQUARE],
                                pen=pg.mkPen("#3caa5a", width=2))
        self.redo_choice = QComboBox()
        self.redo_choice.addItems(list(names))
        self.redo_any = QPushButton("Redo this posture")
        self.redo_any.clicked.connect(lambda: self.wizard().redo([self.redo_choice.currentText()]))
        other = QHBoxLayout()
        other.addWidget(QLabel("Redo a single posture:"))
        other.addWidget(self.redo_choice)
        other.addWidget(self.redo_any)
        other.addStretch(1)
        layout = QVBoxLayout(self)
        layout.addWidget(self.result)
        layout.addLayout(self.redo_row)
        layout.addWidget(self.grid_plot, 1)
        layout.addLayout(other)
        self.mapping = None

    def initializePage(self) -> None:  # noqa: N802 - Qt API
        wizard = self.wizard()
        wizard.mapping_page_seen = True
        for b in self.redo_buttons:
            self.redo_row.removeWidget(b)
            b.deleteLater()
        self.redo_buttons = []
        for t in self.point_labels:
            self.grid_plot.removeItem(t)
        self.point_labels = []
        self.points.setData([], [])
        self.mapping = None
        try:
            self.mapping = wizard.calibrate()
        except CalibrationError as exc:
            self.result.setStyleSheet("color: #b00000")
            redo = list(exc.postures) or list(wizard.names)
            what = ", ".join(exc.postures) if exc.postures else "all postures"
            self.result.setText(f"<b>Calibration failed.</b> {exc}<br><b>Redo: {what}</b>")
            for name in (exc.postures or ()):
                button = QPushButton(f"Redo {name}")
                button.clicked.connect(lambda _=False, n=name: wizard.redo([n]))
                self.redo_buttons.append(button)
            if not exc.postures:
                button = QPushButton("Record all postures again")
                button.clicked.connect(lambda: wizard.redo(redo))
                self.redo_buttons.append(button)
            for i, button in enumerate(self.redo_buttons):
                self.redo_row.addWidget(button, i // REDO_COLUMNS, i % REDO_COLUMNS)
        else:
            m = self.mapping
            self.result.setStyleSheet("color: #1a5a1a")
            self.result.setText(
                f"<b>Calibration accepted.</b> The 4 synergies explain {m.explained:.1%} of the "
                f"joint-angle variance; one game unit is {m.unit:.4g} on the raw projection. "
                f"All four targets are reachable with joint angles inside the calibrated range. "
                f"Points: where each posture's mean puts the cursor.")
            xy = np.array([m.cursor(wizard.page_of(n).samples.mean(axis=0)) for n in wizard.names])
            self.points.setData(xy[:, 0], xy[:, 1])
            for name, (x, y) in zip(wizard.names, xy):
                text = pg.TextItem(name, color="k", anchor=(0, 1))
                text.setPos(x, y)
                self.grid_plot.addItem(text)
                self.point_labels.append(text)
        self.completeChanged.emit()

    def focus_next_action(self) -> None:
        """The first redo button after a failed calibration, Finish after an accepted one."""
        (self.redo_buttons[0] if self.redo_buttons else self.wizard().button(QWizard.FinishButton)).setFocus()

    def isComplete(self) -> bool:  # noqa: N802 - Qt API
        return self.mapping is not None


class CalibrationWizard(QWizard):
    """Calibrates ``runner`` (which must not run yet) from ``monitor``'s glove. ``postures``
    is the posture library (name -> angles), ``names`` the postures of this calibration.
    On Finish the runner holds the mapping (``runner.mapping``)."""

    def __init__(self, runner, monitor, postures: dict, names, parent=None):
        super().__init__(parent)
        self.runner = runner
        self.monitor = monitor
        self.names = list(names)
        self.mapping_page_seen = False
        self.setWindowTitle("Calibration")
        self.setWizardStyle(QWizard.ClassicStyle)
        self.setOption(QWizard.NoBackButtonOnStartPage, True)
        hold_tol = runner.calibration_settings().hold_tol_rad
        self.posture_pages = [PosturePage(i, len(self.names), n, postures[n], hold_tol)
                              for i, n in enumerate(self.names)]
        for page in self.posture_pages:
            self.setPage(page.index, page)
        self.mapping_page = MappingPage(self.names)
        self.mapping_id = len(self.names)
        self.setPage(self.mapping_id, self.mapping_page)
        self.currentIdChanged.connect(self._page_changed)
        self.timer = QTimer(self)
        self.timer.setInterval(POLL_MS)
        self.timer.timeout.connect(self._poll)
        self.finished.connect(self.timer.stop)
        for which in (QWizard.BackButton, QWizard.CancelButton):
            self.button(which).setAutoDefault(False)  # Enter never goes back or cancels
        self.resize(900, 620)

    def page_of(self, name: str) -> PosturePage:
        return self.posture_pages[self.names.index(name)]

    def start(self) -> None:
        """Show the wizard (not modal: the GUI keeps running) and follow the glove."""
        self.monitor.start()
        self.timer.start()
        self.show()

    def _page_changed(self, page_id):
        if 0 <= page_id < len(self.names):
            self.monitor.show(self.names[page_id])
            page = self.page(page_id)
            (self.button(QWizard.NextButton) if page.isComplete() else page.record).setFocus()
        elif page_id == self.mapping_id:
            self.mapping_page.focus_next_action()

    def lock_navigation(self) -> None:
        """Back stays disabled while the current posture page records (QWizard enables it
        again whenever it updates its buttons, so the display timer repeats this)."""
        page = self.currentPage()
        if isinstance(page, PosturePage) and page.recording:
            self.button(QWizard.BackButton).setEnabled(False)

    def _poll(self):
        state = self.monitor.state()
        for name, samples in self.monitor.take_recorded().items():
            self.page_of(name).set_samples(samples)
        page = self.currentPage()
        if isinstance(page, PosturePage):
            page.show_live(state, self.monitor.running)
        self.lock_navigation()

    def next_pending_id(self, after: int) -> int:
        """The next posture page after ``after`` still to record, else the mapping page."""
        for page in self.posture_pages[after + 1:]:
            if page.samples is None:
                return page.index
        return self.mapping_id

    def calibrate(self):
        """The mapping from every page's samples (CalibrationError names what to redo)."""
        samples = np.vstack([self.page_of(n).samples for n in self.names])
        labels = [n for n in self.names for _ in range(len(self.page_of(n).samples))]
        return self.runner.use_calibration(samples, labels)

    def redo(self, names) -> None:
        """Record ``names`` again: clear them and go back to the first; the others are kept."""
        for name in names:
            self.page_of(name).clear_samples()
        first = min(self.names.index(n) for n in names)
        while self.currentId() > first:
            self.back()
        if self.currentId() < first:
            # the way back stopped at an earlier redo: forward from there, Next skips to the
            # first posture still to record
            self.next()

    def reject(self) -> None:
        """Cancel, after a confirmation when postures have been recorded."""
        recorded = sum(p.samples is not None for p in self.posture_pages)
        recording = [p.name for p in self.posture_pages if p.recording]
        if recorded or recording:
            what = [f"{recorded} recorded posture{'' if recorded == 1 else 's'}"] if recorded else []
            what += [f"the recording of {n} in progress" for n in recording]
            answer = QMessageBox.question(
                self, "Cancel calibration",
                f"{' and '.join(what).capitalize()} will be discarded and no session is run. "
                "Cancel the calibration?", QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
            if answer != QMessageBox.Yes:
                return
        super().reject()
