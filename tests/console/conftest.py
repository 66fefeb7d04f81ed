"""Fixtures for the GUI tests: a main window without start-up warm-up, a short session
configuration, and a helper that clicks through the calibration wizard as an experimenter."""
from __future__ import annotations

import gc

import pytest
from PySide6.QtCore import QEvent, Qt
from PySide6.QtWidgets import QApplication, QWizard

SHORT_SESSION = """\
[session]
curriculum = "snmpc"

[protocol]
blocks = 2
trials_per_block = 4
familiarization_s = 0.5
decision_deadline_s = 30.0  # a loaded machine must not turn SNMPC's decisions into fallbacks

[calibration]
hold_s = 0.6
settle_s = 0.5

[glove]
realtime = false

[curriculum.settings]
samples = 8                 # P = 4 as in the paper, fewer Monte Carlo samples: a quick test
"""


@pytest.fixture(autouse=True)
def garbage_collected_in_the_gui_thread(qapp):
    """As in the console (:func:`console.gui.app.collect_garbage_in_gui_thread`): during a GUI
    test only the GUI thread collects garbage. Afterwards the test's windows are deleted and
    their cycles collected here, in the GUI thread, before automatic collection is back for
    the tests without Qt; a worker thread collecting them later could deadlock with Qt.
    Objects a session start froze are unfrozen, so that the next test starts as a console
    does."""
    from console.gui.app import collect_garbage_in_gui_thread

    collector = collect_garbage_in_gui_thread()
    yield
    collector.timer.stop()
    QApplication.processEvents()
    QApplication.sendPostedEvents(None, QEvent.DeferredDelete)
    gc.unfreeze()  # what a session start froze (console.gui.app.freeze_garbage)
    gc.collect()
    gc.enable()


@pytest.fixture
def short_config(tmp_path):
    """A session TOML: SNMPC (P = 4, 8 samples), 2 blocks x 4 trials on the virtual clock, short calibration holds."""
    path = tmp_path / "short.toml"
    path.write_text(SHORT_SESSION)
    return path


@pytest.fixture
def window(qtbot):
    """The main window, shown, with the numba warm-up skipped (tests compile on first use).
    Afterwards an open wizard is cancelled and a running session stopped without the
    confirmations a user would get, then the window is closed."""
    from console.gui.main_window import MainWindow

    w = MainWindow(warm_up=False)
    w.show()
    yield w
    if w.wizard is not None and w.wizard.isVisible():
        QWizard.reject(w.wizard)
    assert w.panel.shutdown()
    w.close()
    w.deleteLater()


def set_up(qtbot, window, config_path, out_path, pseudonym="P042"):
    """Fill the setup form like an experimenter: load the config file, type the pseudonym and
    the output file."""
    form = window.setup
    form.config_path.clear()
    qtbot.keyClicks(form.config_path, str(config_path))
    qtbot.keyClick(form.config_path, Qt.Key_Return)
    assert "Loaded" in form.message.text(), form.message.text()  # a refused file would go unseen
    form.pseudonym.clear()
    qtbot.keyClicks(form.pseudonym, pseudonym)
    form.output.clear()
    qtbot.keyClicks(form.output, str(out_path))


def record_page(qtbot, wizard):
    """Click Record on the current posture page and wait until its samples are in."""
    page = wizard.currentPage()
    qtbot.mouseClick(page.record, Qt.LeftButton)
    qtbot.waitUntil(page.isComplete, timeout=10000)
    return page


def click_next(qtbot, wizard):
    qtbot.mouseClick(wizard.button(QWizard.NextButton), Qt.LeftButton)


def calibrate_all(qtbot, wizard):
    """Record every posture page in turn and arrive at the mapping page."""
    for _ in wizard.posture_pages:
        record_page(qtbot, wizard)
        click_next(qtbot, wizard)
    assert wizard.currentId() == wizard.mapping_id


def answer_next_question(button):
    """Click ``button`` (e.g. QMessageBox.Yes) on the next modal message box, as soon as it
    is shown (the box's exec() blocks the caller, so the click is scheduled beforehand)."""
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication, QMessageBox

    tries = [500]  # 5 s

    def click():
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox):
            box.button(button).click()
        elif tries[0] > 0:
            tries[0] -= 1
            QTimer.singleShot(10, click)

    QTimer.singleShot(0, click)


def trials_shown(panel) -> int:
    """Trials drawn in the session panel's RE plot (0 before its first redraw, when pyqtgraph
    holds no data at all)."""
    k = panel.plots.re_points.getData()[0]
    return 0 if k is None else len(k)


def damage_chunk(path, dataset: str, chunk: int = 0) -> None:
    """Scramble the stored bytes of one chunk of ``dataset`` in the session file at ``path``
    (up to 4 KiB, the 4-byte checksum at its end kept), as a bad disk sector would: its
    Fletcher-32 checksum then fails."""
    import h5py

    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(chunk)
    n = min(info.size - 4, 4096)
    with open(path, "r+b") as raw:
        raw.seek(info.byte_offset)
        scrambled = bytes(b ^ 0x5A for b in raw.read(n))
        raw.seek(info.byte_offset)
        raw.write(scrambled)
