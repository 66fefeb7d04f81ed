"""The calibration wizard: live display, a posture that was not held, redoing just that one."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QMessageBox, QWizard

from tests.console.conftest import answer_next_question, click_next, record_page, set_up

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
    make_shaky(window.prepared.session.source, shaky)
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


def press_enter(qtbot, wizard):
    """Enter, as the experimenter presses it, to whatever has the keyboard focus."""
    qtbot.keyClick(wizard.focusWidget() or wizard, Qt.Key_Return)


def test_navigation_is_locked_while_recording_and_enter_does_the_next_sensible_thing(qtbot, window, short_config, tmp_path):
    realtime = tmp_path / "realtime.toml"  # the countdown takes its 1.1 s of wall time
    realtime.write_text(short_config.read_text().replace("realtime = false", "realtime = true"))
    wizard = open_wizard(qtbot, window, realtime, tmp_path)
    back, cancel = wizard.button(QWizard.BackButton), wizard.button(QWizard.CancelButton)
    first = wizard.currentPage()
    assert wizard.focusWidget() is first.record
    press_enter(qtbot, wizard)  # Enter clicks Record
    assert first.recording
    press_enter(qtbot, wizard)  # while recording, Enter does nothing
    assert wizard.isVisible() and wizard.currentPage() is first and first.recording
    # Escape asks before a recording in progress is thrown away
    answer_next_question(QMessageBox.No)
    qtbot.keyClick(wizard, Qt.Key_Escape)
    assert wizard.isVisible() and window.prepared.out.exists()
    qtbot.waitUntil(first.isComplete, timeout=10000)
    assert wizard.focusWidget() is wizard.button(QWizard.NextButton)
    press_enter(qtbot, wizard)  # Next
    second = wizard.currentPage()
    assert second.name == wizard.names[1] and wizard.focusWidget() is second.record
    qtbot.mouseClick(second.record, Qt.LeftButton)
    # well into the countdown (the display has refreshed many times): Back is still locked
    qtbot.waitUntil(lambda: "hold still" in second.countdown.text(), timeout=10000)
    assert not back.isEnabled() and wizard.focusWidget() not in (back, cancel)
    qtbot.mouseClick(back, Qt.LeftButton)
    assert wizard.currentPage() is second and second.recording
    qtbot.waitUntil(second.isComplete, timeout=10000)
    assert back.isEnabled()
    # focus on Cancel: Enter must not cancel (no destructive default); Escape asks first
    cancel.setFocus()
    press_enter(qtbot, wizard)
    assert wizard.isVisible()
    assert wizard.currentPage().name == wizard.names[2]  # Enter went to the default, Next
    answer_next_question(QMessageBox.No)
    qtbot.keyClick(wizard, Qt.Key_Escape)
    assert wizard.isVisible()
    assert first.samples is not None and second.samples is not None
    assert first.samples.shape == second.samples.shape == (60, 20)
    assert not np.allclose(first.samples.mean(0), second.samples.mean(0), atol=0.05)  # two postures


def test_the_cancel_question_counts_the_postures_in_good_english(qtbot, window, short_config, tmp_path):
    wizard = open_wizard(qtbot, window, short_config, tmp_path)
    record_page(qtbot, wizard)
    asked = []

    def read_and_answer():
        from PySide6.QtWidgets import QApplication
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox):
            asked.append(box.text())
            box.button(QMessageBox.No).click()
        else:
            QTimer.singleShot(10, read_and_answer)

    QTimer.singleShot(0, read_and_answer)
    qtbot.mouseClick(wizard.button(QWizard.CancelButton), Qt.LeftButton)
    assert asked and asked[0].startswith("1 recorded posture will be discarded")


def test_sixteen_redo_buttons_keep_the_wizard_narrow(qtbot, window, short_config, tmp_path):
    wizard = open_wizard(qtbot, window, short_config, tmp_path)
    make_shaky(window.prepared.session.source, set(wizard.names))  # no posture held still
    for _ in wizard.posture_pages:
        record_page(qtbot, wizard)
        click_next(qtbot, wizard)
    buttons = wizard.mapping_page.redo_buttons
    assert len(buttons) == 16 and all(b.isVisible() for b in buttons)
    assert wizard.minimumSizeHint().width() <= 900  # the wizard's own width (900 x 620)
    assert wizard.width() <= 900
    assert wizard.focusWidget() is buttons[0]  # the next sensible action
