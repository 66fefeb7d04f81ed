"""The gamma posterior beside the FME plot: live, from the runner's estimates of a co-adapted
session, and in the review of its file; absent for a fixed-model session."""
from __future__ import annotations

import numpy as np
import pytest

from console.gui.plots import LivePlots
from console.gui.review import ReviewWindow
from sessions import config as cfg
from sessions.estimation import make_estimator
from sessions.events import EstimateReady
from sessions.session_file import read_session
from sessions.simulate import build_simulated

SMALL = {"session.participant": "P013", "protocol.blocks": 2, "protocol.trials_per_block": 3,
         "protocol.familiarization_s": 0.5, "calibration.hold_s": 0.6, "estimator.particles": 100}


@pytest.fixture(scope="module")
def coadapt_file(tmp_path_factory):
    """A completed co-adapted session and the estimate rows the runner announced."""
    path = tmp_path_factory.mktemp("gui-co") / "P013.h5"
    config = cfg.resolve({**SMALL, "estimator.coadapt": True})
    news = []
    session = build_simulated(config, path, estimator=make_estimator(config),
                              subscribers=((EstimateReady, news.append),))
    assert session.runner.run() == "completed"
    return path, news


def test_live_plots_show_gamma_mean_and_band_per_trial(qtbot, coadapt_file):
    path, news = coadapt_file
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.show()
    assert plots.gamma_plot is None, "no gamma plot before a co-adapted estimate"
    for estimate in news:
        plots.add_estimate(estimate)
    def drawn():
        x = plots.gamma_plot is not None and plots.gamma_mean.getData()[0]
        return x is not None and x is not False and len(x) == 6

    qtbot.waitUntil(drawn, timeout=5000)
    est = read_session(path).tables["estimates"]
    x, y = plots.gamma_mean.getData()
    np.testing.assert_array_equal(x, np.arange(6))
    np.testing.assert_allclose(y, est["params_mean"][:, 0])
    np.testing.assert_allclose(plots.gamma_lo.getData()[1], est["params_lo"][:, 0])
    np.testing.assert_allclose(plots.gamma_hi.getData()[1], est["params_hi"][:, 0])
    assert "gamma" in plots.gamma_plot.titleLabel.text


def test_the_review_of_a_coadapted_file_shows_gamma_and_a_fixed_one_does_not(qtbot, coadapt_file, tmp_path):
    path, _ = coadapt_file
    w = ReviewWindow(path)
    qtbot.addWidget(w)
    w.show()
    est = read_session(path).tables["estimates"]
    np.testing.assert_allclose(w.skill.gamma_mean.getData()[1], est["params_mean"][:, 0])
    fixed_path = tmp_path / "P014.h5"
    config = cfg.resolve({**SMALL, "session.participant": "P014"})
    assert build_simulated(config, fixed_path, estimator=make_estimator(config)).runner.run() == "completed"
    fixed = ReviewWindow(fixed_path)
    qtbot.addWidget(fixed)
    fixed.show()
    assert len(fixed.skill.fme_mean.getData()[1]) == 6 and fixed.skill.gamma_plot is None
