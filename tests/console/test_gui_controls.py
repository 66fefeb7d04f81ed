"""Pause, resume and abort of a running session, and resuming an interrupted one."""
from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMessageBox, QWizard

from sessions import config as cfg
from sessions.session_file import read_session
from sessions.simulate import build_simulated
from tests.console.conftest import answer_next_question, calibrate_all, set_up, trials_shown

LONG_SESSION = """\
[protocol]
blocks = 1
trials_per_block = 2000
familiarization_s = 0.5

[calibration]
hold_s = 0.6

[glove]
realtime = false

[estimator]
enabled = false
"""


def start_from_gui(qtbot, window, tmp_path, toml: str, name: str, pseudonym: str):
    """Set up a session from ``toml`` (random curriculum), calibrate it in the wizard and start
    it, as an experimenter would; returns the session panel and the output file."""
    config = tmp_path / f"{name}.toml"
    config.write_text(toml)
    out = tmp_path / f"{pseudonym}-{name}.h5"
    set_up(qtbot, window, config, out, pseudonym=pseudonym)
    window.setup.curriculum.setCurrentText("random")
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    calibrate_all(qtbot, window.wizard)
    qtbot.mouseClick(window.wizard.button(QWizard.FinishButton), Qt.LeftButton)
    panel = window.panel
    qtbot.mouseClick(panel.start_button, Qt.LeftButton)
    return panel, out


@pytest.fixture
def running(qtbot, window, tmp_path):
    """A long session (random curriculum, no estimator) calibrated and started from the GUI."""
    panel, out = start_from_gui(qtbot, window, tmp_path, LONG_SESSION, "long", "P050")
    qtbot.waitUntil(lambda: trials_shown(panel) >= 2, timeout=30000)
    return panel, out


def test_pause_holds_the_session_resume_continues_abort_keeps_the_file(qtbot, window, running):
    panel, out = running
    assert "no estimator" in window.status_labels["ess"].text()
    assert all(t.isVisible() for t in panel.plots.no_estimator)
    qtbot.mouseClick(panel.pause_button, Qt.LeftButton)
    assert panel.resume_button.isEnabled()  # (a pause not yet in effect can be taken back)
    qtbot.waitUntil(lambda: panel.message.text() == "Paused. Click Resume to continue.", timeout=30000)
    assert panel.game.state.message == "Paused"
    held = len(panel.prepared.runner.history)
    qtbot.waitUntil(lambda: trials_shown(panel) == held, timeout=15000)
    qtbot.wait(300)
    assert trials_shown(panel) == held == len(panel.prepared.runner.history)
    qtbot.mouseClick(panel.resume_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: trials_shown(panel) > held, timeout=30000)

    answer_next_question(QMessageBox.No)
    qtbot.mouseClick(panel.abort_button, Qt.LeftButton)
    assert panel.running
    answer_next_question(QMessageBox.Yes)
    qtbot.mouseClick(panel.abort_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
    assert panel.final_status == "aborted"
    n = len(panel.prepared.runner.history)
    assert f"Session aborted: {n} trials" in panel.message.text()
    data = read_session(out)
    assert data.attrs["status"] == "aborted"
    done = data.tables["trials"]["interrupted"] == 0
    assert int(done.sum()) == n == trials_shown(panel)
    np.testing.assert_allclose(panel.plots.re_points.getData()[1], data.tables["trials"]["re"][done])
    assert "session paused" in panel.log.toPlainText() and "abort requested" in panel.log.toPlainText()


def test_an_aborted_session_in_the_output_folder_is_resumed_into_a_new_file(qtbot, window, tmp_path):
    old = tmp_path / "P060-first.h5"
    config = cfg.resolve({"session.participant": "P060", "protocol.blocks": 2, "protocol.trials_per_block": 3,
                          "protocol.familiarization_s": 0.5, "calibration.hold_s": 0.6,
                          "estimator.enabled": False})
    session = build_simulated(config, old)

    def abort_after_two(kind, payload):
        if kind == "trial" and payload[0].index == 1:
            session.runner.abort()

    session.runner.listeners.append(abort_after_two)
    assert session.runner.run() == "aborted"

    form = window.setup
    new = tmp_path / "P060-resumed.h5"
    form.output.clear()
    qtbot.keyClicks(form.output, str(new))
    qtbot.keyClick(form.output, Qt.Key_Return)
    qtbot.waitUntil(lambda: not form.interrupted_box.isHidden(), timeout=10000)
    assert form.interrupted_choice.currentText() == "P060-first.h5: participant P060, aborted after 2 trials"
    qtbot.mouseClick(form.resume_button, Qt.LeftButton)
    panel = window.panel
    assert window.stack.currentWidget() is panel
    assert "Resuming after 2 completed trials" in panel.message.text()
    assert trials_shown(panel) == 2
    qtbot.mouseClick(panel.start_button, Qt.LeftButton)
    qtbot.waitUntil(panel.resume_button.isEnabled, timeout=30000)  # the break before block 2
    qtbot.mouseClick(panel.resume_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
    assert panel.final_status == "completed"
    data = read_session(new)
    assert data.rows("trials") == 6 and data.attrs["status"] == "completed"
    np.testing.assert_allclose(panel.plots.re_points.getData()[1], data.tables["trials"]["re"])
    assert read_session(old).attrs["status"] == "aborted"


def test_going_back_to_the_setup_before_starting_discards_the_calibrated_session(qtbot, window, short_config, tmp_path):
    out = tmp_path / "P061.h5"
    set_up(qtbot, window, short_config, out, pseudonym="P061")
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    calibrate_all(qtbot, window.wizard)
    qtbot.mouseClick(window.wizard.button(QWizard.FinishButton), Qt.LeftButton)
    panel = window.panel
    answer_next_question(QMessageBox.No)
    qtbot.mouseClick(panel.new_button, Qt.LeftButton)
    assert window.stack.currentWidget() is panel and out.exists()
    answer_next_question(QMessageBox.Yes)
    qtbot.mouseClick(panel.new_button, Qt.LeftButton)
    assert window.stack.currentWidget() is window.setup
    assert not out.exists() and not window.prepared


TWO_BLOCKS = LONG_SESSION.replace("blocks = 1\ntrials_per_block = 2000", "blocks = 2\ntrials_per_block = 400")
assert TWO_BLOCKS != LONG_SESSION


def test_skip_to_next_block_ends_the_block_and_training_goes_on(qtbot, window, tmp_path):
    panel, out = start_from_gui(qtbot, window, tmp_path, TWO_BLOCKS, "skip", "P051")
    qtbot.waitUntil(lambda: panel.skip_button.isEnabled() and len(panel.prepared.runner.history) >= 2,
                    timeout=30000)
    qtbot.mouseClick(panel.skip_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.prepared.runner.snapshot().block == 2, timeout=30000)
    in_first = sum(1 for h in panel.prepared.runner.history if h.block == 0)
    assert 2 <= in_first < 400
    qtbot.waitUntil(lambda: panel.resume_button.isEnabled(), timeout=30000)  # the block break
    assert panel.resume_button.text() == "Continue with block 2"
    qtbot.mouseClick(panel.resume_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: sum(1 for h in panel.prepared.runner.history if h.block == 1) >= 3,
                    timeout=30000)
    answer_next_question(QMessageBox.Yes)
    qtbot.mouseClick(panel.abort_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
    data = read_session(out)
    trials = data.tables["trials"]
    assert int((trials["block"] == 0).sum()) == in_first
    first_of_block_two = int(np.flatnonzero(trials["block"] == 1)[0])
    assert trials["trial"][first_of_block_two] == 400  # numbering keeps the protocol's places
    assert "skip" in set(data.tables["events"]["kind"])
