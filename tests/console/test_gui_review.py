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
