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
    assert "'protocol.blocks' must be an integer in [1, 100], got 0" in form.message.text()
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
    # every registered source, each with the row its declaration generates; the default first
    offered = [form.glove.itemData(i) for i in range(form.glove.count())]
    assert offered == ["simulated", "dk1", "lsl", "replay", "sgconnect"]
    form.glove.setCurrentIndex(form.glove.findData("sgconnect"))
    row = form.glove_rows["sgconnect"]
    assert not row.isHidden() and all(form.glove_rows[n].isHidden() for n in offered if n != "sgconnect")
    assert list(row.declared)[:2] == ["device_address", "library_path"]
    assert form.field_for("glove.sgconnect.library_path") is row.widget("library_path")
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


def load_file(qtbot, form, path):
    form.config_path.clear()
    qtbot.keyClicks(form.config_path, str(path))
    qtbot.mouseClick(form.load_config, Qt.LeftButton)


def type_into(qtbot, widget, text):
    widget.selectAll()
    qtbot.keyClicks(widget, text)


def test_loading_a_config_keeps_what_it_does_not_set_and_start_records_what_the_form_shows(qtbot, window, tmp_path):
    form = window.setup
    type_into(qtbot, form.pseudonym, "P077")
    type_into(qtbot, form.seed, "123")
    form.curriculum.setCurrentText("heuristic")
    form.settings.setPlainText("")
    qtbot.keyClicks(form.settings, "window = 5")
    other_model = next(form.model.itemText(i) for i in range(form.model.count())
                       if form.model.itemText(i) != form.model.currentText())
    form.model.setCurrentText(other_model)
    partial = tmp_path / "partial.toml"
    partial.write_text("[protocol]\nblocks = 3\nfamiliarization_s = 1.5\n")
    load_file(qtbot, form, partial)
    assert "Loaded" in form.message.text() and "protocol.blocks" in form.message.text()
    assert "the fields it does not set are as you typed them" in form.message.text()
    assert (form.pseudonym.text(), form.seed.text(), form.curriculum.currentText(), form.model.currentText()) \
        == ("P077", "123", "heuristic", other_model)
    assert form.settings.toPlainText() == "window = 5" and form.blocks.value() == 3
    type_into(qtbot, form.output, str(tmp_path / "P077.h5"))
    qtbot.mouseClick(form.start, Qt.LeftButton)
    qtbot.waitUntil(lambda: window.wizard is not None and window.wizard.isVisible())
    recorded = window.prepared.config  # the configuration the session file stores
    assert recorded["session.participant"] == "P077" and recorded["session.seed"] == 123
    assert recorded["session.curriculum"] == "heuristic" and recorded["session.model"] == other_model
    assert recorded["curriculum.settings"] == {"window": 5} and recorded["protocol.blocks"] == 3
    assert recorded["protocol.familiarization_s"] == 1.5  # the file's other keys apply


def test_large_values_are_held_and_values_beyond_the_form_are_refused_with_nothing_applied(qtbot, window, tmp_path):
    form = window.setup
    big = tmp_path / "big.toml"
    # the largest values the configuration allows (sessions.config.BOUNDS) are held exactly
    big.write_text(f"[session]\nseed = {2**32 - 1}\n[protocol]\nblocks = 100\ntrials_per_block = 1000\n")
    load_file(qtbot, form, big)
    assert "Loaded" in form.message.text()
    assert (form.seed.text(), form.blocks.value(), form.trials.value()) == (str(2**32 - 1), 100, 1000)
    before = (form.pseudonym.text(), form.seed.text(), form.blocks.value(), form.curriculum.currentText())
    for text, key in ((f'[session]\nparticipant = "P099"\ncurriculum = "random"\nseed = {2**32}\n', "session.seed"),
                      (f'[session]\nparticipant = "P099"\ncurriculum = "random"\nseed = {2**64}\n', "session.seed"),
                      ('[session]\nparticipant = "P099"\n[protocol]\nblocks = 101\n', "protocol.blocks")):
        huge = tmp_path / "huge.toml"
        huge.write_text(text)
        load_file(qtbot, form, huge)
        assert f"'{key}'" in form.message.text() and "The form is as it was" in form.message.text()
        assert (form.pseudonym.text(), form.seed.text(), form.blocks.value(),
                form.curriculum.currentText()) == before


def test_a_config_that_is_not_utf8_or_names_an_unknown_preset_is_refused_and_leaves_no_trace(qtbot, window, tmp_path):
    form = window.setup
    presets = [form.model.itemText(i) for i in range(form.model.count())]
    latin = tmp_path / "latin1.toml"
    latin.write_bytes('[session]\nparticipant = "P\xe9"\n'.encode("latin-1"))
    load_file(qtbot, form, latin)
    assert "is not UTF-8 text" in form.message.text()
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('[session]\nmodel = "no-such-preset"\n')
    load_file(qtbot, form, unknown)
    assert "unknown model preset 'no-such-preset'" in form.message.text()
    assert [form.model.itemText(i) for i in range(form.model.count())] == presets


def test_tab_leaves_the_curriculum_settings_box(qtbot, window):
    form = window.setup
    form.settings.setFocus()
    qtbot.waitUntil(form.settings.hasFocus)
    qtbot.keyClick(form.settings, Qt.Key_Tab)
    assert "\t" not in form.settings.toPlainText()
    qtbot.waitUntil(lambda: not form.settings.hasFocus())


def test_a_glove_plugin_gets_a_setup_row_from_its_declaration(qtbot, monkeypatch):
    """The example glove source of tests/hardware (one file plus its entry point) is offered with
    a row generated from its declared settings; nothing in the console names it."""
    from importlib.metadata import EntryPoint

    from console.gui.setup_form import SetupForm
    from core.errors import ConfigError
    from sessions import gloves

    eps = {**gloves.available(),
           "sway": EntryPoint("sway", "tests.hardware.test_glove_plugin_example:SwayGlove", gloves.GROUP)}
    monkeypatch.setattr(gloves, "available", lambda: eps)
    form = SetupForm()
    qtbot.addWidget(form)
    form.show()
    index = form.glove.findData("sway")
    assert form.glove.itemText(index) == "A swaying hand (test)"
    form.glove.setCurrentIndex(index)
    row = form.glove_rows["sway"]
    assert row.isVisible() and not form.dk1_row.isVisible() and list(row.declared) == ["rate_hz", "period_s"]
    assert row.widget("period_s").placeholderText() == "1.0  (seconds from A to B and back)"
    qtbot.keyClicks(row.widget("period_s"), "2.5")
    given = form.overrides()
    assert given["glove.source"] == "sway" and given["glove.sway.period_s"] == 2.5
    assert "glove.sway.rate_hz" not in given  # left empty: the source's own default
    row.widget("rate_hz").setText("fast")
    with pytest.raises(ConfigError, match="'rate_hz' must be a finite number, got 'fast'"):
        form.overrides()
