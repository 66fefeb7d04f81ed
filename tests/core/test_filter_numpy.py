"""The particle filter's numba kernel against a plain NumPy implementation (the oracle), on the
same noise draws (:func:`core.filter.kernels.sample_noise`). The oracle is also the NumPy
baseline of benchmarks/bench_filter.py."""
from __future__ import annotations

import numba
import numpy as np
import pytest

from core.filter.kernels import (BLOCK, filter_trial, filter_trial_parallel, parallel_kernels_safe,
                                 sample_noise)
from core.model import HMLParams, synergy_step


def numpy_filter_trial(p, W, D, sigma_rad, z_obs, x_obs, steps, target, w_hat, logw, seed,
                       trial_drift, resample_below, rough_h, rough_floor, reseed_std, fallback_mean):
    """The marginalised particle filter of one trial, vectorised over particles with NumPy: the
    (z_j, s_j, d_j) covariance of each synergy a 3 x 3 matrix, predicted as F P F^T + Q and
    updated as (I - K H) P; W_hat learns from d d^T + diag(P_dd).
    Returns the new (w_hat, logw, s, d, z) and (n_resampled, n_recovered, n_missing)."""
    gamma, eta, mu, k_p, sigma_u, sigma_q, a, dt = p
    w_hat = np.array(w_hat, dtype=float)
    logw = np.array(logw, dtype=float)
    n = len(logw)
    sq_d = np.sqrt(D)
    var_obs = sigma_rad ** 2 * D
    q_s = sigma_u ** 2 * dt * D

    def weights_of(lw):
        w = np.where(np.isnan(lw), 0.0, np.exp(lw - np.max(lw)))
        return w / w.sum()

    def w_stats(wts):
        ok = (wts > 0) & np.all(np.isfinite(w_hat.reshape(n, 8)), axis=1)
        if not ok.any():
            return None, None
        ww = wts[ok] / wts[ok].sum()
        flat = w_hat.reshape(n, 8)[ok]
        mean = ww @ flat
        return mean, np.sqrt(ww @ (flat - mean) ** 2)

    mean0, _ = w_stats(weights_of(logw))
    with np.errstate(over="ignore", invalid="ignore"):
        decay = 1.0 - dt * eta * (mu + D * (mean0[:4] ** 2 + mean0[4:] ** 2))
    decay = np.clip(np.nan_to_num(decay, nan=0.0), 0.0, 1.0)
    s = np.zeros((n, 4))
    d = np.zeros((n, 4))
    z = np.zeros((n, 4))
    P = np.zeros((4, 3, 3))
    P[:, 0, 0] = var_obs
    F = np.zeros((4, 3, 3))
    F[:, 0, 0], F[:, 0, 1], F[:, 1, 1], F[:, 2, 1], F[:, 2, 2] = 1.0, dt, decay, dt, 1.0 - a * dt
    Q = np.zeros((4, 3, 3))
    Q[:, 1, 1] = q_s
    n_res = n_rec = n_miss = 0
    just_reseeded = False
    for k in range(len(z_obs)):
        drift, process, _, _, _ = sample_noise(seed, k, n, steps[k], False, False)
        if k == 0:
            z[:] = z_obs[0]
            w_hat += trial_drift * drift.reshape(n, 2, 4)
        x_in = x_obs[max(k - 1, 0)]
        for st in range(steps[k]):
            nu_q = sq_d * process[st]
            z = z + dt * s
            e = target - x_in
            g = np.einsum("nri,ni->nr", w_hat, s) - k_p * e
            wd = np.einsum("nri,ni->nr", w_hat - W, d)
            ds = -eta * (D * np.einsum("nri,nr->ni", w_hat, g) + mu * s)
            d_old = d
            d = d + dt * (-a * d + s) + sigma_q * np.sqrt(dt) * nu_q
            s = s + dt * ds
            w_hat = (w_hat - dt * gamma * wd[:, :, None] * d_old[:, None, :]
                     - dt * gamma * (w_hat - W) * P[:, 2, 2])
            P = F @ P @ F.transpose(0, 2, 1) + Q
        if k == 0:
            continue
        if not np.all(np.isfinite(z_obs[k])):
            n_miss += 1
            continue
        S = P[:, 0, 0] + var_obs
        r = z_obs[k] - z
        with np.errstate(invalid="ignore", over="ignore"):
            ll = logw - 0.5 * np.sum(r * r / S, axis=1)
        best = np.nanmax(np.append(ll, -np.inf))
        if not np.isfinite(best):
            n_rec += 1
            reseed = sample_noise(seed, k, n, steps[k], True, False)[2]
            mean, _ = w_stats(weights_of(logw))
            if mean is None or just_reseeded:
                mean = fallback_mean
            w_hat = (mean + reseed_std * reseed).reshape(n, 2, 4)
            z = np.where(np.isfinite(z) & (not just_reseeded), z, z_obs[k])
            s = np.where(np.isfinite(s) & (not just_reseeded), s, 0.0)
            d = np.where(np.isfinite(d) & (not just_reseeded), d, 0.0)
            just_reseeded = True
            logw = np.zeros(n)
            continue
        just_reseeded = False
        logw = ll - best
        K = P[:, :, 0] / S[:, None]  # (4, 3): the gains of z, s, d
        z = z + K[:, 0] * r
        s = s + K[:, 1] * r
        d = d + K[:, 2] * r
        P = P - K[:, :, None] * P[:, None, 0, :]
        wts = weights_of(logw)
        if 1.0 / np.sum(wts ** 2) < resample_below:
            n_res += 1
            _, _, _, u, rough = sample_noise(seed, k, n, steps[k], False, True)
            _, std = w_stats(wts)
            idx = np.minimum(np.searchsorted(np.cumsum(wts), (u + np.arange(n)) / n, side="left"), n - 1)
            w_hat = (w_hat.reshape(n, 8)[idx] + rough_h * np.maximum(std, rough_floor) * rough).reshape(n, 2, 4)
            s, d, z = s[idx], d[idx], z[idx]
            logw = np.zeros(n)
    return (w_hat, logw, s, d, z), (n_res, n_rec, n_miss)


def synthetic_trial(seed=0, T=300, gaps=True):
    """A trial of the synergy model itself with glove-like observation noise."""
    rng = np.random.default_rng(seed)
    p = HMLParams(0.12, 3.17, 2.46, 1.31, 0.88, 0.14).as_array()
    W = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    D = np.array([15.6, 8.4, 3.1, 1.6])
    w_true = np.array([[0.05, 0.6, 0.1, 0.0], [-0.1, 0.05, 0.5, 0.02]])
    target = np.array([0.5, 4.5])
    x, z, s, d = np.array([2.5, 2.5]), np.zeros(4), np.zeros(4), np.zeros(4)
    zs, xs = [], []
    for _ in range(T):
        x_prev = x.copy()
        z = z + 0.01 * s
        synergy_step(p, W, D, x_prev, w_true, d, s, target, np.sqrt(D) * rng.standard_normal(4),
                     np.sqrt(D) * rng.standard_normal(4))
        x = W @ z + 2.5
        zs.append(z.copy())
        xs.append(x.copy())
    z_obs = np.array(zs) + 0.003 * np.sqrt(D) * rng.standard_normal((T, 4))
    steps = np.ones(T, dtype=np.int64)
    if gaps:
        steps[50] = 0
        steps[120] = 3
    return p, W, D, z_obs, np.array(xs), steps, target, w_true


def run_both(n=64, resample_frac=0.9, z_obs=None, prior_std=0.05, seed=11):
    p, W, D, zo, xs, steps, target, _ = synthetic_trial()
    if z_obs is not None:
        zo = z_obs
    rng = np.random.default_rng(1)
    w0 = np.array([[0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.4, 0.0]]) + prior_std * rng.standard_normal((n, 2, 4))
    lw0 = np.zeros(n)
    args = (0.003, zo, xs, steps, target)
    tune = (0.003, resample_frac * n, 0.2, 1e-3, 0.05, np.zeros(8))
    ref, ref_stats = numpy_filter_trial(p, W, D, *args, w0, lw0, seed, *tune)
    w, lw = w0.copy(), lw0.copy()
    s, d, z = np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 4))
    stats = filter_trial(p, W, D, *args, w, lw, s, d, z, np.uint64(seed), *tune)
    return (w, lw, s, d, z), stats, ref, ref_stats


def test_kernel_matches_numpy_oracle_with_resampling_and_gaps():
    got, stats, ref, ref_stats = run_both()
    assert stats[0] > 5, "the test must exercise resampling"
    assert stats[:3] == ref_stats
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_kernel_matches_oracle_without_resampling():
    got, stats, ref, ref_stats = run_both(resample_frac=0.0)
    assert stats[0] == 0 and ref_stats[0] == 0
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_degenerate_cloud_is_reseeded_like_the_oracle():
    """An impossible observation (every weight zero) re-seeds the cloud once and is not used."""
    p, W, D, zo, *_ = synthetic_trial()
    zo = zo.copy()
    zo[200] = 1e200  # every likelihood underflows to zero
    zo[100] = np.nan  # a dropout: skipped, not a degeneracy
    got, stats, ref, ref_stats = run_both(z_obs=zo)
    assert stats[1] == 1 and stats[2] == 1
    assert stats[:3] == ref_stats
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(got[0]))


@pytest.mark.parametrize("seed", [3, 4])
def test_oracle_is_not_trivially_equal(seed):
    """Different seeds give different clouds (the comparison above is not vacuous)."""
    a = run_both(seed=seed)[0][0]
    b = run_both(seed=seed + 10)[0][0]
    assert np.max(np.abs(a - b)) > 1e-6


def test_kernel_matches_oracle_over_several_blocks():
    """Three noise blocks, the last one partial, with resampling."""
    n = 2 * BLOCK + 88
    got, stats, ref, ref_stats = run_both(n=n)
    assert stats[0] > 5 and stats[:3] == ref_stats
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_parallel_kernel_gives_the_same_bits_on_one_thread_and_on_two():
    if not parallel_kernels_safe():
        pytest.skip("LOUD SKIP: numba has no thread-safe threading layer here (tbb or omp); "
                    "the filter runs its serial kernel")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("LOUD SKIP: numba sees one CPU here; two threads cannot be compared with one")
    p, W, D, zo, xs, steps, target, _ = synthetic_trial()
    zo = zo.copy()
    zo[200] = 1e200  # a degenerate cloud is re-seeded as well
    n = 3 * BLOCK + 5
    rng = np.random.default_rng(4)
    w0 = np.array([[0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.4, 0.0]]) + 0.05 * rng.standard_normal((n, 2, 4))
    tune = (0.003, 0.9 * n, 0.2, 1e-3, 0.05, np.zeros(8))

    def run(kernel, threads):
        numba.set_num_threads(threads)
        cloud = [w0.copy(), np.zeros(n), np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 4))]
        stats = kernel(p, W, D, 0.003, zo, xs, steps, target, *cloud, np.uint64(5), *tune)
        return cloud, stats

    before = numba.get_num_threads()
    try:
        serial, serial_stats = run(filter_trial, 1)
        for threads in (1, 2):
            cloud, stats = run(filter_trial_parallel, threads)
            assert stats == serial_stats and stats[0] > 5 and stats[1] == 1
            for a, b in zip(cloud, serial):
                np.testing.assert_array_equal(a, b)
    finally:
        numba.set_num_threads(before)
