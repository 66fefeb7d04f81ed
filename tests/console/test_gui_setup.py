"""The setup form refuses what would go wrong, with a message, and loses nothing typed."""
from __future__ import annotations

import pytest
from PySide6.QtCore import Qt

from tests.console.conftest import set_up


def click_start(qtbot, window):
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)


@pytest.mark.parametrize("name", ["Anna Smith", "Anna", "jan de vries"])
def test_a_pseudonym_that_looks_like_a_real_name_is_refused(qtbot, window, short_config, tmp_path, name):
    out = tmp_path / "x.h5"
    set_up(qtbot, window, short_config, out, pseudonym=name)
    click_start(qtbot, window)
    assert "looks like a real name" in window.setup.message.text()
    assert window.wizard is None and not out.exists()
    assert window.setup.pseudonym.text() == name and window.setup.output.text() == str(out)


def test_an_existing_session_file_is_never_overwritten(qtbot, window, short_config, tmp_path):
    out = tmp_path / "P001.h5"
    out.write_bytes(b"precious")
    set_up(qtbot, window, short_config, out)
    click_start(qtbot, window)
    assert "already exists" in window.setup.message.text()
    assert "never overwritten" in window.setup.message.text()
    assert out.read_bytes() == b"precious" and window.wizard is None


def test_a_missing_folder_or_a_wrong_suffix_is_refused(qtbot, window, short_config, tmp_path):
    set_up(qtbot, window, short_config, tmp_path / "nowhere" / "P001.h5")
    click_start(qtbot, window)
    assert "does not exist" in window.setup.message.text()
    window.setup.output.setText(str(tmp_path / "P001.txt"))
    click_start(qtbot, window)
    assert "must end in .h5" in window.setup.message.text()


def test_a_bad_config_file_names_the_key_and_leaves_the_form_as_it_was(qtbot, window, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[protocol]\nblocks = 0\n")
    form = window.setup
    form.blocks.setValue(3)
    qtbot.keyClicks(form.config_path, str(bad))
    qtbot.mouseClick(form.load_config, Qt.LeftButton)
    assert "'protocol.blocks' must be an integer >= 1" in form.message.text()
    assert form.blocks.value() == 3
    form.config_path.setText(str(tmp_path / "missing.toml"))
    qtbot.mouseClick(form.load_config, Qt.LeftButton)
    assert "does not exist" in form.message.text()


def test_bad_curriculum_settings_are_refused_before_any_file_is_made(qtbot, window, short_config, tmp_path):
    out = tmp_path / "P002.h5"
    set_up(qtbot, window, short_config, out)
    form = window.setup
    form.settings.setPlainText("horizon = 99\n")
    click_start(qtbot, window)
    assert "horizon" in form.message.text()
    assert window.wizard is None and not out.exists()
    form.settings.setPlainText("horizon = \n")
    click_start(qtbot, window)
    assert "not valid TOML" in form.message.text()
    assert form.settings.toPlainText() == "horizon = \n"


def test_each_glove_source_shows_its_own_settings(qtbot, window, short_config, tmp_path):
    form = window.setup
    assert [form.glove.itemData(i) for i in range(form.glove.count())] == ["simulated", "dk1", "replay"]
    form.glove.setCurrentIndex(form.glove.findData("dk1"))
    assert not form.dk1_row.isHidden() and form.replay_row.isHidden() and form.realtime.isHidden()
    assert form.port.itemText(0) == "find the DK1 by its USB id"
    form.glove.setCurrentIndex(form.glove.findData("replay"))
    assert form.dk1_row.isHidden() and not form.replay_row.isHidden()
    set_up(qtbot, window, short_config, tmp_path / "P003.h5")
    form.glove.setCurrentIndex(form.glove.findData("replay"))
    click_start(qtbot, window)
    assert "Choose the recording to replay" in form.message.text()
    form.replay_path.setText(str(tmp_path / "missing.mat"))
    click_start(qtbot, window)
    assert "missing.mat" in form.message.text() and window.wizard is None


def test_start_waits_for_the_numba_warm_up(qtbot):
    from console.gui.main_window import MainWindow

    w = MainWindow(warm_up=True)
    qtbot.addWidget(w)
    assert not w.setup.start.isEnabled()
    assert "numerical kernels" in w.setup.warmup_label.text()
    qtbot.waitUntil(w.setup.start.isEnabled, timeout=120000)
    assert "Numerical kernels ready" in w.statusBar().currentMessage()
