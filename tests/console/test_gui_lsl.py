"""The setup's LSL switch: a session published on LSL (machine scope), shown in the status bar."""
from __future__ import annotations

import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QWizard

from sessions.session_file import read_session
from tests.console.conftest import calibrate_all, set_up

pytest.importorskip("pylsl", reason="the lsl extra is not installed: pip install -e .[lsl]")

CONFIG = """\
[session]
curriculum = "random"

[protocol]
blocks = 1
trials_per_block = 3
familiarization_s = 0.5

[calibration]
hold_s = 0.6
settle_s = 0.5

[glove]
realtime = false
"""


def test_the_lsl_switch_publishes_the_session_and_the_status_bar_says_so(qtbot, window, tmp_path):
    config = tmp_path / "lsl.toml"
    config.write_text(CONFIG)
    out = tmp_path / "P050.h5"
    set_up(qtbot, window, config, out, pseudonym="P050")
    assert not window.setup.lsl.isChecked()  # off unless asked for
    qtbot.mouseClick(window.setup.lsl, Qt.LeftButton)
    assert window.setup.collect()[0]["lsl.enabled"] is True
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    wizard = window.wizard
    qtbot.waitUntil(wizard.isVisible)
    calibrate_all(qtbot, wizard)
    qtbot.mouseClick(wizard.button(QWizard.FinishButton), Qt.LeftButton)
    panel = window.panel
    qtbot.waitUntil(lambda: window.stack.currentWidget() is panel)
    publisher = window.prepared.runner.source.publisher
    assert publisher.scope == "machine" and publisher.infos["glove"].name() == "CurriculumConsole-Glove"
    qtbot.mouseClick(panel.start_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=60000)
    assert panel.final_status == "completed"
    rows = read_session(out).rows("stream")
    qtbot.waitUntil(lambda: window.status_labels["lsl"].text() ==
                    f"LSL on (machine): 3 streams, {rows} frames", timeout=5000)
    assert publisher.sent["glove"] == rows and publisher.sent["markers"] >= 2 * 3
    qtbot.mouseClick(panel.new_button, Qt.LeftButton)  # leaving the session closes the outlets
    assert publisher.outlets == {}
