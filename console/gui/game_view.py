"""The participant's game: the 5 x 5 window, the target square, the cursor and the score.

:class:`GameView` paints one :class:`GameState`, computed from the runner's latest snapshot
by :func:`game_state` at the display rate. Painting is plain QPainter work on a few shapes,
so it costs well under a millisecond. :class:`ParticipantWindow` puts a view full screen on a
chosen screen for the participant; the experimenter's window shows a small copy of it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPen
from PySide6.QtWidgets import QVBoxLayout, QWidget

from core.game import HALF_SQUARE, TIMEOUT_S, WINDOW, display_position

BACKGROUND = QColor(18, 18, 24)
GRID = QColor(70, 70, 85)
TARGET = QColor(60, 170, 90)
TARGET_LATE = QColor(210, 45, 45)
CURSOR = QColor(250, 220, 60)
TEXT = QColor(235, 235, 240)
CURSOR_RADIUS = 0.12  #: game units


@dataclass(frozen=True)
class GameState:
    """What the participant sees. ``target``: centre of the target square or None;
    ``late``: the trial has run ``TIMEOUT_S`` or more (the square is red); ``cursor``: the true
    cursor position or None, ``drawn``: where it is painted (held at the window edge);
    ``score``: text of the last trial's score (empty before the first); ``message``: a text
    over the game (countdown, break, end) or empty."""

    target: tuple | None
    late: bool
    cursor: tuple | None
    drawn: tuple | None
    score: str
    message: str


def game_state(snapshot, score: str, message: str) -> GameState:
    """The view of a :class:`sessions.runner.Snapshot`: the target only during a trial."""
    in_trial = snapshot.phase == "training" and snapshot.target is not None
    cursor = snapshot.cursor
    drawn = None
    if cursor is not None and np.all(np.isfinite(cursor)):
        drawn = tuple(float(v) for v in display_position(np.asarray(cursor, dtype=float)))
    else:
        cursor = None
    return GameState(target=snapshot.target if in_trial else None,
                     late=in_trial and snapshot.elapsed_in_trial >= TIMEOUT_S,
                     cursor=cursor, drawn=drawn, score=score, message=message)


IDLE = GameState(None, False, None, None, "", "")


class GameView(QWidget):
    """Paints a :class:`GameState` in a square, game units mapped with the origin bottom left."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.state = IDLE
        self.setMinimumSize(200, 200)
        self.setAttribute(Qt.WA_OpaquePaintEvent)

    def show_state(self, state: GameState) -> bool:
        """Paint ``state`` now, if it differs from the one shown: at once (``repaint``), not at
        the event loop's next turn, so that no other work of the GUI thread (a plot's redraw
        after the same poll) can come between a new state and its pixels. True if it painted."""
        if state == self.state:
            return False
        self.state = state
        self.repaint()
        return True

    def square(self) -> QRectF:
        """The game window's rectangle in widget pixels (largest centred square, margin 6 %)."""
        side = min(self.width(), self.height()) * 0.88
        return QRectF((self.width() - side) / 2, (self.height() - side) / 2, side, side)

    def to_pixels(self, x: float, y: float) -> QPointF:
        r = self.square()
        s = r.width() / WINDOW
        return QPointF(r.left() + x * s, r.bottom() - y * s)

    def paintEvent(self, event):  # noqa: N802 - Qt API
        p = QPainter(self)
        p.setRenderHint(QPainter.Antialiasing)
        p.fillRect(self.rect(), BACKGROUND)
        r = self.square()
        s = r.width() / WINDOW
        st = self.state
        if st.target is not None:
            c = self.to_pixels(st.target[0] - HALF_SQUARE, st.target[1] + HALF_SQUARE)
            p.fillRect(QRectF(c.x(), c.y(), 2 * HALF_SQUARE * s, 2 * HALF_SQUARE * s),
                       TARGET_LATE if st.late else TARGET)
        p.setPen(QPen(GRID, 1))
        for i in range(int(WINDOW) + 1):
            p.drawLine(self.to_pixels(i, 0), self.to_pixels(i, WINDOW))
            p.drawLine(self.to_pixels(0, i), self.to_pixels(WINDOW, i))
        if st.drawn is not None:
            p.setPen(Qt.NoPen)
            p.setBrush(CURSOR)
            p.drawEllipse(self.to_pixels(*st.drawn), CURSOR_RADIUS * s, CURSOR_RADIUS * s)
        p.setPen(TEXT)
        font = QFont(self.font())
        font.setPixelSize(max(10, int(s * 0.22)))
        p.setFont(font)
        if st.score:
            p.drawText(QRectF(r.left(), 0, r.width(), r.top()), Qt.AlignRight | Qt.AlignVCenter, st.score)
        if st.message:
            font.setPixelSize(max(12, int(s * 0.3)))
            p.setFont(font)
            p.drawText(r, Qt.AlignCenter | Qt.TextWordWrap, st.message)
        p.end()


class ParticipantWindow(QWidget):
    """The participant's window: one :class:`GameView`, full screen on the chosen screen;
    Escape leaves full screen (the experimenter's window has the controls)."""

    def __init__(self, parent=None):
        super().__init__(parent, Qt.Window)
        self.setWindowTitle("Curriculum Console: participant")
        self.view = GameView(self)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.view)
        self.resize(720, 720)

    def show_on(self, screen, full_screen: bool = True, beside: bool = False) -> None:
        """Show on ``screen`` (a QScreen), full screen unless told otherwise. ``beside``: the
        screen is the console's too, so the window takes its right half (the console's
        controls are on its left) and is never full screen."""
        self.setScreen(screen)
        self.setGeometry(self._normal_geometry(screen, beside))
        if full_screen and not beside:
            self.showFullScreen()
        else:
            self.show()
        self.raise_()

    @staticmethod
    def _normal_geometry(screen, beside: bool):
        area = screen.availableGeometry()
        if beside:
            half = area.width() // 2
            return area.adjusted(area.width() - half, 0, 0, 0)
        return area

    def keyPressEvent(self, event):  # noqa: N802 - Qt API
        if event.key() == Qt.Key_Escape and self.isFullScreen():
            self.showNormal()
            self.setGeometry(self._normal_geometry(self.screen(), beside=True))  # uncover the console
        else:
            super().keyPressEvent(event)
