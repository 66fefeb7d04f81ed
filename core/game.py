"""Rules of the target-capture game, in game units (the window is 5 x 5, origin bottom left).

Decisions where the paper is terse (written down in docs/game.md as well):

- A sample is inside the target when ``|x - c| <= 0.5`` on both axes (the closed square).
- "Variance < 0.0025 units^2 over 15 samples" is the mean squared distance of the last 15
  samples from their centroid (the trace of their population covariance).
- The trial timer starts when the target appears; after ``TIMEOUT_S`` the square turns red and
  the time part of the score decays, but the trial runs on until capture (as in the real data).
- The cursor position is never clamped for the rules; only its drawing is held at the edge.
"""
from __future__ import annotations

import numpy as np
from numba import njit

WINDOW = 5.0  #: window side in game units
TARGETS = np.array([[0.5, 4.5], [2.5, 0.5], [2.5, 2.5], [4.5, 4.5]])  #: square centres
HALF_SQUARE = 0.5  #: half the side of a target square (game units)
CAPTURE_SAMPLES = 15  #: consecutive samples that must be inside and steady (at the DK1's 100 Hz)
CAPTURE_WINDOW_S = 0.15  #: the same window in seconds, for a glove at another rate
CAPTURE_VARIANCE = 0.0025  #: units^2, threshold on the windowed variance
TIMEOUT_S = 2.0  #: seconds until the square turns red; RE is taken at the latest then


def capture_samples(rate_hz: float) -> int:
    """Samples in the capture window for a glove at ``rate_hz`` (Hz): the paper's 15 samples at
    100 Hz are 0.15 s; at least 2, so that a variance exists."""
    return max(2, round(CAPTURE_WINDOW_S * rate_hz))


@njit(cache=True, nogil=True)
def captured(xs, end, target, n_samples, var_max):
    """Whether the samples ``xs[end - n_samples:end]`` (rows of 2) capture ``target``.

    True when there are ``n_samples`` of them, all inside the target square and with mean
    squared distance from their centroid below ``var_max``.
    """
    if end < n_samples:
        return False
    m0 = 0.0
    m1 = 0.0
    for k in range(end - n_samples, end):
        if abs(xs[k, 0] - target[0]) > HALF_SQUARE or abs(xs[k, 1] - target[1]) > HALF_SQUARE:
            return False
        m0 += xs[k, 0]
        m1 += xs[k, 1]
    m0 /= n_samples
    m1 /= n_samples
    v = 0.0
    for k in range(end - n_samples, end):
        v += (xs[k, 0] - m0) ** 2 + (xs[k, 1] - m1) ** 2
    return v / n_samples < var_max


def display_position(x: np.ndarray) -> np.ndarray:
    """Where the cursor is drawn: its position held inside the window edges."""
    return np.clip(x, 0.0, WINDOW)


def target_index(point) -> int:
    """Index in :data:`TARGETS` of the target centred at ``point`` (raises ValueError)."""
    d = np.abs(TARGETS - np.asarray(point, dtype=float)).max(axis=1)
    k = int(np.argmin(d))
    if d[k] > 1e-6:
        raise ValueError(f"{point} is not one of the target centres {TARGETS.tolist()}")
    return k


def reach_error(t: np.ndarray, xs: np.ndarray, target, timeout: float = TIMEOUT_S) -> float:
    """RE: distance (game units) from the cursor to the target centre at the end of the
    movement or ``timeout`` seconds after it starts, whichever is sooner.

    ``t`` is seconds from the trial start (the movement start), ``xs`` is (T, 2). The sample
    used is the last one with ``t <= timeout``; stamps need not be uniform.
    """
    t = np.asarray(t, dtype=float)
    xs = np.asarray(xs, dtype=float)
    if len(t) == 0:
        raise ValueError("reach_error needs at least one sample")
    k = int(np.searchsorted(t - t[0], timeout, side="right")) - 1
    k = max(k, 0)
    return float(np.hypot(*(xs[k] - np.asarray(target, dtype=float))))


def straightness(xs: np.ndarray, start, target) -> float:
    """SoT: largest perpendicular distance of the path from the start-to-target line,
    divided by that line's length (dimensionless; 0 for a straight path)."""
    start = np.asarray(start, dtype=float)
    line = np.asarray(target, dtype=float) - start
    length = float(np.hypot(*line))
    if length == 0.0:
        raise ValueError("straightness is undefined when start and target coincide")
    rel = np.asarray(xs, dtype=float) - start
    perp = np.abs(rel[:, 0] * line[1] - rel[:, 1] * line[0]) / length
    return float(perp.max() / length)


def trajectory_error(xs_a: np.ndarray, xs_b: np.ndarray) -> float:
    """TE: Frobenius norm of the difference of two cursor paths sampled at the same rate.

    The shorter path is held at its last sample (the cursor rests after capture) so that
    paths of different lengths compare sample by sample.
    """
    a = np.asarray(xs_a, dtype=float)
    b = np.asarray(xs_b, dtype=float)
    n = max(len(a), len(b))
    a = np.vstack([a, np.repeat(a[-1:], n - len(a), axis=0)])
    b = np.vstack([b, np.repeat(b[-1:], n - len(b), axis=0)])
    return float(np.linalg.norm(a - b))


def score(re: float, sot: float, duration: float, timeout: float = TIMEOUT_S) -> int:
    """Score 0..100 shown after a trial: 40 for accuracy, 30 for straightness, 30 for time.

    accuracy = max(0, 1 - RE / 2) (a 2-unit miss scores nothing); straightness = 1 / (1 + 2 SoT);
    time = 1 up to the timeout, then the time penalty takes 1/4 per extra second.
    """
    acc = max(0.0, 1.0 - re / 2.0)
    straight = 1.0 / (1.0 + 2.0 * sot)
    late = max(0.0, duration - timeout)
    timely = max(0.0, 1.0 - late / 4.0)
    return int(round(40 * acc + 30 * straight + 30 * timely))
