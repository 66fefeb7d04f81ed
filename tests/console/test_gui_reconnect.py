"""The glove lost and back during training (the fake DK1 unplugged and plugged in again): one
session state, shown the same to the experimenter and the participant; after the reconnect the
session either runs and says so, or stays paused (when the experimenter asked) with a working
Resume; the /events entries carry the times things happened."""
from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMessageBox, QWizard

from sessions.resources import load_postures
from sessions.session_file import read_session
from tests.console.conftest import answer_next_question, click_next, record_page, set_up, trials_shown

pytest.importorskip("serial")
from hardware.dk1.fake import FakeDK1  # noqa: E402
from tests.console.test_gui_dk1 import dk1_config  # noqa: E402


def both_screens(panel) -> tuple[str, str]:
    """What the participant's window and the experimenter's copy of the game say."""
    return panel.participant_window.view.state.message, panel.game.state.message


def test_after_a_reconnect_the_session_runs_or_stays_paused_with_a_working_resume(qtbot, window, tmp_path):
    library = load_postures()
    rng = np.random.default_rng(5)
    asked = {"posture": "A"}

    def hand(_t):
        return library[asked["posture"]] + 0.004 * rng.standard_normal(20)

    with FakeDK1(hand) as fake:
        # the watchdog must outlast the fake's unplugging, which first waits up to 1 s for the
        # driver to read what was sent: a shorter one (0.3 s) could fire during that wait on a
        # busy machine and count one unplugging twice. The unplugging itself is seen at once
        # (the port fails).
        config = dk1_config(tmp_path / "dk1.toml", fake.path, trials=1000, watchdog_s=2.0)
        out = tmp_path / "P072-reconnect.h5"
        set_up(qtbot, window, config, out, pseudonym="P072")
        qtbot.mouseClick(window.setup.start, Qt.LeftButton)
        wizard = window.wizard
        qtbot.waitUntil(lambda: wizard.currentPage().bars.live is not None, timeout=10000)
        for page in wizard.posture_pages:
            asked["posture"] = page.name
            record_page(qtbot, wizard)
            click_next(qtbot, wizard)
        qtbot.mouseClick(wizard.button(QWizard.FinishButton), Qt.LeftButton)
        panel = window.panel
        qtbot.mouseClick(panel.show_participant, Qt.LeftButton)
        qtbot.mouseClick(panel.start_button, Qt.LeftButton)
        qtbot.waitUntil(lambda: trials_shown(panel) >= 2, timeout=30000)

        # 1. unplugged: both screens say the same; then plugged in again: it runs and says so
        fake.disconnect()
        qtbot.waitUntil(lambda: panel.message.text().startswith("On hold"), timeout=10000)
        assert "goes on by itself when the glove is back" in panel.message.text()
        assert both_screens(panel) == ("Please wait", "Please wait")
        glove_label = window.status_labels["glove"]  # the state is never cut short ("DISCONNI")
        qtbot.waitUntil(lambda: "DISCONNECTED" in glove_label.text(), timeout=10000)
        qtbot.waitUntil(lambda: glove_label.minimumWidth() >= glove_label.fontMetrics().horizontalAdvance(
            glove_label.text()), timeout=5000)
        held = trials_shown(panel)
        fake.reconnect()
        qtbot.waitUntil(lambda: trials_shown(panel) >= held + 3, timeout=30000)
        assert panel.message.text().startswith("Training: block 1")
        assert both_screens(panel) == ("", "")
        assert not panel.resume_button.isEnabled() and panel.pause_button.isEnabled()

        # 2. unplugged, the experimenter clicks Pause meanwhile: back, it stays paused; Resume works
        fake.disconnect()
        qtbot.waitUntil(lambda: panel.message.text().startswith("On hold"), timeout=10000)
        qtbot.mouseClick(panel.pause_button, Qt.LeftButton)
        qtbot.waitUntil(lambda: "stays paused when the glove is back" in panel.message.text(), timeout=5000)
        assert both_screens(panel) == ("Please wait", "Please wait")
        fake.reconnect()
        qtbot.waitUntil(lambda: panel.message.text() == "Paused. Click Resume to continue.", timeout=15000)
        assert both_screens(panel) == ("Paused", "Paused")
        assert panel.resume_button.isEnabled()
        paused_at = len(panel.prepared.runner.history)
        qtbot.mouseClick(panel.resume_button, Qt.LeftButton)
        qtbot.waitUntil(lambda: len(panel.prepared.runner.history) >= paused_at + 3, timeout=30000)
        assert both_screens(panel) == ("", "")

        answer_next_question(QMessageBox.Yes)
        qtbot.mouseClick(panel.abort_button, Qt.LeftButton)
        qtbot.waitUntil(lambda: panel.final_status is not None, timeout=30000)

    events = read_session(out).tables["events"]
    kinds, times = list(events["kind"]), np.asarray(events["t"])
    lost = [times[i] for i, k in enumerate(kinds) if k == "disconnect"]
    back = [times[i] for i, k in enumerate(kinds) if k == "reconnect"]
    told = "\n".join(f"{t:.3f} {k}: {m}" for t, k, m in zip(times, kinds, events["message"]))
    assert len(lost) == len(back) == 2, f"session events:\n{told}\nthe fake's: {fake.events}"
    # each reconnect is stamped after its disconnect (the test waited for the GUI in between,
    # at least one 16 ms display refresh), and before the next disconnect
    assert all(b > a + 0.01 for a, b in zip(lost, back))
    assert back[0] < lost[1]
    trials = read_session(out).tables["trials"]
    after_first = trials["t_start"][trials["t_start"] > back[0]]
    assert len(after_first) >= 3 and after_first[0] - back[0] < 5.0
