"""Errors in GUI workers and in plugins reach the experimenter: one line on the command line,
a message in the GUI with Start usable again, the traceback in the log file whose path the
Help menu shows."""
from __future__ import annotations

import logging
import os
from importlib.metadata import EntryPoint

import pytest
from PySide6.QtCore import Qt

from console.cli import main
from console.log_file import LOG_DIR_ENV, log_path, setup_logging
from core.curriculum import Curriculum
from plugins import registry


class ExplodingCurriculum(Curriculum):
    """A third-party plugin with a bug in its constructor (not one of our errors)."""

    def __init__(self, settings=None):
        raise ZeroDivisionError("boom in the plugin's constructor")

    def choose(self, context):  # pragma: no cover - never built
        raise AssertionError


EXPLODING = EntryPoint(name="exploding", value=f"{__name__}:ExplodingCurriculum", group=registry.GROUP)


@pytest.fixture
def exploding(monkeypatch):
    real = registry.available()
    monkeypatch.setattr(registry, "available", lambda: {**real, "exploding": EXPLODING})


def log_text() -> str:
    return log_path().read_text(encoding="utf-8") if log_path().exists() else ""


def test_the_log_goes_to_the_folder_the_environment_names_and_rotates(tmp_path, monkeypatch):
    monkeypatch.setenv(LOG_DIR_ENV, str(tmp_path / "logs"))
    assert log_path() == tmp_path / "logs" / "curriculum-console.log"
    root = logging.getLogger()
    before = list(root.handlers)
    try:
        assert setup_logging() == (tmp_path / "logs" / "curriculum-console.log").resolve()
        assert setup_logging() == log_path().resolve()  # once per file
        added = [h for h in root.handlers if h not in before]
        assert len(added) == 1 and added[0].maxBytes > 0 and added[0].backupCount >= 1
        logging.getLogger("tests.workers").warning("a line for the log")
        added[0].flush()
        assert "WARNING" in log_text() and "tests.workers: a line for the log" in log_text()
    finally:
        for h in root.handlers[:]:
            if h not in before:
                root.removeHandler(h)
                h.close()


def test_a_plugin_whose_constructor_raises_is_one_line_and_exit_2(tmp_path, exploding, capsys):
    out = tmp_path / "s.h5"
    assert main(["simulate", "--curriculum", "exploding", "--trials", "4", "--blocks", "1",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("curriculum-console: error: curriculum 'exploding' could not be built")
    assert "ZeroDivisionError: boom in the plugin's constructor" in err[0]
    assert not out.exists()
    assert "Traceback" in log_text() and "boom in the plugin's constructor" in log_text()


def test_the_gui_says_why_a_plugin_failed_and_start_stays_usable(qtbot, tmp_path, exploding):
    from console.gui.main_window import MainWindow

    w = MainWindow(warm_up=False)
    qtbot.addWidget(w)
    w.show()
    form = w.setup
    form.curriculum.setCurrentText("exploding")
    form.output.setText(str(tmp_path / "P001.h5"))
    qtbot.mouseClick(form.start, Qt.LeftButton)
    assert "curriculum 'exploding' could not be built" in form.message.text()
    assert "ZeroDivisionError" in form.message.text()
    assert w.wizard is None and not (tmp_path / "P001.h5").exists()
    assert form.start.isEnabled() and form.isEnabled()
    form.curriculum.setCurrentText("random")  # the experimenter chooses another and goes on
    qtbot.mouseClick(form.start, Qt.LeftButton)
    assert w.wizard is not None and w.wizard.isVisible()
    from PySide6.QtWidgets import QWizard

    QWizard.reject(w.wizard)


def test_a_warm_up_that_fails_with_a_bug_enables_start_and_says_so(qtbot, monkeypatch):
    import sessions.warmup
    from console.gui.main_window import MainWindow

    def broken(name):
        raise KeyError(f"kernel table of {name}")

    monkeypatch.setattr(sessions.warmup, "warm_up_curriculum", broken)
    w = MainWindow(warm_up=True)
    qtbot.addWidget(w)
    assert not w.setup.start.isEnabled()
    qtbot.waitUntil(w.setup.start.isEnabled, timeout=30_000)
    text = w.setup.message.text()
    assert "Preparing the numerical kernels failed: unexpected error KeyError" in text
    assert str(log_path()) in text and not w.setup.warmup_bar.isVisible()
    assert "numba warm-up failed" in log_text() and "kernel table of" in log_text()


def test_a_plugin_that_raises_in_the_warm_up_is_skipped_not_fatal(qtbot, exploding):
    from console.gui.workers import run_in_worker
    from sessions.warmup import warm_up_curricula

    results = []
    run_in_worker(warm_up_curricula, ["exploding"], name="warm-up", on_result=results.append)
    qtbot.waitUntil(lambda: bool(results), timeout=30_000)
    seconds, skipped = results[0]
    assert seconds >= 0 and len(skipped) == 1 and skipped[0].startswith("exploding: curriculum 'exploding'")


def test_a_folder_scan_that_fails_shows_the_error(qtbot, window, tmp_path, monkeypatch):
    import console.gui.setup_form as setup_form

    def broken(folder):
        raise PermissionError(f"[Errno 13] Permission denied: '{folder}'")

    monkeypatch.setattr(setup_form, "find_interrupted", broken)
    window.setup.output.setText(str(tmp_path / "P001.h5"))
    window.setup.scan_output_folder()
    qtbot.waitUntil(lambda: "could not be searched" in window.setup.message.text(), timeout=10_000)
    assert "PermissionError" in window.setup.message.text() and window.setup.start.isEnabled()


def test_the_help_menu_shows_the_log_file(qtbot, window):
    from PySide6.QtWidgets import QApplication

    menus = {a.text().replace("&", ""): a.menu() for a in window.menuBar().actions()}
    entries = [a.text() for a in menus["Help"].actions()]
    assert entries == [f"Log file: {log_path()}"]
    assert str(log_path()).startswith(os.environ[LOG_DIR_ENV])  # never the real home in tests
    window.log_action.trigger()
    assert QApplication.clipboard().text() == str(log_path())


def test_a_bad_setting_puts_the_cursor_into_its_field(qtbot, window, tmp_path):
    """The key comes from the error itself (SettingError.key), not from its text."""
    form = window.setup
    form.curriculum.setCurrentText("snmpc")
    form.settings.setPlainText("horizon = 0")
    form.output.setText(str(tmp_path / "P001.h5"))
    form.pseudonym.setFocus()
    qtbot.mouseClick(form.start, Qt.LeftButton)
    assert "'curriculum.settings.horizon' must be an integer in [1, 8], got 0" in form.message.text()
    assert form.settings.hasFocus() and window.wizard is None
    assert form.field_for("protocol.max_trial_s") is None and form.field_for("glove.replay.path") is form.replay_path
    assert form.field_for("glove.replay.speed") is form.replay_row.widget("speed")  # the generated row
