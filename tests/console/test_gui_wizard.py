"""The calibration wizard: live display, a posture that was not held, redoing just that one."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QWizard

from tests.console.conftest import click_next, record_page, set_up

STEADY_TREMOR = 0.012


def open_wizard(qtbot, window, short_config, tmp_path):
    set_up(qtbot, window, short_config, tmp_path / "P042-cal.h5")
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    qtbot.waitUntil(window.wizard.isVisible)
    return window.wizard


def make_shaky(participant, postures):
    """The simulated hand trembles strongly while it forms any posture in ``postures``."""
    original = participant.set_task

    def set_task(task):
        participant.tremor_rad = 0.3 if task.posture in postures else STEADY_TREMOR
        original(task)

    participant.set_task = set_task


def test_each_page_shows_the_live_glove_and_the_hold_indicator(qtbot, window, short_config, tmp_path):
    wizard = open_wizard(qtbot, window, short_config, tmp_path)
    page = wizard.currentPage()
    assert page.title() == "Posture 1 of 16: A"
    qtbot.waitUntil(lambda: page.bars.live is not None and "holding still" in page.hold.text(), timeout=15000)
    assert page.bars.live.shape == (20,)
    np.testing.assert_allclose(page.bars.live, page.bars.target, atol=0.1)
    assert not wizard.button(QWizard.NextButton).isEnabled()
    record_page(qtbot, wizard)
    assert wizard.button(QWizard.NextButton).isEnabled()
    assert page.status.text() == "recorded 60 samples of A"
    assert page.record.text() == "&Record again"


def test_a_posture_not_held_is_named_and_only_it_is_recorded_again(qtbot, window, short_config, tmp_path):
    wizard = open_wizard(qtbot, window, short_config, tmp_path)
    shaky = {"C"}
    make_shaky(window.prepared.session.participant, shaky)
    for _ in wizard.posture_pages:
        page = record_page(qtbot, wizard)
        if page.name == "C":
            qtbot.waitUntil(lambda: "moving" in page.hold.text(), timeout=15000)
        click_next(qtbot, wizard)
    mapping_page = wizard.mapping_page
    assert wizard.currentId() == wizard.mapping_id
    assert "Calibration failed" in mapping_page.result.text()
    assert "posture C was not held still" in mapping_page.result.text()
    assert [b.text() for b in mapping_page.redo_buttons] == ["Redo C"]
    assert not wizard.button(QWizard.FinishButton).isEnabled()
    kept = {p.name: p.samples for p in wizard.posture_pages if p.name != "C"}

    shaky.clear()  # the participant now holds C still
    qtbot.mouseClick(mapping_page.redo_buttons[0], Qt.LeftButton)
    assert wizard.currentPage().name == "C"
    assert wizard.currentPage().samples is None
    record_page(qtbot, wizard)
    click_next(qtbot, wizard)  # straight back to the mapping, the later postures are kept
    assert wizard.currentId() == wizard.mapping_id
    assert "Calibration accepted" in mapping_page.result.text()
    assert all(wizard.page_of(n).samples is s for n, s in kept.items())
    assert len(mapping_page.point_labels) == 16
    qtbot.mouseClick(wizard.button(QWizard.FinishButton), Qt.LeftButton)
    qtbot.waitUntil(lambda: window.stack.currentWidget() is window.panel)
    assert window.prepared.runner.mapping is not None


def test_redoing_a_posture_from_the_accepted_mapping(qtbot, window, short_config, tmp_path):
    wizard = open_wizard(qtbot, window, short_config, tmp_path)
    for _ in wizard.posture_pages:
        record_page(qtbot, wizard)
        click_next(qtbot, wizard)
    assert "Calibration accepted" in wizard.mapping_page.result.text()
    first = wizard.mapping_page.mapping
    # redo L, then (after coming back) Y: each time only that page is visited
    for name in ("L", "Y"):
        wizard.mapping_page.redo_choice.setCurrentText(name)
        qtbot.mouseClick(wizard.mapping_page.redo_any, Qt.LeftButton)
        assert wizard.currentPage().name == name
        record_page(qtbot, wizard)
        click_next(qtbot, wizard)
        assert wizard.currentId() == wizard.mapping_id
        assert "Calibration accepted" in wizard.mapping_page.result.text()
    assert wizard.mapping_page.mapping is not first


def test_cancelling_the_calibration_removes_the_empty_file_and_keeps_the_setup(qtbot, window, short_config, tmp_path):
    wizard = open_wizard(qtbot, window, short_config, tmp_path)
    out = window.prepared.out
    assert out.exists()
    qtbot.mouseClick(wizard.button(QWizard.CancelButton), Qt.LeftButton)
    assert not out.exists()
    assert "Calibration cancelled" in window.setup.message.text()
    assert window.setup.pseudonym.text() == "P042" and window.setup.output.text() == str(out)
    assert window.setup.isEnabled()
