"""The SNMPC tree-search kernels against independent NumPy computations."""
import threading

import numpy as np
import pytest

from core.game import TARGETS, reach_error, straightness
from core.model import HMLParams
from core.planning import (propagate, q_values, re_index, sequences, softmin, stage_cost,
                           trial_metrics, tree_costs)
from core.rollout import synergy_trial

P = HMLParams(0.12, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541).as_array()
W = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
D = np.array([15.6, 8.4, 3.1, 1.6])
W_HAT = np.array([[0.05, 0.6, 0.1, 0.0], [0.0, 0.1, 0.5, 0.05]])  # a partly trained learner
MAX_STEPS = 800


@pytest.mark.parametrize("n", [40, 201, 350])
def test_trial_metrics_match_the_game_rules(n):
    rng = np.random.default_rng(n)
    xs = np.cumsum(rng.normal(0, 0.05, (n, 2)), axis=0) + TARGETS[1]
    start, target = TARGETS[1], TARGETS[3]
    re, sot = trial_metrics(xs, n, start, target, re_index(0.01))
    t = np.arange(n) * 0.01
    assert re == pytest.approx(reach_error(t, xs, target), rel=1e-12)
    assert sot == pytest.approx(straightness(xs, start, target), rel=1e-12)


def test_sequences_enumerate_every_admissible_path_once():
    seqs = sequences(2, 3)
    assert seqs.shape == (27, 3) and len({tuple(s) for s in seqs}) == 27
    prev = np.full(27, 2)
    for d in range(3):
        assert np.all(seqs[:, d] != prev)  # never the target it starts from
        prev = seqs[:, d]
    # the first digit groups the sequences by first target, in admissible order
    assert [tuple(np.unique(seqs[9 * i:9 * (i + 1), 0])) for i in range(3)] == [(0,), (1,), (3,)]


def brute_force_costs(x0, w0, current, horizon, seeds, betas, g):
    """Each sequence rolled on its own from scratch; RE and SoT from core.game (NumPy)."""
    seqs = sequences(current, horizon)
    out = np.empty((len(x0), len(seqs)))
    buf = np.empty((MAX_STEPS, 2))
    for m in range(len(x0)):
        for s, seq in enumerate(seqs):
            x, w = x0[m].copy(), w0[m].copy()
            start, total = current, 0.0
            for d, target in enumerate(seq):
                n, _ = synergy_trial(P, W, D, x, w, TARGETS[target], seeds[m, d], MAX_STEPS, buf)
                t = np.arange(n) * 0.01
                re = reach_error(t, buf[:n], TARGETS[target])
                sot = straightness(buf[:n], TARGETS[start], TARGETS[target])
                skill = np.linalg.norm((w - W) * np.sqrt(g), 2)
                stage = betas[0] * skill + betas[1] * re + betas[2] * sot
                total += (betas[3] if d == horizon - 1 else 1.0) * stage
                start = target
            out[m, s] = total
    return out


def test_tree_costs_equal_a_brute_force_evaluation_of_every_sequence():
    M, horizon, current = 3, 2, 1
    x0 = np.tile(TARGETS[current], (M, 1)) + np.array([[0.0, 0.0], [0.1, -0.1], [-0.2, 0.05]])
    w0 = np.stack([W_HAT, W_HAT * 0.9, W_HAT + 0.02])
    seeds = np.arange(M * horizon).reshape(M, horizon) + 100
    betas = np.array([2.0, 0.5, 3.0, 1.7])
    g = D / 20.0
    out = np.empty((M, 9))
    tree_costs(P, W, D, g, x0, w0, current, horizon, seeds, MAX_STEPS, betas, re_index(0.01), out)
    np.testing.assert_allclose(out, brute_force_costs(x0, w0, current, horizon, seeds, betas, g),
                               rtol=1e-12)


def test_stage_cost_is_the_weighted_sum_of_its_terms():
    betas = np.array([3.0, 0.5, 10.0, 1.0])
    expected = 3.0 * np.linalg.norm(W_HAT - W, 2) + 0.5 * 0.8 + 10.0 * 0.05
    assert stage_cost(W_HAT, W, np.ones(4), 0.8, 0.05, betas) == pytest.approx(expected, rel=1e-12)


def test_propagate_is_one_synergy_trial_per_target_and_sample():
    x = np.tile(TARGETS[2], (2, 1))
    w = np.stack([W_HAT, W_HAT])
    seeds = np.array([[5, 6], [7, 8]])
    propagate(P, W, D, x, w, np.array([0, 3]), seeds, MAX_STEPS)
    buf = np.empty((MAX_STEPS, 2))
    for m in range(2):
        xr, wr = TARGETS[2].copy(), W_HAT.copy()
        for t, target in enumerate((0, 3)):
            synergy_trial(P, W, D, xr, wr, TARGETS[target], seeds[m, t], MAX_STEPS, buf)
        np.testing.assert_array_equal(x[m], xr)
        np.testing.assert_array_equal(w[m], wr)


def test_q_values_take_the_best_continuation_of_the_sample_mean():
    costs = np.array([[1.0, 5.0, 3.0, 2.0, 2.0, 9.0, 0.5, 7.0, 7.0],
                      [3.0, 1.0, 3.0, 4.0, 2.0, 1.0, 4.5, 7.0, 5.0]])
    # means: [2, 3, 3 | 3, 2, 5 | 2.5, 7, 6] -> min per first target
    np.testing.assert_allclose(q_values(costs), [2.0, 2.0, 2.5])


def test_softmin_probabilities_by_hand():
    q = np.array([1.0, 1.2, 1.4])
    z = np.exp(-np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(softmin(q, 0.2), z / z.sum(), rtol=1e-12)
    np.testing.assert_allclose(softmin(q, 0.0), [1, 0, 0])
    np.testing.assert_allclose(softmin(np.array([2.0, 1.0, 1.0]), 0.0), [0, 0.5, 0.5])
    np.testing.assert_allclose(softmin(np.array([np.nan, 1.0, 1.0 + 0.2 * np.log(3)]), 0.2), [0, 0.75, 0.25])
    np.testing.assert_allclose(softmin(np.array([np.nan, np.inf, np.nan]), 0.2), [1 / 3] * 3)
    assert softmin(q, 1e6) == pytest.approx([1 / 3] * 3, rel=1e-5)  # large tau: uniform


def test_tree_search_repeats_for_seeds_in_parallel_threads():
    M, horizon = 4, 3
    x0 = np.tile(TARGETS[0], (M, 1))
    w0 = np.tile(W_HAT, (M, 1, 1))
    seeds = np.arange(M * horizon).reshape(M, horizon)
    betas = np.array([100.0, 0.0, 0.0, 1.0])
    outs = [np.empty((M, 27)) for _ in range(3)]

    def job(out):
        tree_costs(P, W, D, np.ones(4), x0, w0, 0, horizon, seeds, MAX_STEPS, betas, 200, out)

    threads = [threading.Thread(target=job, args=(o,)) for o in outs[:2]]
    for t in threads:
        t.start()
    job(outs[2])
    for t in threads:
        t.join()
    np.testing.assert_array_equal(outs[0], outs[2])
    np.testing.assert_array_equal(outs[1], outs[2])


def test_sharing_seeds_across_siblings_is_no_variance_reduction():
    """What the module docstring claims about seeding: over repeated seed draws, the spread of
    Q(first) - Q(second) with seeds shared by the branches is not below the spread with
    independent seeds for each branch (both estimate the same values)."""
    M, horizon, current = 6, 1, 2
    x0 = np.tile(TARGETS[current], (M, 1))
    w0 = np.tile(W_HAT, (M, 1, 1))
    betas = np.array([100.0, 0.0, 0.0, 1.0])

    def q(seeds):
        out = np.empty((M, 3))
        tree_costs(P, W, D, np.ones(4), x0, w0, current, horizon, seeds, MAX_STEPS, betas, 200, out)
        return q_values(out)

    rng = np.random.default_rng(0)
    shared, independent = [], []
    for _ in range(60):
        a = q(rng.integers(0, 2**31 - 1, size=(M, 1)))
        shared.append(a[0] - a[1])
        independent.append(q(rng.integers(0, 2**31 - 1, size=(M, 1)))[0]
                           - q(rng.integers(0, 2**31 - 1, size=(M, 1)))[1])
    assert np.std(shared) > 0.7 * np.std(independent)
    assert abs(np.mean(shared) - np.mean(independent)) < 3 * np.std(independent) / np.sqrt(60)
