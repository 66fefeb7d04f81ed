"""End to end: an experimenter sets up a short simulated session, calibrates it in the
wizard, runs it with a block break, and finds the trials in the plots and in the file."""
from __future__ import annotations

import gc

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QWizard

from sessions.session_file import read_session
from tests.console.conftest import calibrate_all, set_up, trials_shown


def test_a_whole_session_from_setup_to_saved_file(qtbot, window, short_config, tmp_path):
    out = tmp_path / "P042-e2e.h5"
    set_up(qtbot, window, short_config, out)
    assert "Loaded" in window.setup.message.text()
    assert window.setup.blocks.value() == 2 and window.setup.trials.value() == 4
    assert window.setup.curriculum.currentText() == "snmpc"
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    wizard = window.wizard
    qtbot.waitUntil(wizard.isVisible)
    calibrate_all(qtbot, wizard)
    assert "Calibration accepted" in wizard.mapping_page.result.text()
    qtbot.mouseClick(wizard.button(QWizard.FinishButton), Qt.LeftButton)

    panel = window.panel
    qtbot.waitUntil(lambda: window.stack.currentWidget() is panel)
    assert "P042" in panel.title.text()
    assert gc.get_freeze_count() == 0
    qtbot.mouseClick(panel.start_button, Qt.LeftButton)
    # the start collected the garbage and took what survived out of later collections, so that
    # the GUI thread's collections during the session stay short (console.gui.app.freeze_garbage)
    assert gc.get_freeze_count() > 0
    # the block break waits for the experimenter
    qtbot.waitUntil(panel.resume_button.isEnabled, timeout=30000)
    assert panel.resume_button.text() == "Continue with block 2"
    assert "Block 1 done" in panel.message.text()
    assert panel.game.state.message.startswith("Break")
    qtbot.waitUntil(lambda: trials_shown(panel) == 4, timeout=15000)
    # the block's last estimate arrives during the break, not after the next trial
    qtbot.waitUntil(lambda: len(panel.plots.fme_mean.getData()[0] if panel.plots.fme_mean.getData()[0]
                                is not None else []) == 4, timeout=15000)
    qtbot.mouseClick(panel.resume_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
    assert panel.final_status == "completed"
    assert "Session completed: 8 trials" in panel.message.text()

    data = read_session(out)
    assert data.attrs["status"] == "completed"
    assert data.attrs["participant"] == "P042"
    trials = data.tables["trials"]
    assert data.rows("trials") == 8
    x, re = panel.plots.re_points.getData()
    np.testing.assert_array_equal(x, np.arange(8))
    np.testing.assert_allclose(re, trials["re"])
    np.testing.assert_allclose(panel.plots.sot_points.getData()[1], trials["sot"])
    np.testing.assert_allclose(panel.plots.fme_true.getData()[1], data.tables["truth"]["fme"])
    # the wizard's calibration went into the file
    assert data.rows("calibration") == 16 * 60
    np.testing.assert_allclose(data.fixed["calibration/C"], window.prepared.runner.mapping.C)
    # the skill estimate: one row per trial, the plotted band is the file's
    est = data.tables["estimates"]
    np.testing.assert_array_equal(est["trial"], np.arange(8))
    np.testing.assert_allclose(panel.plots.fme_mean.getData()[1], est["fme_mean"])
    np.testing.assert_allclose(panel.plots.fme_lo.getData()[1], est["fme_lo"])
    np.testing.assert_allclose(panel.plots.fme_hi.getData()[1], est["fme_hi"])
    assert "ESS:" in window.status_labels["ess"].text() and "no estimator" not in window.status_labels["ess"].text()
    # SNMPC's last decision: probabilities and Q values of its candidates
    dec = data.tables["decisions"]
    assert "trial 8" in panel.plots.decision_plot.titleLabel.text
    assert not dec["fallback"].any()
    np.testing.assert_allclose(panel.plots.decision_bars.opts["height"], dec["probabilities"][-1][:3])
    shown = [t.toPlainText() for t in panel.plots.decision_labels]
    assert shown == [f"p {p:.2f}\nQ {q:.3g}" for p, q in zip(dec["probabilities"][-1][:3], dec["q_values"][-1][:3])]
    log = panel.log.toPlainText()
    assert "break before block 2" in log and "session completed" in log
