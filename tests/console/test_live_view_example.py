"""A new live plot is one file that subscribes: this file defines one (the running capture
rate) and registers it as an entry point of ``curriculum_console.live_plots`` (here by
patching the discovery, as an installed package's pyproject.toml would); nothing else in the
console is edited. An experimenter then finds it in the session panel, drawing the file's
numbers."""
from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QWizard

from console.gui import live_views
from sessions.events import TrialFinished
from sessions.session_file import read_session
from tests.console.conftest import calibrate_all, set_up


class CaptureRate(pg.PlotWidget):
    """Share of the trials so far whose target was captured, after every trial."""

    def __init__(self, bridge, parent=None):
        super().__init__(parent, title="Captured so far")
        self.captured: list[bool] = []
        self.curve = self.plot(pen=pg.mkPen("b", width=2))
        bridge.subscribe(TrialFinished, self.on_trial)

    def on_trial(self, event: TrialFinished) -> None:
        self.captured.append(event.summary.captured)
        self.curve.setData(np.arange(len(self.captured)), np.cumsum(self.captured) / np.arange(1, len(self.captured) + 1))


ENTRY_POINT = EntryPoint("capture-rate", f"{__name__}:CaptureRate", live_views.GROUP)


def calibrated_panel(qtbot, window, config, out, pseudonym):
    """Set up, calibrate in the wizard and arrive at the session panel, as an experimenter."""
    set_up(qtbot, window, config, out, pseudonym=pseudonym)
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    qtbot.waitUntil(window.wizard.isVisible)
    calibrate_all(qtbot, window.wizard)
    qtbot.mouseClick(window.wizard.button(QWizard.FinishButton), Qt.LeftButton)
    qtbot.waitUntil(lambda: window.stack.currentWidget() is window.panel)
    return window.panel


def test_a_registered_live_plot_draws_the_session(qtbot, window, short_config, tmp_path, monkeypatch):
    monkeypatch.setattr(live_views, "available", lambda: {"capture-rate": ENTRY_POINT})
    out = tmp_path / "P050-view.h5"
    panel = calibrated_panel(qtbot, window, short_config, out, "P050")
    [view] = panel.extra_views
    assert isinstance(view, CaptureRate) and view.isVisible()
    qtbot.mouseClick(panel.start_button, Qt.LeftButton)
    qtbot.waitUntil(panel.resume_button.isEnabled, timeout=30000)  # the block break
    qtbot.mouseClick(panel.resume_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=60000)
    assert panel.final_status == "completed"
    qtbot.waitUntil(lambda: len(view.captured) == 8, timeout=10000)
    captured = read_session(out).tables["trials"]["captured"].astype(float)
    x, y = view.curve.getData()
    np.testing.assert_array_equal(x, np.arange(8))
    np.testing.assert_allclose(y, np.cumsum(captured) / np.arange(1, 9))


def test_a_live_plot_that_fails_is_one_line_in_the_log_and_the_session_goes_on(qtbot, window, short_config,
                                                                                 tmp_path, monkeypatch):
    broken = EntryPoint("broken-view", "no_such_module_for_tests:View", live_views.GROUP)
    monkeypatch.setattr(live_views, "available", lambda: {"broken-view": broken})
    panel = calibrated_panel(qtbot, window, short_config, tmp_path / "P051.h5", "P051")
    assert panel.extra_views == []
    log = panel.log.toPlainText()
    assert "live view 'broken-view' failed to load (ModuleNotFoundError" in log
    assert panel.start_button.isEnabled()
