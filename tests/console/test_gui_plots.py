"""The live skill plots: a trial's news is drawn one plot per frame during a session, so the
game view painted by the same thread never waits for all of them (issue 14)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from console.gui.plots import STAGE_MS, LivePlots
from sessions.events import EstimateReady


def news(k, re, sot):
    summary = SimpleNamespace(index=k, re=re, sot=sot, start=(2.5, 2.5), target=(4.5, 4.5))
    return SimpleNamespace(summary=summary, true_fme=0.5 - 0.01 * k, true_w_hat=np.zeros((2, 4)))


def estimate(k):
    return EstimateReady(k, {"fme_mean": 0.4 - 0.01 * k, "fme_lo": 0.3, "fme_hi": 0.5,
               "w_hat_mean": np.full((2, 4), 0.1 * k), "w_hat_std": np.full((2, 4), 0.01)})


def drawn(item):
    x = item.getData()[0]
    return 0 if x is None else len(x)


def test_a_trials_news_is_drawn_one_plot_per_frame(qtbot):
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.show()
    for k in range(3):
        plots.add_trial(news(k, 0.1 * (k + 1), 0.2))
        plots.add_estimate(estimate(k))
    plots._coalesce.stop()
    plots._stage()  # what the coalescing timer does
    # the first plot at once, the others not yet: one plot's work per display frame
    assert drawn(plots.fme_mean) == 3 and drawn(plots.fme_true) == 3
    assert drawn(plots.re_points) == 0 and drawn(plots.sot_points) == 0
    qtbot.waitUntil(lambda: drawn(plots.sot_points) == 3, timeout=50 * STAGE_MS)
    np.testing.assert_allclose(plots.re_points.getData()[1], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(plots.w_mean[0].getData()[1], [0.0, 0.1, 0.2])


def test_flush_draws_everything_still_staged_at_once(qtbot):
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.add_trial(news(0, 0.7, 0.3))
    plots.add_estimate(estimate(0))
    plots._coalesce.stop()
    plots._stage()
    assert drawn(plots.re_points) == 0
    plots.flush()  # the end of a session
    assert drawn(plots.re_points) == 1 and drawn(plots.sot_points) == 1 and drawn(plots.w_mean[1]) == 1
    assert not plots._stager.isActive()
