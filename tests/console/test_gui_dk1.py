"""The console with a DK1 glove: the fake DK1 on a pseudo-terminal (the glove layer's own
test device) plays a participant who forms the posture the wizard shows, and the session runs
on its frames through the real serial driver."""
from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QWizard

from sessions.resources import load_postures
from sessions.session_file import read_session
from tests.console.conftest import click_next, record_page, set_up, trials_shown

pytest.importorskip("serial")
from hardware.dk1.fake import FakeDK1  # noqa: E402

POSTURES = ["A", "B", "C", "D", "E", "F"]


def dk1_config(path, port, trials=2, watchdog_s=2.0):
    """A DK1 session TOML: 1 block of ``trials`` trials of at most 0.3 s, six postures."""
    path.write_text(f"""\
[protocol]
blocks = 1
trials_per_block = {trials}
familiarization_s = 0.3
max_trial_s = 0.3

[calibration]
postures = {POSTURES!r}
hold_s = 0.3
settle_s = 0.05
min_samples = 20

[glove]
source = "dk1"

[glove.dk1]
port = "{port}"
mode = "stream"
watchdog_s = {watchdog_s}

[estimator]
enabled = false
""".replace("'", '"'))
    return path


def test_a_session_with_a_dk1_from_calibration_to_file(qtbot, window, tmp_path):
    library = load_postures()
    rng = np.random.default_rng(3)
    asked = {"posture": "A"}

    def hand(_t):
        return library[asked["posture"]] + 0.004 * rng.standard_normal(20)

    with FakeDK1(hand) as fake:
        config = dk1_config(tmp_path / "dk1.toml", fake.path)
        out = tmp_path / "P070-dk1.h5"
        set_up(qtbot, window, config, out, pseudonym="P070")
        form = window.setup
        assert form.glove.currentData() == "dk1" and form.port.currentData() == str(fake.path)
        qtbot.mouseClick(form.start, Qt.LeftButton)
        wizard = window.wizard
        qtbot.waitUntil(lambda: wizard.currentPage().bars.live is not None, timeout=10000)

        for page in wizard.posture_pages:
            asked["posture"] = page.name  # the participant forms the posture on the screen
            record_page(qtbot, wizard)
            click_next(qtbot, wizard)
        assert "Calibration accepted" in wizard.mapping_page.result.text()
        qtbot.mouseClick(wizard.button(QWizard.FinishButton), Qt.LeftButton)
        panel = window.panel
        qtbot.mouseClick(panel.start_button, Qt.LeftButton)
        qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)
        assert panel.final_status == "completed"
        assert "packets/s: " in window.status_labels["packets"].text()
        assert window.status_labels["packets"].text().split(": ")[1].isdigit()
        assert window.status_labels["glove"].text().endswith("released (session over)")

    data = read_session(out)
    assert data.attrs["status"] == "completed" and "dk1" in data.attrs["glove"].lower()
    assert data.rows("trials") == 2 and data.rows("truth") == 0
    labels = data.tables["calibration"]["labels"]
    assert sorted(set(labels)) == POSTURES and len(labels) >= 6 * 20
    assert trials_shown(panel) == 2
    assert panel.plots.series.true_fme == []  # no truth with a real glove


def test_a_glove_that_cannot_be_opened_is_reported_on_the_wizard_page(qtbot, window, tmp_path):
    config = dk1_config(tmp_path / "dk1.toml", tmp_path / "no-such-port")
    set_up(qtbot, window, config, tmp_path / "P071.h5", pseudonym="P071")
    qtbot.mouseClick(window.setup.start, Qt.LeftButton)
    page = window.wizard.currentPage()
    qtbot.waitUntil(lambda: "the glove could not be started" in page.status.text(), timeout=15000)
    assert "no-such-port" in page.status.text()
    assert "Cancel and start the session again" in page.status.text()
    assert not page.record.isEnabled()
    qtbot.mouseClick(window.wizard.button(QWizard.CancelButton), Qt.LeftButton)
    assert not (tmp_path / "P071.h5").exists()
