"""The review window on a session file written by a headless simulated session."""
from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt

from console.gui.review import ReviewWindow
from sessions import config as cfg
from sessions.estimation import make_estimator
from sessions.session_file import read_session
from sessions.simulate import build_simulated
from tests.console.conftest import damage_chunk


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    """A completed session: 2 blocks x 3 trials, heuristic curriculum, with estimates."""
    path = tmp_path_factory.mktemp("review") / "P007.h5"
    config = cfg.resolve({"session.participant": "P007", "session.curriculum": "heuristic",
                          "protocol.blocks": 2, "protocol.trials_per_block": 3,
                          "protocol.familiarization_s": 0.5, "calibration.hold_s": 0.6})
    build_simulated(config, path, estimator=make_estimator(config)).runner.run()
    return path


def test_stepping_through_the_trials_shows_each_ones_path_and_metrics(qtbot, session_file):
    w = ReviewWindow(session_file)
    qtbot.addWidget(w)
    w.show()
    data = read_session(session_file)
    trials, stream = data.tables["trials"], data.tables["stream"]
    assert "P007" in w.header.text() and "completed" in w.header.text() and "6 completed trials" in w.header.text()
    assert not w.prev_button.isEnabled()
    qtbot.mouseClick(w.next_button, Qt.LeftButton)
    assert w.trial_spin.value() == 2
    text = w.metrics.text()
    assert "Trial 2" in text and f"RE {trials['re'][1]:.3f}" in text and f"score {trials['score'][1]}" in text
    est = data.tables["estimates"]
    assert f"FME estimate {est['fme_mean'][1]:.3f}" in text
    assert f"true FME (simulated participant) {data.tables['truth']['fme'][1]:.3f}" in text
    x, y = w.path_curve.getData()
    expected = stream["x"][stream["trial"] == 1]
    np.testing.assert_allclose(x, expected[:, 0])
    np.testing.assert_allclose(y, expected[:, 1])
    w.trial_spin.setValue(6)
    assert not w.next_button.isEnabled()


def test_the_block_tab_draws_every_trajectory_of_the_chosen_block(qtbot, session_file):
    w = ReviewWindow(session_file)
    qtbot.addWidget(w)
    assert w.block_choice.count() == 2
    assert len(w.block_curves) == 3
    w.block_choice.setCurrentIndex(1)
    stream = read_session(session_file).tables["stream"]
    first = stream["x"][stream["trial"] == 3]
    np.testing.assert_allclose(w.block_curves[0].getData()[0], first[:, 0])
    assert w.block_info.text() == "3 trajectories"


def test_the_skill_tab_shows_the_files_estimates(qtbot, session_file):
    w = ReviewWindow(session_file)
    qtbot.addWidget(w)
    data = read_session(session_file)
    np.testing.assert_allclose(w.skill.fme_mean.getData()[1], data.tables["estimates"]["fme_mean"])
    np.testing.assert_allclose(w.skill.re_points.getData()[1], data.tables["trials"]["re"])
    assert "trial 6" in w.skill.decision_plot.titleLabel.text


def test_a_file_that_is_not_a_session_is_refused_and_the_review_stays(qtbot, session_file, tmp_path):
    w = ReviewWindow(session_file)
    qtbot.addWidget(w)
    bad = tmp_path / "notes.h5"
    bad.write_text("not hdf5")
    assert not w.open_file(bad)
    assert "not a readable HDF5 file" in w.header.text()
    assert len(w.trials) == 6


def test_a_damaged_chunk_is_named_and_skipped_and_the_rest_is_shown(qtbot, session_file, tmp_path):
    bad = tmp_path / "P007-bad-stream.h5"
    bad.write_bytes(session_file.read_bytes())
    damage_chunk(bad, "stream/x", chunk=1)
    w = ReviewWindow(bad)
    qtbot.addWidget(w)
    w.show()
    good = read_session(session_file)
    header = w.header.text()  # the damaged rows are named, whether the layer drops or fills them
    assert "P007" in header and "stream/x" in header and ("are lost" in header or "cannot be read" in header)
    assert len(w.trials) == 6  # every trial's metrics are still there
    qtbot.mouseClick(w.next_button, Qt.LeftButton)
    assert f"RE {good.tables['trials']['re'][1]:.3f}" in w.metrics.text()
    np.testing.assert_allclose(w.skill.fme_mean.getData()[1], good.tables["estimates"]["fme_mean"])

    worse = tmp_path / "P007-bad-trials.h5"
    worse.write_bytes(session_file.read_bytes())
    damage_chunk(worse, "trials/interrupted")
    w.open_file(worse)
    assert "P007-bad-trials.h5" in w.header.text()
    assert "no trial can be shown" in w.header.text() or "damaged and not shown" in w.header.text()
    assert "holds no completed trial" in w.metrics.text() or len(w.trials) < 6
    np.testing.assert_allclose(w.skill.fme_mean.getData()[1], good.tables["estimates"]["fme_mean"])


def test_save_report_writes_the_page_without_blocking_the_window(qtbot, session_file, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QFileDialog

    w = ReviewWindow(session_file)
    qtbot.addWidget(w)
    w.show()
    folder = tmp_path / "report"
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *a, **k: str(folder))
    qtbot.mouseClick(w.report_button, Qt.LeftButton)
    assert not w.report_button.isEnabled()  # while the worker writes
    qtbot.waitUntil(lambda: w.report_status.text().startswith("report written"), timeout=60_000)
    page = (folder / "report.html").read_text()
    assert "P007, heuristic curriculum" in page and "6 completed trials in 2 blocks" in page
    assert (folder / "skill.png").stat().st_size > 0 and w.report_button.isEnabled()
    (tmp_path / "file").write_text("x")
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *a, **k: str(tmp_path / "file"))
    qtbot.mouseClick(w.report_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: w.report_status.text().startswith("report not written"), timeout=60_000)
    assert "is a file; give a folder" in w.report_status.text()
