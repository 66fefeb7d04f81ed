"""numba kernels of the co-adapted particle filter (``cache=True, nogil=True``; no fastmath).

The co-adapted filter (:mod:`core.filter.coadapt`) learns the participant's own HML parameters
together with W_hat. It is the marginalised filter of :mod:`core.filter.kernels` with three
differences:

- every particle carries its own learning parameters ``theta[i]`` = log [gamma, eta, mu, k_P,
  sigma_u, sigma_q] (natural values in ``pe[i]``, packed as :meth:`core.model.HMLParams.as_array`),
  so its command law, learning rule and noise are its own;
- the Kalman covariance of ``(z_j, s_j, d_j)`` is per particle (``pc``, N x 4 x 6, entries
  :data:`~core.filter.kernels.ZZ` ...): its decay ``1 - dt (eta_i mu_i + D_j G_jj)``, command
  noise ``sigma_u,i^2 dt D_j`` and (with expected learning) perceptual noise
  ``sigma_q,i^2 dt D_j`` depend on the particle's parameters, and the predictive densities of particles with different covariances
  are compared with their log determinants. ``G = W_bar^T W_bar`` with ``W_bar`` the cloud's mean
  of ``sqrt(eta_i) W_hat_i`` at the trial start (the fixed filter's ``eta G`` of its mean W_hat
  when eta has no spread), so that the diagonal approximation of the covariance (the
  cross-synergy coupling left out) does not make the weights prefer one W_hat over another
  for its predicted variance;
- the observation is heavy-tailed: a mixture of the Gaussian predictive density and an outlier
  component, ``(1 - eps) N(r; 0, S) + eps N(r; 0, S + sigma_out^2 D)`` for the innovation
  ``r = z_obs - z[i]`` with the particle's predictive covariance ``S``
  (:func:`outlier_mixture_logpdf`), and the Kalman update is the moment-matched mixture of the
  two components' updates (:func:`mixture_gain`), weighted by the probability ``rho`` that
  the sample is an inlier. A glove spike falls to the outlier component: a bounded penalty shared
  by all particles, and almost no pull on their means. On clean samples ``rho`` is nearly 1 and
  the likelihood is the model's own Gaussian, so it does not bias the noise parameters (a
  Student-t likelihood, used before 2026-12-24, did: its scale fitted to Gaussian data is
  0.88 of theirs at 4 degrees of freedom, and sigma_u came out 5 to 7 % off with a band that
  excluded the truth). ``eps = 0`` is the Gaussian likelihood of the fixed filter.

Two changes keep the cloud from learning the wrong parameters for reasons that are not the
participant's:

- the gauge: the command law cannot tell ``(eta, W_hat, k_P, mu)`` from ``(c eta, W_hat / sqrt c,
  k_P / sqrt c, mu / c)``; only learning can. So W_hat follows each Liu-West move of eta
  (``W_hat <- W_hat sqrt(eta_old / eta_new)``), the trial drift is a step of the same size in
  ``sqrt(eta) W_hat`` for every particle, and ``G`` is taken from the cloud's mean of
  ``sqrt(eta_i) W_hat_i`` with the decay ``1 - dt (eta_i mu_i + D_j G_jj)``;
- the k_P gauge (``kp_gauge``): ``(k_P, W_hat) -> (k_P / c, c W_hat)`` keeps the command law's
  feedback term ``k_P D W_hat^T e`` and changes only ``D W_hat^T W_hat``, which is small against
  ``mu`` while W_hat is small (a participant who starts near zero). So W_hat also follows the
  part of each Liu-West move of k_P that the eta gauge does not explain, by a share the
  cloud's ``q / (mu + q)`` sets, ``q = max_j D_j (W_hat^T W_hat)_jj`` (:func:`kp_gauge_share`):
  all of it while W_hat is small, none once the quadratic term tells the two apart;
- expected learning (``expected``): each particle's d has no noise draws; its perceptual noise
  is part of its Kalman covariance, and W_hat learns from ``E[d d^T] = d d^T + diag(P_dd)``
  (P_dd also holds what the samples leave open of the s that d filters; without expected
  learning P_dd holds only that, as in the fixed filter). A private noise draw per particle
  made W_hat jitter, and the weights punished that jitter, driving gamma and sigma_q to 0
  within two trials.

Static parameters in a particle filter degenerate: resampling only ever removes values. At
every resampling the parameters take a Liu-West kernel move (Liu & West 2001): new particle j
with ancestor i gets ``theta_j = a theta_i + (1 - a) m + h L xi``, ``m`` and ``V = L L^T`` the
cloud's weighted mean and covariance before resampling, ``a = (3 delta - 1) / (2 delta)`` for a
discount ``delta`` and ``h^2 = 1 - a^2``, which keeps the cloud's mean and covariance while
refreshing its values (:func:`liu_west_move`). W_hat is dynamic and keeps the fixed filter's
roughening and per-trial drift.

Randomness: the fixed filter's streams (:mod:`core.filter.kernels`): at sample k, block b of
:data:`~core.filter.kernels.BLOCK` particles draws from the stream seeded
``sample_seed(sample_seed(seed, k), b)`` the trial's drift of W_hat at sample 0 (8 per
particle) and, without expected learning, per model step the perceptual noise of d (4 per
particle); the sample's own
stream ``sample_seed(seed, k)`` gives the re-seed draws when the cloud degenerated (N x 8),
and when resampling the uniform, the roughening draws (N x 8) and the Liu-West draws (N x 6).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.filter.kernels import (DD, ZD, ZS, ZZ, block_bounds, block_count, counted, downdate_cov, ess_of,
                                 normalized_weights, predict_cov, resample_cloud, sample_seed, weighted_w_stats)
from core.model import A, DT, ETA, GAMMA, K_P, MU, SIGMA_Q, SIGMA_U, synergy_step
from core.random import normal, seed_state

#: The learnable parameters, in the order of ``theta`` (the first six of HMLParams.as_array).
N_THETA = 6
#: The gauge's unit direction in the log parameters (eta -> c eta, mu -> mu / c, k_P -> k_P / sqrt c):
#: log c along (0, 1, -1, -1/2, 0, 0), normalised (:func:`floor_along_gauge`).
GAUGE = np.zeros(N_THETA)
GAUGE[ETA], GAUGE[MU], GAUGE[K_P] = 1.0 / 1.5, -1.0 / 1.5, -0.5 / 1.5


@njit(cache=True, nogil=True)
def outlier_mixture_logpdf(r2, logdet, r2_out, logdet_out, log_keep, log_eps):
    """Log density of the 4-variate mixture ``(1 - eps) N(r; 0, S) + eps N(r; 0, O)`` and the
    inlier probability ``rho``: ``r2``, ``logdet`` are ``r^T S^-1 r`` and ``log det S``, ``r2_out``,
    ``logdet_out`` the same for the outlier covariance ``O``; ``log_keep = log(1 - eps)``,
    ``log_eps = log eps`` (-inf: no outlier component, the Gaussian density and rho = 1)."""
    log_2pi_4 = 4.0 * math.log(2.0 * math.pi)  # the 4-variate normalisation
    inlier = log_keep - 0.5 * (log_2pi_4 + logdet + r2)
    if log_eps == -np.inf:
        return inlier, 1.0
    outlier = log_eps - 0.5 * (log_2pi_4 + logdet_out + r2_out)
    top = max(inlier, outlier)
    total = top + math.log(math.exp(inlier - top) + math.exp(outlier - top))
    return total, math.exp(inlier - total)


@njit(cache=True, nogil=True)
def mixture_gain(r, rho, pzz, var_in, var_out):
    """One synergy's Kalman update under the two-component observation noise, as two numbers:
    the observation is ``z + noise`` with innovation ``r``, so every state's update runs along
    the covariance column ``u = (P_zz, P_zs, P_zd)``. The inlier update (noise variance
    ``var_in``) and the outlier one (``var_out``), mixed with weights ``rho`` and ``1 - rho``
    and moment-matched (the mixture's mean and covariance, including the spread of the two
    means), are: means ``+= beta r u``, covariance ``-= kappa u u^T``. Returns ``(beta, kappa)``;
    ``rho = 1`` is the plain Kalman update (``beta = kappa = 1 / (P_zz + var_in)``)."""
    b_in = 1.0 / (pzz + var_in)
    b_out = 1.0 / (pzz + var_out)
    beta = rho * b_in + (1.0 - rho) * b_out
    spread = (b_in - b_out) * r
    return beta, beta - rho * (1.0 - rho) * spread * spread


@njit(cache=True, nogil=True)
def weighted_theta_stats(theta, weights, mean, cov):
    """Weighted mean (6) and covariance (6 x 6) of the parameter cloud ``theta`` (N x 6)."""
    n, m = theta.shape
    total = 0.0
    for a in range(m):
        mean[a] = 0.0
        for b in range(m):
            cov[a, b] = 0.0
    for i in range(n):
        total += weights[i]
        for a in range(m):
            mean[a] += weights[i] * theta[i, a]
    for a in range(m):
        mean[a] /= total
    for i in range(n):
        wi = weights[i]
        for a in range(m):
            da = theta[i, a] - mean[a]
            for b in range(a + 1):
                cov[a, b] += wi * da * (theta[i, b] - mean[b])
    for a in range(m):
        for b in range(a + 1):
            cov[a, b] /= total
            cov[b, a] = cov[a, b]


@njit(cache=True, nogil=True)
def cholesky_psd(cov, out):
    """Lower Cholesky factor of a positive semi-definite ``cov`` into ``out``; a direction
    without variance (a fixed parameter, or round-off) gets a zero column instead of failing."""
    m = cov.shape[0]
    for a in range(m):
        for b in range(m):
            out[a, b] = 0.0
    for j in range(m):
        acc = cov[j, j]
        for k in range(j):
            acc -= out[j, k] * out[j, k]
        if not (acc > 1e-14 * max(cov[j, j], 1e-300)):
            continue
        ljj = math.sqrt(acc)
        out[j, j] = ljj
        for i in range(j + 1, m):
            acc = cov[i, j]
            for k in range(j):
                acc -= out[i, k] * out[j, k]
            out[i, j] = acc / ljj


@njit(cache=True, nogil=True)
def liu_west_move(theta_old, idx, mean, chol, shrink, state, theta_new):
    """Liu-West kernel move: ``theta_new[j] = shrink * theta_old[idx[j]] + (1 - shrink) * mean
    + sqrt(1 - shrink^2) * chol @ xi_j`` with standard normal ``xi_j`` (6 draws per particle, in
    particle order). For ancestors drawn in proportion to the weights under which ``mean`` and
    ``chol chol^T`` are the cloud's mean and covariance, the new cloud keeps both."""
    n, m = theta_new.shape
    h = math.sqrt(max(1.0 - shrink * shrink, 0.0))
    xi = np.empty(m)
    for j in range(n):
        for a in range(m):
            xi[a] = normal(state)
        i = idx[j]
        for a in range(m):
            acc = 0.0
            for b in range(a + 1):
                acc += chol[a, b] * xi[b]
            theta_new[j, a] = shrink * theta_old[i, a] + (1.0 - shrink) * mean[a] + h * acc


@njit(cache=True, nogil=True)
def gauge_mean(w_hat, pe, weights, mean):
    """Weighted mean (8) of sqrt(eta_i) W_hat_i over the finite particles (NaN if none): the
    part of W_hat the command law sees, the same for every point of a particle's gauge."""
    total = 0.0
    for a in range(8):
        mean[a] = 0.0
    for i in range(w_hat.shape[0]):
        if not counted(w_hat, weights[i], i):
            continue
        total += weights[i]
        r = math.sqrt(pe[i, ETA])
        for a in range(8):
            mean[a] += weights[i] * r * w_hat[i, a // 4, a % 4]
    for a in range(8):
        mean[a] = mean[a] / total if total > 0.0 else np.nan


@njit(cache=True, nogil=True)
def cloud_g(w_hat, pe, weights, mean8, g):
    """The diagonal of G = W_bar^T W_bar (4, into ``g``) of the cloud: ``W_bar`` the weighted
    mean of sqrt(eta_i) W_hat_i (:func:`gauge_mean`, into the scratch ``mean8``); 0 if no
    particle is finite."""
    gauge_mean(w_hat, pe, weights, mean8)
    finite = np.all(np.isfinite(mean8))
    for j in range(4):
        g[j] = mean8[j] * mean8[j] + mean8[4 + j] * mean8[4 + j] if finite else 0.0


@njit(cache=True, nogil=True)
def natural_params(theta, fixed, pe):
    """Per-particle packed parameters ``pe`` (N x 8): exp(theta) for the six learnable ones,
    ``fixed[6:8]`` (a, dt) after them."""
    n = theta.shape[0]
    for i in range(n):
        for a in range(N_THETA):
            pe[i, a] = math.exp(theta[i, a])
        pe[i, A] = fixed[A]
        pe[i, DT] = fixed[DT]


@njit(cache=True, nogil=True)
def floor_along_gauge(cov, floor):
    """Raise the variance of the log parameters' covariance ``cov`` (6 x 6, in place) along the
    gauge to at least ``floor^2`` (0: nothing). The gauge (eta -> c eta, mu -> mu / c,
    k_P -> k_P / sqrt c) is the unit direction u = (0, 1, -1, -1/2, 0, 0) / 1.5 of the logs; the
    command law cannot see a move along it and only learning tells its points apart (slowly),
    so a cloud that narrows along it early has mostly lost spread to resampling:
    ``cov += (floor^2 - u^T cov u) u u^T`` when ``u^T cov u < floor^2``."""
    if floor <= 0.0:
        return
    u = GAUGE
    v = 0.0
    for a in range(N_THETA):
        for b in range(N_THETA):
            v += u[a] * cov[a, b] * u[b]
    if v >= floor * floor:
        return
    extra = floor * floor - v
    for a in range(N_THETA):
        for b in range(N_THETA):
            cov[a, b] += extra * u[a] * u[b]


@njit(cache=True, nogil=True)
def kp_gauge_share(w_hat, pe, weights, D):
    """How much of each particle's move of k_P its W_hat follows along the k_P gauge at a
    resampling, from the cloud before it (``w_hat`` N x 2 x 4, ``pe`` N x 8, normalised
    ``weights``): ``r`` is the weighted mean over the finite particles of ``q / (mu + q)``,
    ``q = max_j D_j (W_hat^T W_hat)_jj`` the largest diagonal entry of the command law's
    quadratic term (both invariant under the eta gauge), and the share is the ``f`` in [0, 1]
    that least changes what the samples see of one synergy when ``k_P -> k_P / b`` and
    ``W_hat -> b^f W_hat``: the gain ``k_P w / (q + mu)`` from error to command and the rate
    ``eta (q + mu)`` at which the command relaxes. To first order in ``log b`` their logs
    change by ``f (1 - 2 r) - 1`` and ``2 f r`` times ``log b``; least squares gives
    ``f = (1 - 2 r) / ((1 - 2 r)^2 + 4 r^2)``, clipped to [0, 1]: 1 at ``r = 0`` (W_hat = 0,
    where the gauge is exact), 0 from ``r = 1/2`` on (q = mu). One share for the cloud, not
    one per particle: in a cloud that holds W_hat large, a particle with a small W_hat
    would otherwise slide along the gauge to a rival explanation of the samples (the
    `default` participant, docs/estimation.md). 0 if no particle is finite."""
    acc = 0.0
    total = 0.0
    for i in range(w_hat.shape[0]):
        if not counted(w_hat, weights[i], i):
            continue
        q = 0.0
        for j in range(4):
            q = max(q, D[j] * (w_hat[i, 0, j] ** 2 + w_hat[i, 1, j] ** 2))
        acc += weights[i] * q / (pe[i, MU] + q)
        total += weights[i]
    if not (total > 0.0):
        return 0.0
    r = acc / total
    return max(0.0, min(1.0, (1.0 - 2.0 * r) / ((1.0 - 2.0 * r) ** 2 + 4.0 * r * r)))


@njit(cache=True, nogil=True)
def log_mean_weight(logw):
    """log of the mean of exp(logw) over the cloud (-inf where no weight is finite): what a
    resampling, which resets every log weight to 0, takes out of the evidence."""
    best = -np.inf
    for i in range(logw.shape[0]):
        if logw[i] > best:
            best = logw[i]
    if not (best > -np.inf):
        return -np.inf
    acc = 0.0
    for i in range(logw.shape[0]):
        acc += math.exp(logw[i] - best)
    return best + math.log(acc / logw.shape[0])


@njit(cache=True, nogil=True)
def _resample(st, logw, weights, idx, work, state, rough_h, rough_floor, shrink, theta_floor, gauge_floor,
              kp_gauge, fixed, D):
    """Systematic resampling of every per-particle array in ``st``; roughening of W_hat and
    the Liu-West move of theta (in place), its covariance at least ``theta_floor^2`` (6) on the
    diagonal and at least ``gauge_floor^2`` along the gauge (:func:`floor_along_gauge`). W_hat
    follows the move of eta along the gauge and, with ``kp_gauge``, the rest of the move of k_P
    along the k_P gauge (module docstring)."""
    w_hat, s, d, z, pc, theta, pe = st
    w_new, s_new, d_new, z_new, pc_new, theta_new, mean8, std8, mean6, cov6, chol6 = work
    n = w_hat.shape[0]
    normalized_weights(logw, weights)  # the theta statistics before the weights are reset
    weighted_theta_stats(theta, weights, mean6, cov6)
    for a in range(N_THETA):
        cov6[a, a] = max(cov6[a, a], theta_floor[a] * theta_floor[a])
    floor_along_gauge(cov6, gauge_floor)
    cholesky_psd(cov6, chol6)
    follow = kp_gauge_share(w_hat, pe, weights, D) if kp_gauge else 0.0
    # W_hat, s, d, z and logw exactly as the fixed filter resamples them (the same draws)
    resample_cloud(w_hat, s, d, z, logw, weights, idx, w_new, s_new, d_new, z_new, mean8, std8,
                   state, rough_h, rough_floor)
    for jn in range(n):  # each particle's Kalman covariances follow it
        pc_new[jn] = pc[idx[jn]]
    pc[:] = pc_new
    liu_west_move(theta, idx, mean6, chol6, shrink, state, theta_new)
    for jn in range(n):
        # along the gauge the command law cannot see (eta -> c eta with W_hat -> W_hat / sqrt c,
        # k_P -> k_P / sqrt c, mu -> mu / c), W_hat follows the move of eta
        i = idx[jn]
        gauge = math.exp(0.5 * (theta[i, ETA] - theta_new[jn, ETA]))
        if follow > 0.0:
            # the eta gauge takes k_P to k_P,ancestor / sqrt c; of the rest of k_P's move, log b,
            # W_hat follows the share the quadratic term allows: (k_P / b, b^follow W_hat)
            log_b = theta[i, K_P] - 0.5 * (theta_new[jn, ETA] - theta[i, ETA]) - theta_new[jn, K_P]
            gauge *= math.exp(follow * log_b)
        for a in range(8):
            w_hat[jn, a // 4, a % 4] *= gauge
    for jn in range(n):
        for a in range(N_THETA):
            theta[jn, a] = theta_new[jn, a]
    natural_params(theta, fixed, pe)


@njit(cache=True, nogil=True)
def coadapt_trial(fixed, W, D, sigma_rad, outlier_prob, outlier_rad, z_obs, x_obs, steps, target, w_hat,
                  theta, logw,
                  seed, trial_drift, resample_below, rough_h, rough_floor, shrink, theta_floor,
                  gauge_floor, kp_gauge, reseed_std, fallback_mean, expected, drop_overflowed, g_given, log_norm):
    """Run the co-adapted filter over one trial's samples, in place on ``w_hat`` (N x 2 x 4),
    ``theta`` (N x 6, log parameters) and ``logw`` (N). ``fixed`` (8) supplies a and dt.

    A trial starts with s = d = 0, z at the first observation, every particle's covariance at
    ``P_zz = sigma_rad^2 D_j``, ``P_zs = P_ss = 0``, and every W_hat entry takes a random step
    ``N(0, trial_drift^2)``. Sample k: ``steps[k]`` Euler-Maruyama steps of
    :func:`core.model.synergy_step` with each particle's own parameters (command law seeing the
    cursor ``x_obs[k - 1]``); then the observation weighting by the outlier mixture (outlier
    probability ``outlier_prob``, outlier SD ``outlier_rad`` per joint) and the mixed Kalman
    update (module docstring). A non-finite observation is skipped (missing). When no
    weight stays finite the cloud's W_hat is re-seeded ``N(mean, reseed_std^2)`` around the last
    estimate (``fallback_mean`` if that is not finite), its z at the observation, s = d = 0; the
    parameters are kept. ESS below ``resample_below`` (a count): systematic resampling, W_hat
    roughening, Liu-West move of theta with shrinkage ``shrink``, the move's covariance at
    least ``theta_floor^2`` per parameter (6, log units; 0 for a parameter not learned), so that
    a cloud whose weights fell on one particle in one step can still spread again. After the
    last sample, particles whose W_hat is not finite (parameters the Euler step cannot
    integrate) are resampled away (``drop_overflowed``; False: they keep ``logw = -inf`` and
    their non-finite W_hat, so that a likelihood pass with ``resample_below = 0`` leaves every
    particle in its place, :mod:`core.filter.tempered_start`). ``expected``: learning from the
    expected d d^T (module docstring); False gives the fixed filter's noisy learning.
    ``g_given`` (4): the diagonal of G the covariance decays with (module docstring); NaN: from
    the cloud at the trial start, as the filter does; given, each particle's likelihood depends
    on its own values alone. ``log_norm`` (1): the constants subtracted from the log weights
    (the best particle's at each sample) are added to ``log_norm[0]``, so that without
    resampling ``logw + log_norm[0]`` is the initial ``logw`` plus the trial's log likelihood;
    before each resampling the log of the mean weight is added too, so that
    ``log_norm[0] + logsumexp(logw) - logsumexp(initial logw)`` is the particle filter's
    estimate of the trial's log evidence (marginal likelihood) either way. A sample that
    re-seeds the cloud adds nothing to it.

    Returns ``(n_resampled, n_recovered, n_missing, min_ess, n_outliers)``; an outlier is an
    observation whose outlier probability ``1 - rho``, weighted over the cloud, exceeds 1/2.
    """
    n = w_hat.shape[0]
    T = z_obs.shape[0]
    dt = fixed[DT]
    sq_d = np.sqrt(D)
    var_obs = np.empty(4)
    var_out = np.empty(4)
    for j in range(4):
        var_obs[j] = sigma_rad * sigma_rad * D[j]
        var_out[j] = var_obs[j] + outlier_rad * outlier_rad * D[j]
    log_keep = math.log1p(-outlier_prob)
    log_eps = math.log(outlier_prob) if outlier_prob > 0.0 else -np.inf
    pe = np.empty((n, 8))
    natural_params(theta, fixed, pe)
    s = np.zeros((n, 4))
    d = np.zeros((n, 4))
    z = np.zeros((n, 4))
    pc = np.zeros((n, 4, 6))
    st = (w_hat, s, d, z, pc, theta, pe)
    work = (np.empty_like(w_hat), np.empty_like(s), np.empty_like(d), np.empty_like(z), np.empty_like(pc),
            np.empty_like(theta), np.empty(8), np.empty(8), np.empty(N_THETA), np.empty((N_THETA, N_THETA)),
            np.empty((N_THETA, N_THETA)))
    weights = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    ll = np.empty(n)
    rho = np.empty(n)
    mean8 = np.empty(8)
    std8 = np.empty(8)
    x_tmp = np.empty(2)
    zero4 = np.zeros(4)
    nu_q = np.empty(4)
    state = np.empty(4, dtype=np.uint64)
    rng = np.empty(4, dtype=np.uint64)
    n_res = 0
    n_rec = 0
    n_miss = 0
    n_out = 0
    min_ess = np.inf
    b_d = 1.0 - fixed[A] * dt  # d' = b_d d + dt s (+ perceptual noise)
    inc = np.empty((2, 4))
    g_bar = np.zeros(4)
    if np.all(np.isfinite(g_given)):
        g_bar[:] = g_given
    else:
        normalized_weights(logw, weights)
        cloud_g(w_hat, pe, weights, mean8, g_bar)
    for k in range(T):
        sample = sample_seed(seed, k)
        seed_state(sample, state)  # the sample's own stream: re-seeding and resampling
        kk = k - 1 if k > 0 else 0
        for b in range(block_count(n)):
            seed_state(sample_seed(sample, b), rng)  # the block's stream, as in the fixed filter
            lo, hi = block_bounds(b, n)
            if k == 0:
                for i in range(lo, hi):
                    for j in range(4):
                        z[i, j] = z_obs[0, j] if np.isfinite(z_obs[0, j]) else 0.0
                        pc[i, j, ZZ] = var_obs[j]
                    # the same step of sqrt(eta) W_hat (what the command law sees) at every
                    # point of a gauge: a step of W_hat alone would penalise the larger etas
                    drift = trial_drift * math.sqrt(fixed[ETA] / pe[i, ETA])
                    for a in range(8):
                        w_hat[i, a // 4, a % 4] += drift * normal(rng)
            for _ in range(steps[k]):
                for i in range(lo, hi):
                    p = pe[i]
                    x_tmp[0] = x_obs[kk, 0]  # synergy_step advances its cursor argument
                    x_tmp[1] = x_obs[kk, 1]
                    # W_hat learns from E[d d^T] = d d^T + diag(P_dd): synergy_step takes the
                    # mean's part, this the variance's (of d's noise with expected learning)
                    for j in range(4):
                        for r in range(2):
                            inc[r, j] = -dt * p[GAMMA] * (w_hat[i, r, j] - W[r, j]) * pc[i, j, DD]
                    q_d = p[SIGMA_Q] * p[SIGMA_Q] * dt if expected else 0.0
                    if not expected:  # the noise of d drawn instead
                        for j in range(4):
                            nu_q[j] = sq_d[j] * normal(rng)
                    for j in range(4):
                        z[i, j] += dt * s[i, j]
                    for j in range(4):
                        dec = 1.0 - dt * (p[ETA] * p[MU] + D[j] * g_bar[j])
                        if not (dec >= 0.0):
                            dec = 0.0
                        dec = min(dec, 1.0)
                        predict_cov(pc[i, j], dt, dec, b_d, p[SIGMA_U] * p[SIGMA_U] * dt * D[j], q_d * D[j])
                    synergy_step(p, W, D, x_tmp, w_hat[i], d[i], s[i], target, zero4,
                                 zero4 if expected else nu_q)
                    for r in range(2):
                        for j in range(4):
                            w_hat[i, r, j] += inc[r, j]
        if k == 0:
            continue
        y = z_obs[k]
        if not (np.isfinite(y[0]) and np.isfinite(y[1]) and np.isfinite(y[2]) and np.isfinite(y[3])):
            n_miss += 1
            continue
        best = -np.inf
        for i in range(n):
            r2 = 0.0
            logdet = 0.0
            r2_out = 0.0
            logdet_out = 0.0
            for j in range(4):
                sj = pc[i, j, ZZ] + var_obs[j]
                oj = pc[i, j, ZZ] + var_out[j]
                r = y[j] - z[i, j]
                r2 += r * r / sj
                logdet += math.log(sj)
                r2_out += r * r / oj
                logdet_out += math.log(oj)
            lp, rho[i] = outlier_mixture_logpdf(r2, logdet, r2_out, logdet_out, log_keep, log_eps)
            v = logw[i] + lp
            if not (v == v):  # a particle that overflowed: weight 0 (NaN would spoil the ESS)
                v = -np.inf
            ll[i] = v
            if v > best:
                best = v
        if not np.isfinite(best):
            n_rec += 1
            normalized_weights(logw, weights)
            if not weighted_w_stats(w_hat, weights, mean8, std8):
                for a in range(8):
                    mean8[a] = fallback_mean[a]
            for i in range(n):
                for a in range(8):
                    w_hat[i, a // 4, a % 4] = mean8[a] + reseed_std * normal(state)
                for j in range(4):
                    z[i, j] = y[j]
                    s[i, j] = 0.0
                    d[i, j] = 0.0
                    for m in range(6):
                        pc[i, j, m] = 0.0
                    pc[i, j, ZZ] = var_obs[j]
                logw[i] = 0.0
            continue
        out_mean = 0.0
        wsum = 0.0
        log_norm[0] += best
        for i in range(n):
            logw[i] = ll[i] - best
            wi = math.exp(logw[i])
            wsum += wi
            out_mean += wi * (1.0 - rho[i])
            for j in range(4):
                c = pc[i, j]
                inn = y[j] - z[i, j]
                beta, kappa = mixture_gain(inn, rho[i], c[ZZ], var_obs[j], var_out[j])
                u_z, u_s, u_d = c[ZZ], c[ZS], c[ZD]
                z[i, j] += beta * inn * u_z
                s[i, j] += beta * inn * u_s
                d[i, j] += beta * inn * u_d  # d is a filter of the past s, which inn corrects too
                downdate_cov(c, kappa * u_z, kappa * u_s, kappa * u_d)
        if out_mean > 0.5 * wsum:
            n_out += 1
        e = ess_of(logw)
        if e < min_ess:
            min_ess = e
        if e < resample_below:
            n_res += 1
            log_norm[0] += log_mean_weight(logw)
            _resample(st, logw, weights, idx, work, state, rough_h, rough_floor, shrink, theta_floor,
                      gauge_floor, kp_gauge, fixed, D)
    # a particle whose parameters the Euler step cannot integrate (W_hat overflowed to NaN) has
    # weight 0; it must not reach the next trial or the summaries: resample it away
    n_bad = 0
    for i in range(n):
        ok = logw[i] == logw[i] and logw[i] > -np.inf
        for a in range(8):
            ok = ok and np.isfinite(w_hat[i, a // 4, a % 4])
        if not ok:
            logw[i] = -np.inf
            n_bad += 1
    if drop_overflowed and 0 < n_bad < n:
        n_res += 1
        log_norm[0] += log_mean_weight(logw)
        _resample(st, logw, weights, idx, work, state, rough_h, rough_floor, shrink, theta_floor, gauge_floor,
                  kp_gauge, fixed, D)
    return n_res, n_rec, n_miss, min_ess, n_out
