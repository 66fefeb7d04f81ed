"""numba kernels of the particle filter (``cache=True, nogil=True``; no fastmath).

The filter is marginalised (Rao-Blackwellised): particle i samples the learner's estimate
``w_hat[i]`` (2 x 4) and the perceptual noise of the synergy velocity filter d; given them the
synergy position ``z = Phi q`` (4, rad), command ``s = Phi u`` (4, rad/s) and velocity filter
``d`` (4, rad/s; ``d' = -a d + s`` plus that noise) are linear-Gaussian, and a Kalman filter per
particle carries their means ``z[i]``, ``s[i]``, ``d[i]`` (see :func:`filter_trial`). W_hat
learns from ``E[d d^T] = d d^T + diag(P_dd)``: an observation corrects the past s that d
filters, so d is corrected with them (built from the filtered s alone, d came out too small
and the model learned too slowly; docs/estimation.md).
The cursor is an input, not a state: every particle's command law sees the cursor shown to
the participant.

Observation: ``z_obs = Phi q_glove`` with independent glove noise of SD ``sigma_rad`` per joint,
so ``z_obs ~ N(z, sigma_rad^2 diag(D))`` (the rows of Phi are orthogonal).

Randomness: particles are taken in blocks of :data:`BLOCK` (the last one may be shorter); the
draws of block b at sample k of a trial come from :mod:`core.random` seeded with
``sample_seed(sample_seed(seed, k), b)``, in this fixed order: at sample 0 the trial's drift of
its particles' W_hat (n_b x 8), then per model step the perceptual noise of their d (n_b x 4).
The draws that concern the whole cloud come from the sample's own stream, seeded with
:func:`sample_seed` ``(seed, k)``: the re-seed draws when the cloud degenerated (N x 8), or the
resampling uniform and the roughening draws (N x 8) when resampling. :func:`sample_noise`
returns exactly these draws, so the NumPy oracle in the tests runs on the same noise. Blocks,
not threads, own the streams, and sums over particles are added per block, then over blocks in
block order: a trial repeats bit for bit for a seed on one thread or many
(:data:`filter_trial_parallel`).
"""
from __future__ import annotations

import math
import threading

import numba
import numpy as np
from numba import njit, prange

from core.random import fill_normal, normal, normal_v, seed_state, seeded, uniform
from core.model import A, DT, ETA, GAMMA, K_P, MU, SIGMA_Q, SIGMA_U

#: Particles per noise stream and per partial sum (module docstring): a block is the unit of
#: work of one thread; 256 particles take about 25 us per model step, far above the cost of
#: handing a block to a thread.
BLOCK = 256


@njit(cache=True, nogil=True)
def sample_seed(seed, k):
    """64-bit seed of the generator of sample ``k`` of a trial with seed ``seed``."""
    h = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(k + 1) * np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(31)
    h *= np.uint64(0x94D049BB133111EB)
    return h ^ (h >> np.uint64(29))


@njit(cache=True, nogil=True, inline="always")
def block_count(n):
    """Number of blocks of :data:`BLOCK` particles in a cloud of ``n`` (the last may be shorter)."""
    return (n + BLOCK - 1) // BLOCK


@njit(cache=True, nogil=True, inline="always")
def block_bounds(b, n):
    """First and one-past-last particle of block ``b`` of ``n`` particles, as unsigned
    integers: numba checks every signed array index for a negative value to wrap around, which
    LLVM cannot prove away for a loop that starts at ``b * BLOCK`` (about 8 % of the filter's
    time); an unsigned index has no such check."""
    lo = np.uint64(b) * np.uint64(BLOCK)
    return lo, min(np.uint64(n), lo + np.uint64(BLOCK))


@njit(cache=True, nogil=True)
def sample_noise(seed, k, n, n_steps, degenerate, resample):
    """The draws :func:`filter_trial` makes at sample ``k`` (see the module docstring).

    Returns ``(drift (n x 8), process (n_steps x n x 4), reseed (n x 8), u, rough (n x 8))``;
    ``drift`` is drawn only at k = 0, ``reseed`` only when ``degenerate``, ``u`` and ``rough``
    only when ``resample`` (otherwise zeros / NaN).
    """
    sample = sample_seed(seed, k)
    state = np.empty(4, dtype=np.uint64)
    drift = np.zeros((n, 8))
    process = np.empty((n_steps, n, 4))
    for b in range(block_count(n)):
        seed_state(sample_seed(sample, b), state)
        lo, hi = block_bounds(b, n)
        if k == 0:
            fill_normal(state, drift[lo:hi])
        for t in range(n_steps):
            fill_normal(state, process[t, lo:hi])
    seed_state(sample, state)
    reseed = np.zeros((n, 8))
    if degenerate:
        fill_normal(state, reseed)
    u = np.nan
    rough = np.zeros((n, 8))
    if resample:
        u = uniform(state)
        fill_normal(state, rough)
    return drift, process, reseed, u, rough


@njit(cache=True, nogil=True)
def ess_of(logw):
    """Effective sample size (sum w)^2 / sum w^2 of log weights; 0 if none is finite."""
    m = -np.inf
    for i in range(logw.shape[0]):
        if logw[i] > m:
            m = logw[i]
    if not np.isfinite(m):
        return 0.0
    s1 = 0.0
    s2 = 0.0
    for i in range(logw.shape[0]):
        w = np.exp(logw[i] - m)
        s1 += w
        s2 += w * w
    return s1 * s1 / s2


@njit(cache=True, nogil=True)
def normalized_weights(logw, out):
    """Normalised weights (sum 1) of log weights into ``out``; NaN log weights count as 0."""
    m = -np.inf
    for i in range(logw.shape[0]):
        if logw[i] > m:
            m = logw[i]
    total = 0.0
    for i in range(logw.shape[0]):
        w = np.exp(logw[i] - m) if logw[i] == logw[i] else 0.0
        out[i] = w
        total += w
    for i in range(logw.shape[0]):
        out[i] /= total


@njit(cache=True, nogil=True)
def systematic_indices(weights, u, out):
    """Systematic resampling: ``out[j]`` = ancestor of new particle j for offsets (u + j) / N.

    ``weights`` sum to 1 up to round-off; an index that would run past the end because the
    cumulative sum stops short of 1 is clamped to the last particle.
    """
    n = weights.shape[0]
    c = weights[0]
    i = 0
    for j in range(n):
        pos = (u + j) / n
        while pos > c and i < n - 1:
            i += 1
            c += weights[i]
        out[j] = i


@njit(cache=True, nogil=True)
def counted(w_hat, wi, i):
    """Whether particle ``i`` (weight ``wi``) enters the statistics: positive weight, finite W_hat."""
    if not (wi > 0.0):
        return False
    for a in range(8):
        if not np.isfinite(w_hat[i, a // 4, a % 4]):
            return False
    return True


@njit(cache=True, nogil=True)
def weighted_w_stats(w_hat, weights, mean, std):
    """Weighted mean and SD of each of the 8 W_hat entries over finite particles.
    Returns False when no particle with positive weight is finite."""
    n = w_hat.shape[0]
    total = 0.0
    for a in range(8):
        mean[a] = 0.0
        std[a] = 0.0
    for i in range(n):
        wi = weights[i]
        if not counted(w_hat, wi, i):
            continue
        total += wi
        for a in range(8):
            mean[a] += wi * w_hat[i, a // 4, a % 4]
    if not (total > 0.0):
        return False
    for a in range(8):
        mean[a] /= total
    for i in range(n):
        wi = weights[i]
        if not counted(w_hat, wi, i):
            continue
        for a in range(8):
            dv = w_hat[i, a // 4, a % 4] - mean[a]
            std[a] += wi * dv * dv
    for a in range(8):
        std[a] = np.sqrt(std[a] / total)
    return True


@njit(cache=True, nogil=True)
def resample_cloud(w_hat, s, d, z, logw, weights, idx, w_new, s_new, d_new, z_new, mean, std,
              state, rough_h, rough_floor):
    """Systematic resampling of the whole cloud, then roughening of W_hat (in place)."""
    n = w_hat.shape[0]
    normalized_weights(logw, weights)
    weighted_w_stats(w_hat, weights, mean, std)
    systematic_indices(weights, uniform(state), idx)
    for jn in range(n):
        a_i = idx[jn]
        for r in range(2):
            for c in range(4):
                w_new[jn, r, c] = w_hat[a_i, r, c]
        for j in range(4):
            s_new[jn, j] = s[a_i, j]
            d_new[jn, j] = d[a_i, j]
            z_new[jn, j] = z[a_i, j]
    for jn in range(n):
        for a in range(8):
            sd_a = max(std[a], rough_floor)
            w_hat[jn, a // 4, a % 4] = w_new[jn, a // 4, a % 4] + rough_h * sd_a * normal(state)
        for j in range(4):
            s[jn, j] = s_new[jn, j]
            d[jn, j] = d_new[jn, j]
            z[jn, j] = z_new[jn, j]
        logw[jn] = 0.0


@njit(cache=True, nogil=True)
def _reseed(w_hat, s, d, z, logw, y, weights, mean, std, fallback_mean, reseed_std, state,
            use_fallback):
    """Re-seed a degenerate cloud around the last estimate (see :func:`filter_trial`), or
    around ``fallback_mean`` when ``use_fallback`` or that estimate is not finite; non-finite z
    are placed at the observation ``y``, non-finite s and d at 0 (all of them with
    ``use_fallback``: a full restart of the trial's state)."""
    n = w_hat.shape[0]
    normalized_weights(logw, weights)
    if use_fallback or not weighted_w_stats(w_hat, weights, mean, std):
        for a in range(8):
            mean[a] = fallback_mean[a]
    for i in range(n):
        for a in range(8):
            w_hat[i, a // 4, a % 4] = mean[a] + reseed_std * normal(state)
        for j in range(4):
            if use_fallback or not np.isfinite(z[i, j]):
                z[i, j] = y[j]
            if use_fallback or not np.isfinite(s[i, j]):
                s[i, j] = 0.0
            if use_fallback or not np.isfinite(d[i, j]):
                d[i, j] = 0.0
        logw[i] = 0.0


@njit(cache=True, nogil=True)
def _finite4(y):
    return np.isfinite(y[0]) and np.isfinite(y[1]) and np.isfinite(y[2]) and np.isfinite(y[3])


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  #: ln 2 in two parts (Cody & Waite): k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_EXP_MIN = -708.0  #: below this, exp(x) < 3.3e-308 counts as 0 (the subnormal range is left out)
_E0, _E1, _E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12, _E13 = (
    1.0 / math.factorial(j) for j in range(14))  # Taylor coefficients of e^r, |r| <= ln 2 / 2


@njit(cache=True, nogil=True)
def _reweigh_block(lo, hi, ll, best, logw, w, bits, scale):
    """The new log weights ``logw = ll - best`` of particles ``lo`` to ``hi``, their weights
    ``w = exp(logw)`` and the block's sums of w and w^2 (the ESS's), returned as a pair.

    The exponential is written out so that the compiler can vectorise it, which libm's
    ``exp`` (a call per particle) prevents: x = k ln 2 + r with |r| <= ln 2 / 2, e^r by its
    Taylor series to r^13 (truncation below 1e-17), 2^k from its IEEE bits (``bits``, viewed as
    float64 in ``scale``). Within 1 ulp of ``np.exp`` over [-708, 0] (a test checks), 2.2
    against 5.5 ns a particle; below -708, and for NaN, the weight is 0 (as in
    :func:`normalized_weights`). This was a fifth of the filter's time."""
    for i in range(lo, hi):
        lw = ll[i] - best
        logw[i] = lw
        x = max(lw, _EXP_MIN)
        kf = np.floor(x * _LOG2E + 0.5)
        r = (x - kf * _LN2_HI) - kf * _LN2_LO
        p = ((((((((((((_E13 * r + _E12) * r + _E11) * r + _E10) * r + _E9) * r + _E8) * r + _E7) * r
                    + _E6) * r + _E5) * r + _E4) * r + _E3) * r + _E2) * r + _E1) * r + _E0
        w[i] = p
        bits[i] = (np.int64(kf) + 1023) << 52
    s1 = 0.0
    s2 = 0.0
    for i in range(lo, hi):
        wi = w[i] * scale[i] if logw[i] >= _EXP_MIN else 0.0
        w[i] = wi
        s1 += wi
        s2 += wi * wi
    return s1, s2


#: The entries of one synergy's Kalman covariance of ``(z, s, d)`` in the last axis of the
#: filters' covariance arrays: zz, zs, zd, ss, sd, dd.
ZZ, ZS, ZD, SS, SD, DD = range(6)


@njit(cache=True, nogil=True)
def predict_cov(c, dt, dec, b, q_s, q_d):
    """One model step of a synergy's covariance ``c`` (6, :data:`ZZ` ...), in place:
    ``P <- F P F^T + diag(0, q_s, q_d)`` with ``F = [[1, dt, 0], [0, dec, 0], [0, dt, b]]``
    (z' = z + dt s, s' = dec s + noise, d' = b d + dt s + noise; ``b = 1 - a dt``)."""
    zz, zs, zd, ss, sd, dd = c[ZZ], c[ZS], c[ZD], c[SS], c[SD], c[DD]
    c[ZZ] = zz + 2.0 * dt * zs + dt * dt * ss
    c[ZS] = dec * (zs + dt * ss)
    c[ZD] = dt * (zs + dt * ss) + b * (zd + dt * sd)
    c[SS] = dec * dec * ss + q_s
    c[SD] = dec * (dt * ss + b * sd)
    c[DD] = dt * dt * ss + 2.0 * dt * b * sd + b * b * dd + q_d


@njit(cache=True, nogil=True)
def downdate_cov(c, g_z, g_s, g_d):
    """A synergy's covariance ``c`` (6, :data:`ZZ` ...) after an observation of z, in place:
    ``P <- P - g u^T`` along ``u = P[:, z] = (P_zz, P_zs, P_zd)``, the gain ``g = (g_z, g_s,
    g_d)`` being ``u / S`` for the plain Kalman update (a multiple of u for the mixture's)."""
    u_z, u_s, u_d = c[ZZ], c[ZS], c[ZD]
    c[ZZ] -= g_z * u_z
    c[ZS] -= g_z * u_s
    c[ZD] -= g_z * u_d
    c[SS] -= g_s * u_s
    c[SD] -= g_s * u_d
    c[DD] -= g_d * u_d


@njit(cache=True, nogil=True)
def _advance_block(lo, hi, g, first, n_steps, p, trial_drift, W, D, z_first, e0, e1, observed, y,
                   inv_s, pdd, w_hat, s, d, z, logw, ll):
    """One sample of :func:`filter_trial` for the particles ``lo`` to ``hi`` (one block), with
    the block's generator value ``g`` (:func:`core.random.seeded`): at the trial's first sample
    (``first``) the reset of s, d, z and the drift of W_hat (SD ``trial_drift``); then
    ``n_steps`` model steps with the parameters ``p`` (the command law seeing the cursor error
    ``e0``, ``e1``; W_hat learning from ``E[d d^T] = d d^T + diag(pdd)``, ``pdd`` (n_steps x 4)
    the variance of d's Kalman part before each step); when ``observed``, the log weights before normalisation into ``ll`` for
    the observation ``y`` (inverse innovation variances ``inv_s``). Returns the block's largest
    of them (-inf when none, or not ``observed``).

    A function of its own, called once per block, so that the generator stays in registers
    through the block (numba's analysis of a parallel loop rejects the tuple value); the
    particle's state is read into locals for its step, because numba cannot tell the compiler
    that the arrays do not overlap, so every store would order the loads after it. One core,
    x real time at N = 1000 / 2000: 273 / 136 with both in memory, 305 / 153 with the generator
    in registers, 325 / 158 with the particle's state in locals too (the same bits)."""
    dt = p[DT]  # the step's constants, hoisted out of the particle loop
    sq_dt = np.sqrt(dt)
    k_p = p[K_P]
    minus_eta = -p[ETA]
    mu = p[MU]
    minus_a = -p[A]
    minus_dt_gamma = -dt * p[GAMMA]
    c_q = p[SIGMA_Q] * sq_dt
    c_u0 = p[SIGMA_U] * sq_dt * 0.0  # the command noise term of synergy_step, with zero noise
    W00, W01, W02, W03 = W[0, 0], W[0, 1], W[0, 2], W[0, 3]
    W10, W11, W12, W13 = W[1, 0], W[1, 1], W[1, 2], W[1, 3]
    D0, D1, D2, D3 = D[0], D[1], D[2], D[3]
    sq_d0, sq_d1, sq_d2, sq_d3 = np.sqrt(D0), np.sqrt(D1), np.sqrt(D2), np.sqrt(D3)
    if first:
        for i in range(lo, hi):
            for j in range(4):
                s[i, j] = 0.0
                d[i, j] = 0.0
                z[i, j] = z_first[j]
            for a in range(8):
                x_n, g = normal_v(g)
                w_hat[i, a // 4, a % 4] += trial_drift * x_n
    for step in range(n_steps):
        v_d0, v_d1, v_d2, v_d3 = pdd[step, 0], pdd[step, 1], pdd[step, 2], pdd[step, 3]
        for i in range(lo, hi):
            x_n, g = normal_v(g)
            nu0 = sq_d0 * x_n
            x_n, g = normal_v(g)
            nu1 = sq_d1 * x_n
            x_n, g = normal_v(g)
            nu2 = sq_d2 * x_n
            x_n, g = normal_v(g)
            nu3 = sq_d3 * x_n
            # core.model.synergy_step without command noise and without the cursor update,
            # written out with its constants hoisted and the particle's state in locals: the
            # same operations in the same order, then the learning's P_dd term
            s0, s1, s2, s3 = s[i, 0], s[i, 1], s[i, 2], s[i, 3]
            d0, d1, d2, d3 = d[i, 0], d[i, 1], d[i, 2], d[i, 3]
            a0, a1, a2, a3 = w_hat[i, 0, 0], w_hat[i, 0, 1], w_hat[i, 0, 2], w_hat[i, 0, 3]
            b0, b1, b2, b3 = w_hat[i, 1, 0], w_hat[i, 1, 1], w_hat[i, 1, 2], w_hat[i, 1, 3]
            z[i, 0] += dt * s0
            z[i, 1] += dt * s1
            z[i, 2] += dt * s2
            z[i, 3] += dt * s3
            v0 = (((0.0 + a0 * s0) + a1 * s1) + a2 * s2) + a3 * s3
            v1 = (((0.0 + b0 * s0) + b1 * s1) + b2 * s2) + b3 * s3
            wd0 = (((0.0 + (a0 - W00) * d0) + (a1 - W01) * d1) + (a2 - W02) * d2) + (a3 - W03) * d3
            wd1 = (((0.0 + (b0 - W10) * d0) + (b1 - W11) * d1) + (b2 - W12) * d2) + (b3 - W13) * d3
            g0 = v0 - k_p * e0
            g1 = v1 - k_p * e1
            gw0 = minus_dt_gamma * wd0
            gw1 = minus_dt_gamma * wd1
            s[i, 0] = s0 + (dt * (minus_eta * (D0 * (a0 * g0 + b0 * g1) + mu * s0)) + c_u0)
            s[i, 1] = s1 + (dt * (minus_eta * (D1 * (a1 * g0 + b1 * g1) + mu * s1)) + c_u0)
            s[i, 2] = s2 + (dt * (minus_eta * (D2 * (a2 * g0 + b2 * g1) + mu * s2)) + c_u0)
            s[i, 3] = s3 + (dt * (minus_eta * (D3 * (a3 * g0 + b3 * g1) + mu * s3)) + c_u0)
            d[i, 0] = d0 + (dt * (minus_a * d0 + s0) + c_q * nu0)
            d[i, 1] = d1 + (dt * (minus_a * d1 + s1) + c_q * nu1)
            d[i, 2] = d2 + (dt * (minus_a * d2 + s2) + c_q * nu2)
            d[i, 3] = d3 + (dt * (minus_a * d3 + s3) + c_q * nu3)
            w_hat[i, 0, 0] = (a0 + gw0 * d0) + minus_dt_gamma * (a0 - W00) * v_d0
            w_hat[i, 0, 1] = (a1 + gw0 * d1) + minus_dt_gamma * (a1 - W01) * v_d1
            w_hat[i, 0, 2] = (a2 + gw0 * d2) + minus_dt_gamma * (a2 - W02) * v_d2
            w_hat[i, 0, 3] = (a3 + gw0 * d3) + minus_dt_gamma * (a3 - W03) * v_d3
            w_hat[i, 1, 0] = (b0 + gw1 * d0) + minus_dt_gamma * (b0 - W10) * v_d0
            w_hat[i, 1, 1] = (b1 + gw1 * d1) + minus_dt_gamma * (b1 - W11) * v_d1
            w_hat[i, 1, 2] = (b2 + gw1 * d2) + minus_dt_gamma * (b2 - W12) * v_d2
            w_hat[i, 1, 3] = (b3 + gw1 * d3) + minus_dt_gamma * (b3 - W13) * v_d3
    best = -np.inf
    if observed:
        for i in range(lo, hi):
            acc = 0.0
            for j in range(4):
                r = y[j] - z[i, j]
                acc += r * r * inv_s[j]
            v = logw[i] - 0.5 * acc
            ll[i] = v
            if v > best:
                best = v
    return best


def _make_filter_trial(loop):
    """The trial kernel with its loops over particle blocks run by ``loop``: ``range`` (one
    thread) or ``numba.prange`` (both cores). The function is the same either way and so are its
    results, bit for bit, whatever the number of threads: every block has its own noise stream
    and the sums over particles are added block by block in block order."""

    def filter_trial(p, W, D, sigma_rad, z_obs, x_obs, steps, target, w_hat, logw, s, d, z,
                     seed, trial_drift, resample_below, rough_h, rough_floor, reseed_std, fallback_mean):
        """Run the filter over one trial's samples, in place on the cloud ``w_hat`` (N x 2 x 4)
        and ``logw`` (N); ``s``, ``d``, ``z`` (N x 4) are work arrays, reset here (a trial
        starts with s = d = 0, the authors' convention, and z at the first observation). At the
        trial's start every W_hat entry takes a random step ``N(0, trial_drift^2)`` (artificial
        dynamics for learning the filter does not see and for model error).

        Marginalised (Rao-Blackwellised) particle filter: W_hat and d's perceptual noise are
        sampled; the synergy position z, command s and velocity filter d, linear-Gaussian given
        them, are a Kalman filter per particle. ``z``, ``s`` and ``d`` hold each particle's
        Kalman means (d's with its own noise); the covariance, one 3 x 3 block (z_j, s_j, d_j)
        per synergy (:func:`predict_cov`, d's noise drawn, not in it), is shared by all
        particles because it is propagated with the diagonal decay ``1 - dt eta (mu + D_j
        G_jj)`` of the command law, G = W_bar^T W_bar for the cloud's mean W_bar at the trial
        start, clipped to [0, 1] (cross-synergy coupling is left out of the covariance, not out
        of the means). W_hat learns from ``d d^T + diag(P_dd)``.

        Sample k: ``steps[k]`` Euler-Maruyama steps of :func:`core.model.synergy_step`
        (noise-free command, perceptual noise on d), the command law seeing the cursor
        ``x_obs[k - 1]`` (the one shown; ``x_obs[0]`` for k = 0), written out in
        :func:`_advance_block` with the parameters hoisted and the unused cursor update left
        out (the same operations in the same order, so the same bits, and the learning's P_dd
        term;
        tests/core/test_filter_numpy.py checks the kernel against an independent NumPy version
        of the filter); then observation
        ``z_obs[k] ~ N(z, sigma_rad^2 D)`` (observation 0 only places the cloud) weights each
        particle by its Kalman predictive density and updates its means of z, s and d. A non-finite
        observation is skipped (counted as missing). Particles are handled in blocks of
        :data:`BLOCK` (module docstring), in parallel in the kernel built with ``prange``.

        If no weight stays finite, the observation is not used and the cloud is re-seeded
        around the last estimate (``N(mean, reseed_std^2)`` per W_hat entry; around
        ``fallback_mean`` (8) if that mean is not finite; non-finite z set to the observation,
        s and d to 0). If the re-seeded cloud degenerates again at the next observation, it
        restarts from ``fallback_mean`` with z at the observation and s = d = 0. When the ESS
        falls below ``resample_below`` (a count) the cloud is resampled systematically and
        W_hat roughened by ``N(0, (rough_h * max(sd, rough_floor))^2)`` per entry, sd being the
        entry's weighted SD.

        Returns ``(n_resampled, n_recovered, n_missing, min_ess)``.
        """
        n = w_hat.shape[0]
        T = z_obs.shape[0]
        n_blocks = block_count(n)
        dt = p[DT]
        var_obs = np.empty(4)
        q_s = np.empty(4)  # command noise variance per step
        decay = np.empty(4)
        weights = np.empty(n)
        normalized_weights(logw, weights)
        mean = np.empty(8)
        std = np.empty(8)
        weighted_w_stats(w_hat, weights, mean, std)
        for j in range(4):
            var_obs[j] = sigma_rad * sigma_rad * D[j]
            q_s[j] = p[SIGMA_U] * p[SIGMA_U] * dt * D[j]
            g_jj = mean[j] * mean[j] + mean[4 + j] * mean[4 + j]
            decay[j] = 1.0 - dt * p[ETA] * (p[MU] + D[j] * g_jj)
            if not (decay[j] >= 0.0):  # also NaN: a cloud the Euler step cannot integrate
                decay[j] = 0.0
            decay[j] = min(decay[j], 1.0)
        b_d = 1.0 - p[A] * dt  # d' = b_d d + dt s + perceptual noise
        pc = np.zeros((4, 6))  # the (z, s, d) covariance of each synergy (ZZ ...)
        pdd = np.empty((max(1, np.max(steps)), 4))  # d's variance before each step of a sample
        gain_z = np.zeros(4)
        gain_s = np.zeros(4)
        gain_d = np.zeros(4)
        inv_s = np.zeros(4)
        ll = np.empty(n)
        w_work = np.empty(n)  # the weights exp(logw) of _reweigh_block
        exp_bits = np.empty(n, dtype=np.int64)
        exp_scale = exp_bits.view(np.float64)  # the same memory: 2^k from its bits
        idx = np.empty(n, dtype=np.int64)
        w_new = np.empty_like(w_hat)
        s_new = np.empty_like(s)
        d_new = np.empty_like(d)
        z_new = np.empty_like(z)
        state = np.empty(4, dtype=np.uint64)
        block_best = np.empty(n_blocks)
        block_s1 = np.empty(n_blocks)
        block_s2 = np.empty(n_blocks)
        n_res = 0
        n_rec = 0
        n_miss = 0
        min_ess = np.inf
        just_reseeded = False
        for k in range(T):
            sample = sample_seed(seed, k)
            seed_state(sample, state)  # the sample's own stream: re-seeding and resampling
            n_steps = steps[k]
            if k == 0:
                for j in range(4):
                    for m in range(6):
                        pc[j, m] = 0.0
                    pc[j, ZZ] = var_obs[j]
            for step in range(n_steps):
                for j in range(4):
                    pdd[step, j] = pc[j, DD]
                    # d's noise is drawn per particle, so Q has no d part
                    predict_cov(pc[j], dt, decay[j], b_d, q_s[j], 0.0)
            observed = k > 0 and _finite4(z_obs[k])
            if observed:
                for j in range(4):
                    s_j = pc[j, ZZ] + var_obs[j]
                    inv_s[j] = 1.0 / s_j
                    gain_z[j] = pc[j, ZZ] / s_j
                    gain_s[j] = pc[j, ZS] / s_j
                    gain_d[j] = pc[j, ZD] / s_j
            kk = k - 1 if k > 0 else 0
            # the cursor error the command law sees (the cursor is an input, not a state)
            e0 = target[0] - x_obs[kk, 0]
            e1 = target[1] - x_obs[kk, 1]
            for b in loop(n_blocks):
                lo, hi = block_bounds(b, n)
                block_best[b] = _advance_block(lo, hi, seeded(sample_seed(sample, b)), k == 0, n_steps,
                                               p, trial_drift, W, D, z_obs[0], e0, e1, observed,
                                               z_obs[k], inv_s, pdd, w_hat, s, d, z, logw, ll)
            if k == 0:
                continue
            if not observed:
                n_miss += 1
                continue
            best = -np.inf
            for b in range(n_blocks):
                if block_best[b] > best:
                    best = block_best[b]
            if not np.isfinite(best):
                # degenerate: every weight is zero or NaN; the observation is not used
                n_rec += 1
                _reseed(w_hat, s, d, z, logw, z_obs[k], weights, mean, std, fallback_mean,
                        reseed_std, state, just_reseeded)
                just_reseeded = True
                continue
            just_reseeded = False
            # the new log weights (their largest is 0), the sums of the ESS and the Kalman means
            for b in loop(n_blocks):
                lo, hi = block_bounds(b, n)
                block_s1[b], block_s2[b] = _reweigh_block(lo, hi, ll, best, logw, w_work, exp_bits,
                                                          exp_scale)
                for i in range(lo, hi):
                    for j in range(4):
                        r = z_obs[k, j] - z[i, j]
                        z[i, j] += gain_z[j] * r
                        s[i, j] += gain_s[j] * r
                        d[i, j] += gain_d[j] * r  # d filters the past s, which r corrects too
            s1 = 0.0
            s2 = 0.0
            for b in range(n_blocks):
                s1 += block_s1[b]
                s2 += block_s2[b]
            for j in range(4):
                downdate_cov(pc[j], gain_z[j], gain_s[j], gain_d[j])  # P <- (I - K H) P
            e = s1 * s1 / s2
            if e < min_ess:
                min_ess = e
            if e < resample_below:
                n_res += 1
                resample_cloud(w_hat, s, d, z, logw, weights, idx, w_new, s_new, d_new, z_new,
                               mean, std, state, rough_h, rough_floor)
        return n_res, n_rec, n_miss, min_ess

    return filter_trial


#: The filter on one thread, and on numba's threads (blocks of particles in parallel): the same
#: results bit for bit. :class:`core.filter.particle.ParticleFilter` picks one by cloud size.
filter_trial = njit(cache=True, nogil=True)(_make_filter_trial(range))
filter_trial_parallel = njit(cache=True, nogil=True, parallel=True)(_make_filter_trial(prange))


@njit(cache=True, nogil=True, parallel=True)
def _probe(x):
    for i in prange(x.shape[0]):
        x[i] = i


_probe_lock = threading.Lock()
_probe_result: list[bool] = []


def parallel_kernels_safe() -> bool:
    """True when parallel kernels may run in this process: numba's threading layer is one that
    allows parallel kernels launched from several threads at once (tbb or omp). Its last
    resort, workqueue, aborts the process when two threads do so (a study's filters, a filter
    beside a replay); without tbb and omp the serial kernels run. The first call launches a
    tiny kernel, which fixes numba's threading layer for the process."""
    with _probe_lock:
        if not _probe_result:
            if numba.config.THREADING_LAYER == "default":
                numba.config.THREADING_LAYER = "threadsafe"
            try:
                _probe(np.zeros(2))
                _probe_result.append(numba.threading_layer() in ("tbb", "omp"))
            except (ValueError, ImportError, RuntimeError):  # "No threading layer could be loaded"
                _probe_result.append(False)
        return _probe_result[0]


@njit(cache=True, nogil=True)
def fme_cloud(w_hat, W, D, rrt, c_norm, out):
    """FME of every particle into ``out`` (N): ``||C - W_hat Phi||_2 / ||C||_2``.

    With ``C = W Phi + R`` where the rows of ``R`` are orthogonal to those of Phi,
    ``(C - W_hat Phi)(C - W_hat Phi)^T = (W - W_hat) diag(D) (W - W_hat)^T + R R^T``;
    ``rrt`` is ``R R^T`` (2 x 2, zero for a calibration where C = W Phi exactly).
    """
    for i in range(w_hat.shape[0]):
        m00 = rrt[0, 0]
        m01 = rrt[0, 1]
        m11 = rrt[1, 1]
        for j in range(4):
            a0 = W[0, j] - w_hat[i, 0, j]
            a1 = W[1, j] - w_hat[i, 1, j]
            m00 += a0 * a0 * D[j]
            m01 += a0 * a1 * D[j]
            m11 += a1 * a1 * D[j]
        half_tr = 0.5 * (m00 + m11)
        disc = np.sqrt(max(0.25 * (m00 - m11) ** 2 + m01 * m01, 0.0))
        out[i] = np.sqrt(max(half_tr + disc, 0.0)) / c_norm
