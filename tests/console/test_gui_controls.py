"""Pause, resume and abort of a running session, and resuming an interrupted one."""
from __future__ import annotations

import time

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMessageBox, QWizard

from sessions import config as cfg
from sessions.events import TrialFinished
from sessions.session_file import read_session
from sessions.simulate import build_simulated
from tests.console.conftest import answer_next_question, calibrate_all, damage_chunk, set_up, trials_shown

LONG_SESSION = """\
[protocol]
blocks = 1
trials_per_block = 1000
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


def aborted_session(path, participant):
    """A headless simulated session (2 blocks x 3 trials) aborted after its second trial."""
    config = cfg.resolve({"session.participant": participant, "protocol.blocks": 2,
                          "protocol.trials_per_block": 3, "protocol.familiarization_s": 0.5,
                          "calibration.hold_s": 0.6, "estimator.enabled": False})
    session = build_simulated(config, path)

    def abort_after_two(event):
        if event.summary.index == 1:
            session.runner.abort()

    session.runner.subscribe(TrialFinished, abort_after_two)
    assert session.runner.run() == "aborted"
    return path


def test_an_aborted_session_in_the_output_folder_is_resumed_into_a_new_file(qtbot, window, tmp_path):
    old = aborted_session(tmp_path / "P060-first.h5", "P060")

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
    # the participant's total runs on from the first file's two trials
    scores = data.tables["trials"]["score"]
    assert panel.game.state.score == f"Score {scores[-1]}   total {scores.sum()}"

    # back at the setup the first file is not offered again, and the list says why
    qtbot.mouseClick(panel.new_button, Qt.LeftButton)
    assert window.stack.currentWidget() is form
    qtbot.waitUntil(lambda: "was resumed into" in form.interrupted_label.text(), timeout=10000)
    assert "P060-first.h5 was resumed into P060-resumed.h5 (not offered again)" in form.interrupted_label.text()
    assert all(form.interrupted_choice.itemData(i) != old for i in range(form.interrupted_choice.count()))
    assert form.resume_button.isHidden()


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


TWO_BLOCKS = LONG_SESSION.replace("blocks = 1\ntrials_per_block = 1000", "blocks = 2\ntrials_per_block = 400")
assert TWO_BLOCKS != LONG_SESSION


def test_skip_to_next_block_ends_the_block_and_training_goes_on(qtbot, window, tmp_path):
    panel, out = start_from_gui(qtbot, window, tmp_path, TWO_BLOCKS, "skip", "P051")
    qtbot.waitUntil(lambda: panel.skip_button.isEnabled() and len(panel.prepared.runner.history) >= 2,
                    timeout=30000)
    answer_next_question(QMessageBox.Yes)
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


def test_skip_in_the_last_block_asks_first_and_ends_the_session_aborted_not_completed(qtbot, window, running):
    panel, out = running
    qtbot.waitUntil(panel.skip_button.isEnabled, timeout=30000)
    answer_next_question(QMessageBox.No)
    qtbot.mouseClick(panel.skip_button, Qt.LeftButton)
    n = len(panel.prepared.runner.history)
    qtbot.waitUntil(lambda: len(panel.prepared.runner.history) >= n + 3, timeout=30000)
    assert panel.running and panel.final_status is None  # "No" changed nothing
    answer_next_question(QMessageBox.Yes)
    qtbot.mouseClick(panel.skip_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
    assert panel.final_status == "aborted"
    data = read_session(out)
    assert data.attrs["status"] == "aborted"
    kinds = list(data.tables["events"]["kind"])
    assert kinds[-2:] == ["skip", "aborted"]
    assert "ended early in its last block" in data.tables["events"]["message"][-1]
    assert data.rows("trials") == len(panel.prepared.runner.history) < 1000


def events_after(data, kind):
    """The kinds of the events after the last one of ``kind``."""
    kinds = list(data.tables["events"]["kind"])
    return kinds[len(kinds) - kinds[::-1].index(kind):]


def test_abort_while_paused_stops_there_without_a_resume_or_a_new_trial(qtbot, window, running):
    panel, out = running
    qtbot.mouseClick(panel.pause_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.message.text() == "Paused. Click Resume to continue.", timeout=30000)
    held = len(panel.prepared.runner.history)
    answer_next_question(QMessageBox.Yes)
    qtbot.mouseClick(panel.abort_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
    data = read_session(out)
    assert events_after(data, "pause") == ["aborted"]
    assert data.rows("trials") == data.rows("decisions") == held
    assert (data.tables["stream"]["trial"] < held).all()  # no sample of a trial after the pause


def test_closing_the_window_at_a_block_break_stops_there_without_a_resume_or_a_new_trial(qtbot, window, tmp_path):
    panel, out = start_from_gui(qtbot, window, tmp_path, TWO_BLOCKS.replace("= 400", "= 3"), "close", "P052")
    qtbot.waitUntil(lambda: panel.resume_button.text() == "Continue with block 2"
                    and panel.resume_button.isEnabled(), timeout=30000)
    assert panel.game.state.message.startswith("Break")
    answer_next_question(QMessageBox.Yes)
    file_menu = window.menuBar().actions()[0].menu()
    next(a for a in file_menu.actions() if a.text() == "&Quit").trigger()  # File > Quit
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=30000)
    assert not panel.running
    data = read_session(out)
    assert data.attrs["status"] == "aborted"
    assert events_after(data, "break") == ["pause", "aborted"]
    assert data.rows("trials") == data.rows("decisions") == 3
    assert (data.tables["stream"]["trial"] < 3).all()


def test_a_damaged_file_in_the_output_folder_is_named_and_the_others_are_still_offered(qtbot, window, tmp_path):
    aborted_session(tmp_path / "P062-a.h5", "P062")
    damaged = aborted_session(tmp_path / "P063-b.h5", "P063")
    damage_chunk(damaged, "trials/interrupted")
    form = window.setup
    form.output.clear()
    qtbot.keyClicks(form.output, str(tmp_path / "P064.h5"))
    qtbot.keyClick(form.output, Qt.Key_Return)
    qtbot.waitUntil(lambda: not form.interrupted_box.isHidden(), timeout=10000)
    offered = [form.interrupted_choice.itemText(i) for i in range(form.interrupted_choice.count())]
    assert "P062-a.h5: participant P062, aborted after 2 trials" in offered
    assert "P063-b.h5 is damaged: " in form.interrupted_label.text()
    assert "trials/interrupted" in form.interrupted_label.text()
    # its status is readable, so it is listed; resuming it is refused with a message
    assert "P063-b.h5: participant P063, aborted (its trials cannot be counted)" in offered
    form.interrupted_choice.setCurrentIndex(offered.index(
        "P063-b.h5: participant P063, aborted (its trials cannot be counted)"))
    qtbot.mouseClick(form.resume_button, Qt.LeftButton)
    assert "P063-b.h5 cannot be resumed" in form.message.text()
    assert window.stack.currentWidget() is form and not (tmp_path / "P064.h5").exists()


LAGGING_FILTER = LONG_SESSION.replace("[estimator]\nenabled = false\n", "[estimator]\nenabled = true\n")
assert LAGGING_FILTER != LONG_SESSION


def slow_filter(panel, seconds):
    """The skill filter takes ``seconds`` per trial (a slow machine): on the virtual clock
    the trials then run far ahead of their estimates."""
    estimator = panel.prepared.runner.estimator
    update = estimator.update

    def slow_update(trial):
        time.sleep(seconds)  # the simulated slowness itself, not a wait in the test
        return update(trial)

    estimator.update = slow_update


def far_behind(panel, trials=30, behind=10) -> bool:
    """At least ``trials`` trials done and the filter ``behind`` trials behind them: far
    enough that its catch-up after an abort or quit outlasts the checks made while it runs
    (on a loaded machine the game slows too, and a filter only a trial or two behind can
    catch up before the panel's next frame)."""
    runner = panel.prepared.runner
    return len(runner.history) >= trials and runner.snapshot().estimates_behind >= behind


def estimated(panel) -> int:
    """The trials the panel says the catching-up filter has estimated ("..., 3 of 25 trials
    estimated")."""
    text = panel.message.text()
    if "waiting for the skill filter" not in text:
        return -1
    return int(text.split(" of ")[0].split(", ")[-1])


def estimates_stop_event(data):
    events = data.tables["events"]
    hits = [m for k, m in zip(events["kind"], events["message"]) if k == "estimator" and "stop" in m]
    assert len(hits) == 1, list(events["message"])
    return hits[0]


def test_abort_while_the_filter_lags_shows_its_progress_and_can_stop_waiting(qtbot, window, tmp_path):
    panel, out = start_from_gui(qtbot, window, tmp_path, LAGGING_FILTER, "lag", "P053")
    slow_filter(panel, 0.25)
    qtbot.waitUntil(lambda: far_behind(panel), timeout=60000)
    answer_next_question(QMessageBox.Yes)
    qtbot.mouseClick(panel.abort_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: "waiting for the skill filter to catch up" in panel.message.text(), timeout=30000)
    assert panel.stop_wait_button.isVisible() and not panel.abort_button.isEnabled()
    assert panel.game.state.message == "Please wait"
    first = panel.message.text()
    before = estimated(panel)
    qtbot.waitUntil(lambda: estimated(panel) > before, timeout=30000)  # the progress moves
    qtbot.mouseClick(panel.stop_wait_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=15000)
    assert panel.final_status == "aborted" and first != panel.message.text()
    data = read_session(out)
    assert data.attrs["status"] == "aborted"
    n_trials, n_estimates = int((data.tables["trials"]["interrupted"] == 0).sum()), data.rows("estimates")
    assert 0 < n_estimates < n_trials
    last = int(data.tables["estimates"]["trial"][-1])
    message = estimates_stop_event(data)
    assert f"skill estimates stop before trial {last + 2}" in message
    assert f"{n_trials - n_estimates} completed trial(s) have no estimate" in message


def test_closing_while_the_filter_lags_keeps_the_window_until_the_file_is_closed(qtbot, window, tmp_path):
    panel, out = start_from_gui(qtbot, window, tmp_path, LAGGING_FILTER, "lagclose", "P054")
    slow_filter(panel, 0.25)
    qtbot.waitUntil(lambda: far_behind(panel), timeout=60000)
    file_menu = window.menuBar().actions()[0].menu()
    quit_action = next(a for a in file_menu.actions() if a.text() == "&Quit")
    answer_next_question(QMessageBox.Yes)
    quit_action.trigger()
    qtbot.waitUntil(lambda: "waiting for the skill filter to catch up" in panel.message.text(), timeout=30000)
    assert window.isVisible()  # the GUI stays responsive and says what it waits for
    qtbot.waitUntil(lambda: estimated(panel) >= 1, timeout=30000)
    answer_next_question(QMessageBox.Yes)  # "Stop waiting for it and quit ...?"
    quit_action.trigger()
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=15000)
    assert not panel.running
    data = read_session(out)
    assert data.attrs["status"] == "aborted"
    last = int(data.tables["estimates"]["trial"][-1])
    assert f"skill estimates stop before trial {last + 2}" in estimates_stop_event(data)


def test_a_full_disk_stops_the_session_with_a_dialog_and_keeps_the_trials_written_before(qtbot, window, tmp_path):
    import errno

    from PySide6.QtWidgets import QApplication

    panel, out = start_from_gui(qtbot, window, tmp_path, LONG_SESSION, "full", "P055")
    writer = panel.prepared.session.writer
    flush = writer.flush
    written = {}

    def flush_until_full(*args, **kwargs):
        if len(panel.prepared.runner.history) >= 5:  # the disk fills up after trial 5
            raise OSError(errno.ENOSPC, "No space left on device")
        flush(*args, **kwargs)
        written["trials"] = len(panel.prepared.runner.history)

    writer.flush = flush_until_full
    qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)

    def dialog():
        boxes = [w for w in QApplication.topLevelWidgets() if isinstance(w, QMessageBox) and w.isVisible()]
        return boxes[0] if boxes else None

    qtbot.waitUntil(lambda: dialog() is not None, timeout=5000)
    box = dialog()
    assert box.windowTitle() == "Session stopped"
    assert f"The disk holding {out} is full" in box.text() and "MB free now" in box.text()
    qtbot.mouseClick(box.button(QMessageBox.Ok), Qt.LeftButton)
    qtbot.waitUntil(lambda: dialog() is None, timeout=5000)
    assert not panel.running and panel.new_button.isEnabled()
    data = read_session(out)  # the file opens, with every trial flushed before the disk filled
    assert int((data.tables["trials"]["interrupted"] == 0).sum()) >= written["trials"] >= 4


def test_the_participant_window_on_the_consoles_screen_says_get_ready_and_leaves_the_controls_free(qtbot, window, short_config, tmp_path):
    set_up(qtbot, window, short_config, tmp_path / "P065.h5", pseudonym="P065")
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    calibrate_all(qtbot, window.wizard)
    qtbot.mouseClick(window.wizard.button(QWizard.FinishButton), Qt.LeftButton)
    panel = window.panel
    assert panel.screen_choice.count() == 1  # one screen: the console's
    qtbot.mouseClick(panel.show_participant, Qt.LeftButton)
    participant = panel.participant_window
    qtbot.waitUntil(participant.isVisible)
    assert participant.view.state.message == "Get ready"  # not an empty grid
    assert not participant.isFullScreen()
    start = panel.start_button.mapToGlobal(panel.start_button.rect().center())
    assert not participant.frameGeometry().contains(start)
    qtbot.keyClick(participant, Qt.Key_Escape)
    assert not participant.frameGeometry().contains(start)
    qtbot.mouseClick(panel.start_button, Qt.LeftButton)  # the controls are still there to click
    assert panel.running


@pytest.mark.parametrize("which", ["SIGTERM", "SIGINT"])
def test_sigterm_or_ctrl_c_in_the_terminal_stops_the_session_and_closes_its_file(qtbot, window, running, which):
    import os
    import signal

    from console.gui.app import install_signal_handlers

    panel, out = running
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        install_signal_handlers(window)
        os.kill(os.getpid(), getattr(signal, which))
        qtbot.waitUntil(lambda: not window.isVisible(), timeout=30000)
    finally:
        for s, h in before.items():
            signal.signal(s, h)
    assert not panel.running
    assert read_session(out).attrs["status"] == "aborted"


def test_a_crashed_file_in_the_output_folder_is_recovered_from_the_setup(qtbot, window, tmp_path):
    import h5py

    from tests.sessions.test_recovery import killed_file

    crashed = killed_file(tmp_path, "P070-crashed.h5")
    form = window.setup
    form.output.clear()
    qtbot.keyClicks(form.output, str(tmp_path / "P070-new.h5"))
    qtbot.keyClick(form.output, Qt.Key_Return)
    qtbot.waitUntil(lambda: not form.interrupted_box.isHidden(), timeout=10000)
    assert form.interrupted_choice.currentText() == "P070-crashed.h5: participant P7, interrupted after 3 trials"
    qtbot.mouseClick(form.recover_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: "write flags cleared" in form.message.text(), timeout=10000)
    assert "P070-crashed.before-recover.h5" in form.message.text()
    with h5py.File(crashed, "r") as f:  # a plain HDF5 reader opens it now
        assert f.attrs["status"] == "interrupted" and f["trials/re"].shape == (3,)
    # listed again as recovered, its backup copy not at all
    qtbot.waitUntil(lambda: "recovered" in form.interrupted_choice.currentText(), timeout=10000)
    assert form.interrupted_choice.count() == 1
