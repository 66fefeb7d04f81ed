"""The live skill plots: a trial's news is drawn one plot per frame during a session, so the
game view painted by the same thread never waits for all of them (issue 14)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

import pytest

from console.gui.plots import AXIS_WIDTH, FRAMES_PER_PART, STAGE_MS, LivePlots, x_extent, y_extent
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


def test_with_a_frame_clock_one_part_is_drawn_every_second_frame(qtbot):
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.show()
    plots.follow_frames()  # what the session panel does
    plots.add_trial(news(0, 0.4, 0.2))
    plots.add_estimate(estimate(0))
    plots._coalesce.stop()
    plots._stage()
    assert drawn(plots.fme_mean) == 0  # nothing before a frame
    assert not plots._stager.isActive()
    parts = [lambda: drawn(plots.fme_mean), lambda: drawn(plots.w_mean[0]),
             lambda: drawn(plots.re_points), lambda: drawn(plots.sot_points)]
    for n, part in enumerate(parts):
        for _ in range(FRAMES_PER_PART - 1):
            plots.frame()
            assert part() == 0, f"part {n} drawn before its frame"
        plots.frame()
        assert part() == 1, f"part {n} not drawn on its frame"
        assert all(later() == 0 for later in parts[n + 1:]), f"more than one part on frame {n}"
    qtbot.wait(3 * STAGE_MS)  # and no timer of the plots' own draws anything meanwhile
    assert not plots._staged
    np.testing.assert_allclose(plots.re_points.getData()[1], [0.4])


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


def test_closing_with_parts_still_staged_draws_nothing_on_the_deleted_items(qtbot):
    # pyqtgraph's close deletes the plots' items; a part staged before it must not be drawn
    # after it (this raised "Internal C++ object already deleted" at a test's teardown)
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.show()
    plots.add_trial(news(0, 0.1, 0.2))
    plots.add_estimate(estimate(0))
    plots._coalesce.stop()
    plots._stage()
    assert plots._staged and plots._stager.isActive()  # parts still to draw
    plots.close()
    assert not plots._stager.isActive() and not plots._staged
    plots.add_trial(news(1, 0.2, 0.2))  # news after the close are dropped
    assert not plots._coalesce.isActive()
    qtbot.wait(3 * STAGE_MS)  # a stager that still ran would raise in here (pytest-qt reports it)


def test_value_axes_end_on_round_steps():
    # the smallest of 1, 2, 5 x 10^n fitting at most 20 times into the largest magnitude
    assert y_extent(0.7, 0.9) == pytest.approx((0.65, 0.9))  # 0.9 / 0.05 = 18
    assert y_extent(0.05, 1.2) == pytest.approx((0.0, 1.2))  # 1.2 / 0.1 = 12
    assert y_extent(-2.0, -1.0) == pytest.approx((-2.0, -1.0))  # 2 / 0.1 = 20
    assert y_extent(120.0, 480.0) == pytest.approx((100.0, 500.0))  # 480 / 50 < 20 < 480 / 20
    assert y_extent(0.1, 0.1) == pytest.approx((0.09, 0.1))  # one value: one step below it
    assert y_extent(0.0, 0.0) == (-1.0, 1.0)
    assert [x_extent(n) for n in (0, 1, 50, 51, 480)] == [50, 50, 50, 100, 500]


def test_the_axes_change_only_when_the_data_cross_a_step(qtbot):
    """A new axis range lays the axis out and repaints its plot: it must not happen with every
    trial. Trials 0-49 of a slowly falling FME keep one trial axis; trial 50 extends it."""
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.show()
    qtbot.waitExposed(plots)
    ranges = []
    plots.fme_plot.getViewBox().sigRangeChanged.connect(lambda _vb, r: ranges.append(r))
    for k in range(51):
        plots.add_trial(news(k, 0.3, 0.2))
        plots.add_estimate(estimate(k))
        plots.flush()
    x_ends = {round(r[0][1]) for r in ranges}
    assert x_ends == {51, 102}  # 50 and 100, with 2 % padding
    # FME 0.5 - 0.01 k falls through 0.5 .. 0.0 (step 0.05: a new lower end every 5 trials)
    assert len(ranges) <= 1 + 51 // 5 + 2
    lo, hi = plots.fme_plot.getViewBox().viewRange()[1]
    assert lo <= -0.1 and hi >= 0.5  # estimate(50) is -0.1, the band's top 0.5
    # and the left axes keep their width whatever their tick labels (0.5, -0.05, 0.35, ...)
    widths = [p.getAxis("left").width() for p in (plots.fme_plot, plots.w_plot, plots.re_plot, plots.sot_plot)]
    assert widths == [AXIS_WIDTH] * 4


def test_the_decision_plot_gets_its_fixed_ranges_once_painted(qtbot):
    """They are set after the first paint (LivePlots.paintEvent), so that pyqtgraph's one-off
    repaint of the whole widget comes then and not at a session's first trial."""
    plots = LivePlots()
    qtbot.addWidget(plots)
    plots.show()
    qtbot.waitExposed(plots)

    def ranges():
        (x0, x1), (y0, y1) = plots.decision_plot.getViewBox().viewRange()
        return x0 <= 0.4 and x1 >= 4.6 and y0 <= 0.0 and 1.45 <= y1 < 1.6

    qtbot.waitUntil(ranges, timeout=5000)
