"""The participant's game view: what is painted for the runner's state."""
from __future__ import annotations

from dataclasses import replace

import pytest
from PySide6.QtGui import QColor

from console.gui.game_view import CURSOR, TARGET, TARGET_LATE, GameView, game_state
from sessions.runner import Snapshot

TRIAL = Snapshot(phase="training", status="running", paused=False, block=1, trial=0, trials_total=4,
                 target=(4.5, 4.5), start=(2.5, 2.5), cursor=(2.5, 2.5), posture=None,
                 elapsed_in_trial=0.5, message="")


@pytest.fixture
def view(qtbot):
    v = GameView()
    qtbot.addWidget(v)
    v.resize(400, 400)
    v.show()
    return v


def pixel(view, x, y) -> QColor:
    """The colour painted at game position (x, y)."""
    image = view.grab().toImage()
    p = view.to_pixels(x, y)
    return image.pixelColor(int(p.x()), int(p.y()))


def close(a: QColor, b: QColor, tol=40) -> bool:
    return all(abs(u - v) <= tol for u, v in zip(a.getRgb()[:3], b.getRgb()[:3]))


def test_the_target_square_turns_red_after_two_seconds(view):
    view.show_state(game_state(TRIAL, "", ""))
    assert close(pixel(view, 4.3, 4.3), TARGET)
    view.show_state(game_state(replace(TRIAL, elapsed_in_trial=2.01), "", ""))
    assert view.state.late
    assert close(pixel(view, 4.3, 4.3), TARGET_LATE)


def test_a_cursor_outside_the_window_is_drawn_at_its_edge(view):
    state = game_state(replace(TRIAL, cursor=(7.0, 2.0)), "", "")
    assert state.cursor == (7.0, 2.0) and state.drawn == (5.0, 2.0)
    view.show_state(state)
    assert close(pixel(view, 4.97, 2.0), CURSOR)
    assert not close(pixel(view, 2.5, 2.5), CURSOR)


def test_the_target_shows_only_during_a_trial_and_the_score_is_painted(view):
    assert game_state(replace(TRIAL, phase="break"), "", "Break").target is None
    blank = view.grab().toImage()
    view.show_state(game_state(replace(TRIAL, phase="familiarization", target=None), "Score 71   total 300", ""))
    assert view.state.score == "Score 71   total 300"
    assert view.grab().toImage() != blank


class _StillRunner:
    """A runner whose snapshot the test sets (the session panel only reads it)."""

    def __init__(self, snap):
        self.snap = snap

    def snapshot(self):
        return self.snap


@pytest.fixture
def panel(qtbot, monkeypatch):
    """A session panel showing a runner the test controls, its regular poll 5 s apart."""
    from types import SimpleNamespace

    from console.gui.plots import LivePlots
    from console.gui.session_panel import SessionPanel

    p = SessionPanel({})
    qtbot.addWidget(p)
    p.prepared = SimpleNamespace(runner=_StillRunner(TRIAL),
                                 config={"protocol.familiarization_s": 1.0, "protocol.blocks": 1})
    p.thread, p.final_status, p.last_score, p.total_score = None, None, None, 0
    p._fam_t0, p._behind_at_end = None, 0
    p.plots = LivePlots(estimator=False)
    p.plots.follow_frames()
    monkeypatch.setattr(p, "_update_status", lambda: None)  # the glove's status bar: not shown here
    p.show()
    p.timer.setInterval(5000)
    p.timer.start()
    yield p
    p.timer.stop()
    p._look_again.stop()


def test_a_sample_that_comes_after_a_poll_found_nothing_new_is_painted_before_the_next_poll(qtbot, panel):
    panel.poll()
    assert panel.game.state.cursor == TRIAL.cursor and not panel._look_again.isActive()
    panel.poll()  # the runner has no new sample: the panel looks again soon
    assert panel._look_again.isActive()
    panel.prepared.runner.snap = replace(TRIAL, cursor=(3.0, 2.75))
    # the regular poll is 5 s away: only the look-again can paint the new sample this soon
    qtbot.waitUntil(lambda: panel.game.state.cursor == (3.0, 2.75), timeout=2000)
    assert panel.timer.remainingTime() > 2000


def test_outside_a_trial_an_unchanged_poll_does_not_look_again(qtbot, panel):
    panel.prepared.runner.snap = replace(TRIAL, phase="break", target=None)
    panel.poll()
    panel.poll()
    assert not panel._look_again.isActive()
