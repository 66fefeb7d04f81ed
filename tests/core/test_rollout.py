"""Whole-trial rollouts in the synergy reduction."""
import numpy as np

from core.game import CAPTURE_VARIANCE, TARGETS
from core.model import W_HAT_0_KAMBOJ, HMLParams
from core.rollout import synergy_trial

P = HMLParams(0.17, 3.17414901, 2.45812435, 1.6, 0.87637697, 0.13695541).as_array()
W = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
D = np.array([15.6, 8.4, 3.1, 1.6])


def _run(seed, w_hat):
    x = np.array([2.5, 2.5])
    buf = np.zeros((3000, 2))
    n, got = synergy_trial(P, W, D, x, w_hat, TARGETS[0].copy(), seed, 3000, buf)
    return n, got, buf[:n].copy(), w_hat, x


def test_rollout_repeats_for_a_seed_and_differs_across_seeds():
    a = _run(11, W.copy())
    b = _run(11, W.copy())
    c = _run(12, W.copy())
    assert a[0] == b[0] and np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])
    assert not np.array_equal(a[2][: min(a[0], c[0])], c[2][: min(a[0], c[0])])


def test_a_skilled_learner_captures_and_the_last_window_meets_the_rule():
    n, got, path, _, _ = _run(5, W.copy())
    assert got and 15 <= n < 600  # under 6 s for a learner who knows the mapping
    last = path[-15:]
    assert np.all(np.abs(last - TARGETS[0]) <= 0.5)
    assert ((last - last.mean(0)) ** 2).sum(1).mean() < CAPTURE_VARIANCE


def test_a_naive_learner_learns_during_the_trial():
    n, got, _, w_hat, _ = _run(3, W_HAT_0_KAMBOJ.copy())
    assert np.linalg.norm(w_hat - W) < np.linalg.norm(W_HAT_0_KAMBOJ - W)
