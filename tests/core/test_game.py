"""Game rules and metrics: hand-computed cases and the real participant's trials."""
import numpy as np
import pytest

from core.game import (TARGETS, captured, display_position, reach_error, score, straightness,
                       target_index, trajectory_error)


def window(points):
    return np.ascontiguousarray(np.asarray(points, dtype=float))


def test_targets_are_the_papers_four():
    assert TARGETS.tolist() == [[0.5, 4.5], [2.5, 0.5], [2.5, 2.5], [4.5, 4.5]]
    assert target_index((2.5, 0.5)) == 1
    with pytest.raises(ValueError):
        target_index((1.0, 1.0))


def test_capture_needs_fifteen_steady_samples_inside():
    target = TARGETS[3]
    steady = window([[4.4, 4.6]] * 15)
    assert captured(steady, 15, target, 15, 0.0025)
    assert not captured(steady, 14, target, 15, 0.0025)  # only 14 samples so far
    one_out = steady.copy()
    one_out[7] = [4.4, 5.01]  # 0.51 above the centre: outside the square
    assert not captured(one_out, 15, target, 15, 0.0025)
    edge = window([[5.0, 4.0]] * 15)  # on the square's corner: the square is closed
    assert captured(edge, 15, target, 15, 0.0025)


@pytest.mark.parametrize("amp, expected", [(0.049, True), (0.051, False)])
def test_capture_variance_is_the_mean_squared_distance_from_the_centroid(amp, expected):
    # alternating +-amp along x around the centre: mean squared distance = amp^2 (15 samples:
    # 8 at +amp, 7 at -amp, centroid amp/15, so compute it exactly)
    xs = np.array([[4.5 + amp * (-1) ** k, 4.5] for k in range(15)])
    var = ((xs - xs.mean(0)) ** 2).sum(1).mean()
    assert (var < 0.0025) == expected
    assert captured(window(xs), 15, TARGETS[3], 15, 0.0025) == expected


def test_capture_looks_only_at_the_last_fifteen():
    xs = window([[0.0, 0.0]] * 10 + [[0.5, 4.5]] * 15)
    assert captured(xs, 25, TARGETS[0], 15, 0.0025)
    assert not captured(xs, 24, TARGETS[0], 15, 0.0025)


def test_reach_error_at_two_seconds_or_the_end():
    t = np.array([0.0, 1.0, 1.99, 2.0, 2.5])
    xs = np.array([[2.5, 2.5], [1.0, 4.0], [0.6, 4.4], [0.5, 4.0], [0.5, 4.5]])
    assert reach_error(t, xs, (0.5, 4.5)) == pytest.approx(0.5)  # the sample at t = 2.0
    assert reach_error(t[:3], xs[:3], (0.5, 4.5)) == pytest.approx(np.hypot(0.1, 0.1))  # ended sooner
    assert reach_error(t + 10.0, xs, (0.5, 4.5)) == pytest.approx(0.5)  # stamps need not start at 0


def test_straightness_hand_computed():
    path = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, -0.5], [4.0, 0.0]])
    assert straightness(path, (0, 0), (4, 0)) == pytest.approx(1.0 / 4.0)
    diag = np.array([[2.5, 2.5], [3.5, 2.5], [4.5, 4.5]])  # (3.5, 2.5) is 1/sqrt(2) off the diagonal
    assert straightness(diag, (2.5, 2.5), (4.5, 4.5)) == pytest.approx((1 / np.sqrt(2)) / np.sqrt(8))
    with pytest.raises(ValueError):
        straightness(path, (1, 1), (1, 1))


def test_trajectory_error_holds_the_shorter_path_at_its_end():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 1.0]])
    assert trajectory_error(a, b) == pytest.approx(np.sqrt(1.0 + 1.0 + 1.0))  # (0,1),(1,1) diffs
    assert trajectory_error(a, a) == 0.0


def test_score_parts():
    assert score(0.0, 0.0, 1.0) == 100
    assert score(2.0, 0.0, 1.0) == 60  # no accuracy points
    assert score(0.0, 0.5, 1.0) == 85  # straightness 1/(1+1) -> 15 of 30
    assert score(0.0, 0.0, 4.0) == 85  # 2 s late: time 1 - 2/4 -> 15 of 30
    assert score(0.0, 0.0, 10.0) == 70


def test_cursor_is_drawn_at_the_window_edge():
    np.testing.assert_array_equal(display_position(np.array([-1.0, 6.0])), [0.0, 5.0])
    np.testing.assert_array_equal(display_position(np.array([2.0, 3.0])), [2.0, 3.0])


# -- the real participant -------------------------------------------------------------------

def _trials(real):
    for b in range(8):
        for j in range(60):
            yield b, real.data_all[b, j]


def test_real_trials_end_by_our_capture_rule(real_session):
    ends = [captured(np.ascontiguousarray(tr.x.T), tr.x.shape[1], np.asarray(tr.endPt, float), 15, 0.0025)
            for _, tr in _trials(real_session)]
    assert np.mean(ends) >= 0.95  # 475 of 480 on this file: our reading of the rule fits the data


def test_real_sot_and_re_against_an_independent_formula(real_session):
    sots, res = np.zeros((8, 60)), np.zeros((8, 60))
    for b in range(8):
        for j in range(60):
            tr = real_session.data_all[b, j]
            xs = tr.x.T
            a, c = np.asarray(tr.startPt, float), np.asarray(tr.endPt, float)
            # independent: distance via projection onto the line
            u = (c - a) / np.linalg.norm(c - a)
            rel = xs - a
            perp = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
            sots[b, j] = straightness(xs, a, c)
            assert sots[b, j] == pytest.approx(perp.max() / np.linalg.norm(c - a), rel=1e-9)
            k = np.flatnonzero(tr.time <= 2.0).max()
            res[b, j] = reach_error(tr.time, xs, c)
            assert res[b, j] == pytest.approx(np.linalg.norm(xs[k] - c), rel=1e-12)
    # the participant learned: block 8 is straighter and more accurate than block 1
    assert np.median(sots[7]) < np.median(sots[0])
    assert np.median(res[7]) < np.median(res[0])


def test_the_capture_window_is_the_papers_0_15_s_at_any_glove_rate():
    from core.game import CAPTURE_SAMPLES, capture_samples

    assert capture_samples(100.0) == CAPTURE_SAMPLES == 15
    assert [capture_samples(r) for r in (40.0, 120.0, 1000.0, 5.0)] == [6, 18, 150, 2]
