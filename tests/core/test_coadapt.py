"""The co-adapted particle filter: its likelihood with an outlier component, the Liu-West move, learning a
participant who is not the filter's model, spikes and dropouts, repeatability and checkpoints
(numbers checked against independent computations: scipy, numpy)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import stats

from core.errors import EstimatorError
from core.filter import FilterSettings, ParticleFilter
from core.filter.coadapt import PARAM_NAMES, CoadaptSettings, CoadaptiveFilter, ParamPrior
from core.filter import coadapt_kernels
from core.filter.coadapt_kernels import (cholesky_psd, floor_along_gauge, liu_west_move, mixture_gain,
                                          natural_params, outlier_mixture_logpdf, predict_cov,
                                          weighted_theta_stats)
from core.filter.kernels import fme_cloud, systematic_indices
from core.model import HMLParams, synergy_step
from core.random import seed_state
from tests.core.test_filter import PARAMS, W_HAT0, simulated_session

#: the model the filters assume: not the participant's (PARAMS, gamma 0.5)
WRONG = HMLParams(0.05, 2.0, 3.3, 2.0, 1.0, 0.3)
PRIOR = ParamPrior(tuple(np.log(WRONG.as_array()[:6])), (1.5, 0.5, 0.3, 0.5, 0.3, 1.0))


@pytest.mark.parametrize("eps", [0.0, 0.01, 0.3])
def test_outlier_mixture_density_and_inlier_probability_equal_scipys(eps):
    rng = np.random.default_rng(1)
    cov = np.diag([0.3, 1.2, 2.0, 0.05])  # the kernel's predictive covariance is diagonal
    wide = cov + np.diag([4.0, 9.0, 1.0, 2.0])
    for r in rng.standard_normal((5, 4)) * 2:
        inlier = np.log1p(-eps) + stats.multivariate_normal(np.zeros(4), cov).logpdf(r)
        outlier = np.log(eps) + stats.multivariate_normal(np.zeros(4), wide).logpdf(r) if eps else -np.inf
        want = np.logaddexp(inlier, outlier)
        got, rho = outlier_mixture_logpdf(float(r @ np.linalg.solve(cov, r)), float(np.log(np.linalg.det(cov))),
                                          float(r @ np.linalg.solve(wide, r)), float(np.log(np.linalg.det(wide))),
                                          np.log1p(-eps), np.log(eps) if eps else -np.inf)
        assert got == pytest.approx(want, rel=1e-10, abs=1e-10)
        assert rho == pytest.approx(np.exp(inlier - want), rel=1e-10, abs=1e-12)
    if eps == 0.0:
        assert rho == 1.0  # no outlier component: the Gaussian likelihood


def test_mixture_gain_is_the_moment_matched_mixture_of_the_two_updates():
    """Against a plain NumPy Kalman update of the 3-state (z, s, d) with H = [1, 0, 0] for each
    noise variance, mixed by rho: the mixture's mean and covariance E[x x^T] - m m^T, which the
    kernel forms as means + beta r u and covariance - kappa u u^T along u = P[:, 0]."""
    a = np.array([[0.6, 0.1, 0.2], [0.3, 0.9, 0.0], [0.1, 0.4, 0.5]])
    P = a @ a.T
    r, var_in, var_out = 0.8, 0.05, 3.0
    H = np.array([[1.0, 0.0, 0.0]])
    def kalman(var):
        K = P @ H.T / (H @ P @ H.T + var)
        return (K * r).ravel(), (np.eye(3) - K @ H) @ P
    (m_in, P_in), (m_out, P_out) = kalman(var_in), kalman(var_out)
    u = P[:, 0]
    for rho in (1.0, 0.7, 0.2, 0.0):
        m = rho * m_in + (1 - rho) * m_out
        second = rho * (P_in + np.outer(m_in, m_in)) + (1 - rho) * (P_out + np.outer(m_out, m_out))
        want = second - np.outer(m, m)
        beta, kappa = mixture_gain(r, rho, P[0, 0], var_in, var_out)
        np.testing.assert_allclose(beta * r * u, m, rtol=1e-12)
        np.testing.assert_allclose(P - kappa * np.outer(u, u), want, rtol=1e-12, atol=1e-15)
    # rho = 1 is exactly the Gaussian update (the fixed filter's arithmetic)
    beta, kappa = mixture_gain(r, 1.0, P[0, 0], var_in, var_out)
    assert beta == kappa == 1.0 / (P[0, 0] + var_in)


def test_predict_cov_is_f_p_f_transposed_plus_q():
    """One model step of a synergy's (z, s, d) covariance against NumPy's F P F^T + Q."""
    a = np.array([[0.6, 0.1, 0.2], [0.3, 0.9, 0.0], [0.1, 0.4, 0.5]])
    P = a @ a.T
    dt, dec, b, q_s, q_d = 0.01, 0.93, 0.9, 0.02, 0.003
    F = np.array([[1.0, dt, 0.0], [0.0, dec, 0.0], [0.0, dt, b]])
    want = F @ P @ F.T + np.diag([0.0, q_s, q_d])
    c = P[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]].copy()  # zz zs zd ss sd dd
    predict_cov(c, dt, dec, b, q_s, q_d)
    np.testing.assert_allclose(c, want[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]], rtol=1e-13)


def test_cholesky_psd_factors_definite_and_singular_covariances():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((6, 6))
    cov = a @ a.T + 0.1 * np.eye(6)
    out = np.empty((6, 6))
    cholesky_psd(cov, out)
    np.testing.assert_allclose(out, np.linalg.cholesky(cov), rtol=1e-12, atol=1e-12)
    cov[2, :] = cov[:, 2] = 0.0  # a parameter that is not learned has no variance
    cholesky_psd(cov, out)
    np.testing.assert_allclose(out @ out.T, cov, atol=1e-12)
    assert np.all(out[:, 2] == 0)


def test_liu_west_move_keeps_the_weighted_clouds_mean_and_covariance():
    """A skewed, correlated, weighted cloud: after resampling and the move, the new cloud's
    plain mean and covariance equal the old cloud's weighted ones (numpy), while every value is
    refreshed; the shrinkage alone (no move) would lose variance."""
    rng = np.random.default_rng(3)
    n = 200_000
    base = rng.standard_normal((n, 6))
    theta = np.column_stack([base[:, 0], 0.5 * base[:, 0] + base[:, 1], np.exp(0.5 * base[:, 2]),
                             base[:, 3] ** 2, -2 + 0.1 * base[:, 4], np.zeros(n) + 1.5])
    w = np.exp(0.4 * base[:, 0] - 0.3 * base[:, 3])
    w /= w.sum()
    m_want = w @ theta
    c_want = ((theta - m_want) * w[:, None]).T @ (theta - m_want)
    mean, cov, chol = np.empty(6), np.empty((6, 6)), np.empty((6, 6))
    weighted_theta_stats(theta, w, mean, cov)
    np.testing.assert_allclose(mean, m_want, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(cov, c_want, rtol=1e-9, atol=1e-12)
    cholesky_psd(cov, chol)
    idx = np.empty(n, dtype=np.int64)
    systematic_indices(w, 0.37, idx)
    state = np.empty(4, dtype=np.uint64)
    seed_state(11, state)
    new = np.empty_like(theta)
    shrink = (3 * 0.95 - 1) / (2 * 0.95)
    liu_west_move(theta, idx, mean, chol, shrink, state, new)
    sd = np.sqrt(np.diag(c_want))
    se = sd / np.sqrt(n)
    assert np.all(np.abs(new.mean(axis=0) - m_want) <= 5 * se + 1e-12)
    got = np.cov(new.T)
    var_se = np.sqrt(2.0 / n) * np.diag(c_want) * 3  # skewed columns: wider than Gaussian
    assert np.all(np.abs(np.diag(got) - np.diag(c_want)) <= 5 * var_se + 1e-12)
    np.testing.assert_allclose(got[0, 1], c_want[0, 1], rtol=0.05)
    np.testing.assert_allclose(new[:, 5], 1.5, rtol=1e-12)  # a static value without spread stays
    assert np.mean(new[:, 0] == theta[idx, 0]) == 0, "the move refreshes every learned value"
    shrunk_only = shrink * theta[idx] + (1 - shrink) * m_want
    assert np.var(shrunk_only[:, 0]) < 0.95 * c_want[0, 0]


def test_the_command_law_cannot_see_the_gauge_only_learning_can():
    """(eta, W_hat, k_P, mu) and (c eta, W_hat / sqrt c, k_P / sqrt c, mu / c) move the cursor
    identically (the same noise, 300 steps); with learning on, the two part: only learning,
    whose fixed point is W itself, tells them apart."""
    rng = np.random.default_rng(8)
    W = rng.standard_normal((2, 4))
    D = np.array([1.3, 0.8, 0.5, 0.2])
    w0 = 0.4 * W + 0.1 * rng.standard_normal((2, 4))
    noise = rng.standard_normal((300, 2, 4)) * np.sqrt(D)
    c = 2.7

    def run(gamma, scale):
        p = np.array([gamma, 2.0 * scale, 3.0 / scale, 1.5 / np.sqrt(scale), 1.0, 0.3, 10.0, 0.01])
        x, w_hat, d, s = np.zeros(2), w0 / np.sqrt(scale), np.zeros(4), np.zeros(4)
        path = []
        for k in range(300):
            synergy_step(p, W, D, x, w_hat, d, s, np.array([0.5, -0.3]), noise[k, 0], noise[k, 1])
            path.append(np.concatenate([x, s]))
        return np.array(path)

    np.testing.assert_allclose(run(0.0, c), run(0.0, 1.0), rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(run(0.5, c) - run(0.5, 1.0))) > 1e-4


def test_a_resampling_moves_w_hat_along_the_gauge_with_eta():
    """After a resampling without roughening, every particle's sqrt(eta) W_hat (what the
    command law sees) is its ancestor's, while eta itself took its Liu-West move."""
    rng = np.random.default_rng(2)
    n = 400
    w_hat = rng.standard_normal((n, 2, 4))
    theta = np.log(WRONG.as_array()[:6]) + rng.standard_normal((n, 6)) * [1.0, 0.5, 0.3, 0.3, 0.2, 0.5]
    logw = rng.standard_normal(n)
    fixed = WRONG.as_array()
    pe = np.empty((n, 8))
    natural_params(theta, fixed, pe)
    old_w, old_theta = w_hat.copy(), theta.copy()
    cols = [np.zeros((n, 4)) for _ in range(3)] + [np.zeros((n, 4, 6))]  # s, d, z and the covariances
    st = (w_hat, *cols, theta, pe)
    work = (*(np.empty_like(a) for a in (w_hat, *cols, theta)), np.empty(8), np.empty(8), np.empty(6),
            np.empty((6, 6)), np.empty((6, 6)))
    idx = np.empty(n, dtype=np.int64)
    state = np.empty(4, dtype=np.uint64)
    seed_state(4, state)
    coadapt_kernels._resample(st, logw, np.empty(n), idx, work, state, 0.0, 0.0, 0.9, np.zeros(6), 0.0, False, fixed, np.ones(4))
    eta = coadapt_kernels.ETA
    np.testing.assert_allclose(np.sqrt(pe[:, eta])[:, None, None] * w_hat,
                               np.sqrt(np.exp(old_theta[idx, eta]))[:, None, None] * old_w[idx], rtol=1e-12)
    assert np.all(theta[:, eta] != old_theta[idx, eta]), "eta took its move"
    np.testing.assert_allclose(pe[:, eta], np.exp(theta[:, eta]), rtol=1e-15)


def _resampled_with_kp_gauge(w_hat, D, seed):
    """A cloud (n x 2 x 4 W_hat, parameters spread around WRONG, random weights) after one
    resampling without roughening with the k_P gauge on: (old W_hat, old theta, normalised old
    weights, ancestors, new W_hat, new theta)."""
    rng = np.random.default_rng(seed)
    n = len(w_hat)
    theta = np.log(WRONG.as_array()[:6]) + rng.standard_normal((n, 6)) * [1.0, 0.5, 0.3, 0.3, 0.2, 0.5]
    logw = rng.standard_normal(n)
    weights = np.exp(logw - logw.max()) / np.exp(logw - logw.max()).sum()
    fixed = WRONG.as_array()
    pe = np.empty((n, 8))
    natural_params(theta, fixed, pe)
    old_w, old_theta = w_hat.copy(), theta.copy()
    cols = [np.zeros((n, 4)) for _ in range(3)] + [np.zeros((n, 4, 6))]
    work = (*(np.empty_like(a) for a in (w_hat, *cols, theta)), np.empty(8), np.empty(8), np.empty(6),
            np.empty((6, 6)), np.empty((6, 6)))
    idx = np.empty(n, dtype=np.int64)
    state = np.empty(4, dtype=np.uint64)
    seed_state(4, state)
    coadapt_kernels._resample((w_hat, *cols, theta, pe), logw, np.empty(n), idx, work, state, 0.0, 0.0, 0.9,
                              np.zeros(6), 0.0, True, fixed, D)
    return old_w, old_theta, weights, idx, w_hat, theta


D_TEST = np.array([0.5, 1.0, 2.0, 4.0])


def test_while_w_hat_is_small_a_resampling_keeps_the_feedback_term_along_the_kp_gauge():
    """A cloud whose W_hat is near zero (the quadratic term D W_hat^T W_hat nothing against
    mu): after a resampling every particle's eta k_P W_hat, the command law's feedback term, is
    its ancestor's, while eta and k_P took their moves; sqrt(eta) W_hat is not kept (that would
    be the eta gauge alone)."""
    w_hat = 1e-5 * np.random.default_rng(3).standard_normal((400, 2, 4))
    old_w, old_theta, _, idx, new_w, theta = _resampled_with_kp_gauge(w_hat, D_TEST, 3)
    eta, k_p = coadapt_kernels.ETA, coadapt_kernels.K_P
    feedback = np.exp(theta[:, eta] + theta[:, k_p])[:, None, None] * new_w
    np.testing.assert_allclose(feedback, np.exp(old_theta[idx, eta] + old_theta[idx, k_p])[:, None, None]
                               * old_w[idx], rtol=1e-9)
    assert np.all(theta[:, k_p] != old_theta[idx, k_p]), "k_P took its move"
    seen = np.sqrt(np.exp(theta[:, eta]))[:, None, None] * new_w
    assert np.median(np.abs(seen / (np.sqrt(np.exp(old_theta[idx, eta]))[:, None, None] * old_w[idx]) - 1)) > 0.05


def _share(r):
    """The k_P gauge's share for the cloud's mean r = q / (mu + q), by its formula."""
    return np.clip((1 - 2 * r) / ((1 - 2 * r) ** 2 + 4 * r ** 2), 0.0, 1.0)


@pytest.mark.parametrize("log_size, share", [((-6.0, -2.0), "all"), ((-1.5, 0.0), "part"), ((0.5, 2.0), "none")])
def test_the_kp_gauge_share_comes_from_the_cloud_and_fades_as_the_quadratic_term_outgrows_mu(log_size, share):
    """Clouds of small, middling and large W_hat: the kernel's move of W_hat against NumPy,
    log(W_hat / W_hat,ancestor) = -(eta's move) / 2 + f log b, log b the part of k_P's move the
    eta gauge does not explain and f = _share(r) for the cloud's weighted mean r of
    q / (mu + q), q = max_j D_j (W^T W)_jj; a cloud of large W_hat (r > 1/2) follows the eta
    gauge alone, sqrt(eta) W_hat kept exactly."""
    rng = np.random.default_rng(5)
    n = 400
    w_hat = rng.standard_normal((n, 2, 4)) * np.exp(rng.uniform(*log_size, n))[:, None, None]
    old_w, old_theta, weights, idx, new_w, theta = _resampled_with_kp_gauge(w_hat, D_TEST, 5)
    eta, mu, k_p = coadapt_kernels.ETA, coadapt_kernels.MU, coadapt_kernels.K_P
    q = np.max(D_TEST * np.sum(old_w ** 2, axis=1), axis=1)
    r = np.sum(weights * q / (np.exp(old_theta[:, mu]) + q))
    f = _share(r)
    d_eta = theta[:, eta] - old_theta[idx, eta]
    log_b = old_theta[idx, k_p] - 0.5 * d_eta - theta[:, k_p]
    after_eta = old_w[idx] * np.exp(-0.5 * d_eta)[:, None, None]
    np.testing.assert_allclose(new_w, after_eta * np.exp(f * log_b)[:, None, None], rtol=1e-12)
    assert {"all": f == 1.0, "part": 0.0 < f < 1.0, "none": f == 0.0 and r > 0.5}[share], (r, f)
    if share == "none":
        np.testing.assert_allclose(np.sqrt(np.exp(theta[:, eta]))[:, None, None] * new_w,
                                   np.sqrt(np.exp(old_theta[idx, eta]))[:, None, None] * old_w[idx], rtol=1e-12)


def test_the_kp_gauge_share_least_changes_the_gain_and_the_rate():
    """The share's formula against a numerical minimisation: for k_P -> k_P / b and
    W_hat -> b^f W_hat the first-order changes of log gain and log rate per log b are
    f (1 - 2 r) - 1 and 2 f r; f in [0, 1] minimising the sum of their squares is _share(r),
    which the kernel's kp_gauge_share computes from a cloud of one W_hat."""
    from scipy.optimize import minimize_scalar
    for r in (0.0, 0.1, 0.3, 0.45, 0.6, 0.9):
        best = minimize_scalar(lambda f: (f * (1 - 2 * r) - 1) ** 2 + (2 * f * r) ** 2, bounds=(0, 1),
                               method="bounded", options={"xatol": 1e-10}).x
        assert abs(best - _share(r)) < 1e-6, r
    mu = WRONG.mu
    for scale in (0.01, 0.3, 1.0, 3.0):
        w = scale * np.ones((1, 2, 4))
        pe = np.tile(WRONG.as_array(), (1, 1))
        q = np.max(D_TEST * 2 * scale ** 2)
        got = coadapt_kernels.kp_gauge_share(w, pe, np.ones(1), D_TEST)
        assert got == pytest.approx(_share(q / (mu + q)), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("fixed_drift, own_drift", [(0.0, 0.01), (0.05, 0.002), (0.05, 0.0)])
def test_the_trial_drift_is_the_coadapt_settings_own(session, fixed_drift, own_drift):
    """A cloud without spread at the model's parameters over a two-sample trial at rest: W_hat
    then spreads by CoadaptSettings.trial_drift per entry (one step of the model moves it by
    far less), whatever FilterSettings.trial_drift (the fixed filter's) says."""
    phi, W, C, _, _ = session
    own = ParamPrior(tuple(np.log(PARAMS.as_array()[:6])), (0.0,) * 6)
    settings = FilterSettings(n_particles=4000, prior="preset", prior_std=0.0, trial_drift=fixed_drift)
    f = CoadaptiveFilter(PARAMS, W_HAT0, phi, W, C, own, settings,
                         CoadaptSettings(spread_floor=0.0, trial_drift=own_drift), seed=2)
    q = np.tile(0.1 * np.ones(C.shape[1]), (2, 1))
    x = q @ C.T
    est = f.update(0, np.array([0.0, 0.01]), q, x, x[0].copy())
    assert est.resampled == 0
    w_hat, _, weights = f.params_cloud()
    sd = np.sqrt(np.einsum("p,prj->rj", weights, (w_hat - est.w_hat_mean) ** 2))
    np.testing.assert_allclose(sd, own_drift, rtol=0.06, atol=1e-9)


def test_expected_learning_is_the_mean_of_the_noisy_learning(session):
    """A participant at rest on the target learns only from the noise of d. The co-adapted
    filter (expected learning, a cloud without spread) moves W_hat as the mean of 20,000
    simulated noisy paths of W_hat' = -gamma (W_hat - W) d d^T does (numpy)."""
    phi, W, C, _, _ = session
    p = dataclasses.replace(PARAMS, sigma_q=0.6)
    own = ParamPrior(tuple(np.log(p.as_array()[:6])), (0.0,) * 6)
    still = FilterSettings(n_particles=50, prior="preset", prior_std=0.0, trial_drift=0.0)
    f = CoadaptiveFilter(p, W_HAT0, phi, W, C, own, still, CoadaptSettings(spread_floor=0.0, trial_drift=0.0), seed=1)
    T = 200
    q = np.tile(0.1 * np.ones(C.shape[1]), (T, 1))
    x = q @ C.T
    est = f.update(0, 0.01 * np.arange(T), q, x, x[0].copy())
    assert est.resampled == 0
    rng = np.random.default_rng(0)
    D = np.sum(phi ** 2, axis=1)
    w_hat = np.tile(W_HAT0, (20_000, 1, 1))
    d = np.zeros((20_000, 4))
    for _ in range(T - 1):  # the model steps between T samples
        err = w_hat - W
        wd = np.einsum("prj,pj->pr", err, d)
        w_hat = w_hat - 0.01 * p.gamma * wd[:, :, None] * d[:, None, :]
        d = d + 0.01 * (-p.a * d) + p.sigma_q * 0.1 * np.sqrt(D) * rng.standard_normal(d.shape)
    moved = w_hat.mean(axis=0) - W_HAT0
    se = w_hat.std(axis=0) / np.sqrt(len(w_hat))
    assert np.max(np.abs(moved)) > 20 * np.max(se), "the noise must move W_hat for the test to mean something"
    tolerance = 4 * np.max(se) + 0.02 * np.max(np.abs(moved))  # Monte Carlo error; gamma^2 terms
    np.testing.assert_allclose(est.w_hat_mean - W_HAT0, moved, atol=tolerance)


def test_the_learning_sees_d_as_the_kalman_filter_of_z_s_and_d_does(session):
    """d is a filter of the command s, so an observation that corrects s corrects d too, and
    W_hat learns from E[d d^T] = d d^T + P_dd. With W_hat's columns orthogonal (G diagonal, so
    the per-synergy covariance is exact), no drift and a learning rate small enough that W_hat
    stays put within the trial, one particle's change of W_hat equals -dt gamma (W_hat - W)
    times the sum over model steps of E[d d^T] from an independent NumPy Kalman filter of the
    12-state (z, s, d). Without the correction of d (its mean from the filtered s alone) the
    change is off by far more than the tolerance."""
    phi, W, C, data, _ = session
    t, q, x, target = data[3]
    D = np.sum(phi ** 2, axis=1)
    p = dataclasses.replace(PARAMS, gamma=1e-6).as_array()
    gamma, eta, mu, k_p, sigma_u, sigma_q, a, dt = p
    w0 = np.array([[0.8, 0.0, 0.0, 0.0], [0.0, -0.6, 0.0, 0.0]])
    sigma_rad = 0.003
    z_obs = q @ phi.T
    # the reference: the 12-state Kalman filter (z, s, d), means and covariance
    G = w0.T @ w0
    F = np.eye(12)
    F[0:4, 4:8] = dt * np.eye(4)
    F[4:8, 4:8] = np.eye(4) - dt * eta * (D[:, None] * G + mu * np.eye(4))
    F[8:12, 4:8] = dt * np.eye(4)
    F[8:12, 8:12] = (1 - a * dt) * np.eye(4)
    Q = np.zeros((12, 12))
    Q[4:8, 4:8] = np.diag(sigma_u ** 2 * dt * D)
    Q[8:12, 8:12] = np.diag(sigma_q ** 2 * dt * D)  # expected learning: d's noise in P_dd
    R = np.diag(sigma_rad ** 2 * D)

    def second_moment(correct_d):
        """Sum over model steps of E[d d^T] under the 12-state Kalman filter; with correct_d
        False the observations correct z and s only, d's mean is built from the filtered s."""
        m = np.concatenate([z_obs[0], np.zeros(8)])
        P = np.zeros((12, 12))
        P[0:4, 0:4] = R
        total = np.zeros((4, 4))
        rows = 12 if correct_d else 8
        for k in range(len(t)):
            e = target - x[max(k - 1, 0)]
            total += np.outer(m[8:], m[8:]) + P[8:, 8:]
            m = F @ m
            m[4:8] += dt * eta * k_p * D * (w0.T @ e)
            P = F @ P @ F.T + Q
            if k == 0:
                continue
            K = P[:, 0:4] @ np.linalg.inv(P[0:4, 0:4] + R)
            m[:rows] = m[:rows] + K[:rows] @ (z_obs[k] - m[0:4])
            P = P - K @ P[0:4, :]
        return total

    want = -dt * gamma * (w0 - W) @ second_moment(True)
    w_hat = w0[None].copy()
    coadapt_kernels.coadapt_trial(
        p, W, D, sigma_rad, 0.0, 1.0, np.ascontiguousarray(z_obs), np.ascontiguousarray(x), np.ones(len(t), np.int64),
        np.asarray(target, float), w_hat, np.log(p[None, :6]).copy(), np.zeros(1), np.uint64(1), 0.0, 0.0, 0.0, 0.0,
        0.9, np.zeros(6), 0.0, False, 0.0, w0.reshape(8), True, False, np.full(4, np.nan), np.zeros(1))
    got = w_hat[0] - w0
    np.testing.assert_allclose(got, want, rtol=1e-3, atol=1e-6 * np.abs(want).max())
    lagged = second_moment(False)
    assert np.max(np.abs(-dt * gamma * (w0 - W) @ lagged - want)) > 100 * np.max(np.abs(got - want))


@pytest.fixture(scope="module")
def session():
    return simulated_session(40)


def run(session, cls="coadapt", n=300, seed=5, trials=None, data=None, coadapt=CoadaptSettings()):
    phi, W, C, clean, _ = session
    data = data or clean
    if cls == "coadapt":
        f = CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=n), coadapt, seed=seed)
    else:
        f = ParticleFilter(WRONG, W_HAT0, phi, W, C, FilterSettings(n_particles=n), seed=seed)
    return f, [f.update(k, *data[k]) for k in range(trials or len(data))]


def test_without_spread_and_with_a_gaussian_likelihood_it_is_the_fixed_filter(session):
    """A prior without spread at the model's parameters, no move floor and no outlier component: the
    co-adapted kernel's per-particle covariances are all equal, and it computes what the
    fixed filter's kernel computes (its extra draws come after the fixed filter's at each
    sample, whose generator is seeded afresh)."""
    phi, W, C, data, _ = session
    own = ParamPrior(tuple(np.log(PARAMS.as_array()[:6])), (0.0,) * 6)
    co = CoadaptiveFilter(PARAMS, W_HAT0, phi, W, C, own, FilterSettings(n_particles=200),
                          CoadaptSettings(spread_floor=0.0, outlier_prob=0.0, expected_learning=False,
                                          start_trials=0, trial_drift=FilterSettings().trial_drift),
                          seed=3)
    fixed = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=200), seed=3)
    resampled = 0
    for k in range(8):
        a, b = co.update(k, *data[k]), fixed.update(k, *data[k])
        np.testing.assert_allclose(a.w_hat_mean, b.w_hat_mean, rtol=1e-9, atol=1e-12)
        assert a.fme_mean == pytest.approx(b.fme_mean, rel=1e-9) and a.resampled == b.resampled
        np.testing.assert_allclose(a.params_mean, PARAMS.as_array()[:6], rtol=1e-12)
        resampled += a.resampled
    assert resampled >= 1, "the resampling path (with its Liu-West move) must be exercised"


def test_coadaptation_tracks_a_participant_the_fixed_filter_gets_wrong(session):
    """The participant learns ten times faster than the filters' model says (gamma 0.5, not
    0.05): the fixed filter lags behind the learning, the co-adapted one learns gamma.

    Judged on the median of five seeds: one run's error is a random number (over 20 seeds the
    co-adapted RMSE ranges 0.03 to 0.17, median 0.05; the fixed filter's 0.16 to 0.19), and
    about one seed in ten does not find gamma within these 40 trials."""
    phi, W, C, data, truth = session
    slow = dataclasses.replace(PARAMS, gamma=0.05)
    prior = ParamPrior(tuple(np.log(slow.as_array()[:6])), (1.5, 0, 0, 0, 0, 0))
    g = PARAM_NAMES.index("gamma")
    assert truth[0] - truth[-1] > 0.2, "the learner must learn for the test to mean something"
    rmse = {"fixed": [], "co": []}
    gammas = []
    for seed in range(1, 6):
        fixed = ParticleFilter(slow, W_HAT0, phi, W, C, FilterSettings(n_particles=300), seed=seed)
        fixed = [fixed.update(k, *data[k]) for k in range(len(data))]
        f = CoadaptiveFilter(slow, W_HAT0, phi, W, C, prior, FilterSettings(n_particles=300), seed=seed)
        co = [f.update(k, *data[k]) for k in range(len(data))]
        for name, ests in (("fixed", fixed), ("co", co)):
            rmse[name].append(np.sqrt(np.mean((np.array([e.fme_mean for e in ests]) - truth) ** 2)))
        last = co[-1]
        assert last.params_mean.shape == (6,)
        tol = 1e-12 * last.params_mean
        assert np.all(last.params_lo <= last.params_mean + tol) and np.all(last.params_mean <= last.params_hi + tol)
        assert last.params_lo[g] < last.params_hi[g]
        gammas.append(last.params_mean[g])
    co, fixed = np.median(rmse["co"]), np.median(rmse["fixed"])
    assert co < 0.07 and co < 0.5 * fixed, rmse
    # gamma moved from the prior's 0.05 to within a factor 1.5 of the participant's 0.5
    assert PARAMS.gamma / 1.5 < np.median(gammas) < 1.5 * PARAMS.gamma, gammas


def test_spikes_and_dropouts_do_not_collapse_the_cloud(session):
    """Glove spikes (0.5 rad on every joint for one sample) and dropouts (NaN) in a few trials:
    the filter with an outlier component stays near the clean run's estimate; the Gaussian one does not."""
    phi, W, C, clean, truth = session
    rng = np.random.default_rng(4)
    dirty = []
    for t, q, x, target in clean:
        q = q.copy()
        for k in rng.choice(np.arange(5, len(q)), 3, replace=False):
            q[k] += 0.5 * rng.choice([-1, 1], q.shape[1])
        q[rng.integers(5, len(q) - 10):][:4] = np.nan
        dirty.append((t, q, x, target))
    fme = lambda ests: np.array([e.fme_mean for e in ests])  # noqa: E731
    err_robust, err_gauss, apart = [], [], []
    # the likelihood is under test, not what is learned: gamma alone, so that the first trials'
    # estimates do not move with the other parameters' learning
    t, gaussian = CoadaptSettings(learn=("gamma",)), CoadaptSettings(learn=("gamma",), outlier_prob=0.0)
    for seed in range(1, 6):  # one run's error is a random number: the median of five is judged
        _, ref = run(session, trials=20, seed=seed, coadapt=t)
        _, robust = run(session, trials=20, data=dirty, seed=seed, coadapt=t)
        _, gauss = run(session, trials=20, data=dirty, seed=seed, coadapt=gaussian)
        err_robust.append(np.sqrt(np.mean((fme(robust) - truth[:20]) ** 2)))
        err_gauss.append(np.sqrt(np.mean((fme(gauss) - truth[:20]) ** 2)))
        apart.append(np.max(np.abs(fme(robust) - fme(ref))))
        assert all(e.missing == 4 for e in robust)
        assert sum(e.outliers for e in robust) >= 3 * 20 * 0.9
    # the largest distance from the clean run's estimate: median 0.03 over 10 seeds, at most 0.105
    assert np.median(apart) < 0.05 and max(apart) < 0.15, apart
    err_robust, err_gauss = np.median(err_robust), np.median(err_gauss)
    assert err_robust < 0.08, err_robust  # 0.03 to 0.09 over 20 seeds, median 0.06
    assert err_gauss > 1.5 * err_robust, (err_gauss, err_robust)


def test_on_clean_samples_the_likelihood_does_not_bias_the_command_noise(session):
    """sigma_u, learned alone from a prior centred on the truth (the others at the truth), is
    the parameter the samples fix most sharply. With the outlier mixture its posterior mean
    after 20 clean trials is within 2 % of the truth and its 90 % band holds it, for each of
    three seeds. (The Student-t likelihood with 4 degrees of freedom used before put it 5 to 7 %
    off, outside its band: benchmarks/coadapt_trace.py --learn sigma_u, docs/estimation.md.)"""
    phi, W, C, data, _ = session
    s_u = PARAM_NAMES.index("sigma_u")
    centred = ParamPrior(tuple(np.log(PARAMS.as_array()[:6])), (0.0, 0.0, 0.0, 0.0, 0.3, 0.0))
    for seed in (1, 2, 3):
        f = CoadaptiveFilter(PARAMS, W_HAT0, phi, W, C, centred, FilterSettings(n_particles=1000),
                             CoadaptSettings(learn=("sigma_u",)), seed=seed)
        est = [f.update(k, *data[k]) for k in range(20)][-1]
        assert abs(est.params_mean[s_u] / PARAMS.sigma_u - 1) < 0.02, (seed, est.params_mean[s_u])
        assert est.params_lo[s_u] <= PARAMS.sigma_u <= est.params_hi[s_u], (seed, est.params_lo, est.params_hi)


def test_repeats_for_a_seed_and_a_checkpoint_continues_exactly(session):
    f, full = run(session, trials=6)
    f3, _ = run(session, trials=3)
    state = f3.checkpoint()
    assert state["log_params"].shape == (300, 6)
    phi, W, C, data, _ = session
    fresh = CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=300), seed=5)
    fresh.restore(state)
    rest = [fresh.update(k, *data[k]) for k in range(3, 6)]
    np.testing.assert_array_equal(rest[-1].w_hat_mean, full[-1].w_hat_mean)
    np.testing.assert_array_equal(rest[-1].params_mean, full[-1].params_mean)
    _, other = run(session, trials=3, seed=6)
    assert not np.array_equal(other[-1].params_mean, full[2].params_mean)
    w_hat, params, weights = fresh.params_cloud()
    assert params.shape == (300, 6) and weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(weights @ params, rest[-1].params_mean)


def test_the_gauge_floor_widens_the_move_along_the_gauge_alone():
    """A covariance narrow along the gauge (eta up by c, mu down by c, k_P down by sqrt c) gets
    exactly floor^2 there; every direction orthogonal to the gauge keeps its variance; a wide
    one, or floor 0, is left as it is. Checked with NumPy's projections."""
    rng = np.random.default_rng(5)
    u = np.array([0.0, 1.0, -1.0, -0.5, 0.0, 0.0]) / 1.5
    ortho = np.linalg.svd(u[None, :])[2][1:]  # 5 unit directions orthogonal to u
    basis = np.vstack([u, ortho])
    lower = np.tril(rng.standard_normal((6, 6)) * 0.1)
    lower[0, 0] = 0.01  # 0.01 SD along the gauge, correlated with the other directions
    cov = basis.T @ lower @ lower.T @ basis
    out = cov.copy()
    floor_along_gauge(out, 0.2)
    assert u @ cov @ u == pytest.approx(1e-4, rel=1e-9)
    assert u @ out @ u == pytest.approx(0.04, rel=1e-12)
    np.testing.assert_allclose(ortho @ out @ ortho.T, ortho @ cov @ ortho.T, atol=1e-15)
    for floor in (0.0, 0.005):
        same = cov.copy()
        floor_along_gauge(same, floor)
        np.testing.assert_array_equal(same, cov)
    assert CoadaptSettings(gauge_floor=0.2).gauge_spread == 0.2
    assert CoadaptSettings(gauge_floor=0.2, learn=("gamma", "eta", "mu")).gauge_spread == 0.0
    with pytest.raises(EstimatorError, match="gauge_floor"):
        CoadaptSettings(gauge_floor=-0.1)


def test_parameters_not_learned_stay_at_the_models_values_and_bad_settings_raise(session):
    _, ests = run(session, trials=3, coadapt=CoadaptSettings(learn=("gamma", "k_P")))
    for name in ("eta", "mu", "sigma_u", "sigma_q"):
        a = PARAM_NAMES.index(name)
        assert ests[-1].params_lo[a] == pytest.approx(WRONG.as_array()[a])
        assert ests[-1].params_hi[a] == pytest.approx(WRONG.as_array()[a])
    assert ests[-1].params_hi[0] > ests[-1].params_lo[0]
    with pytest.raises(EstimatorError, match="learn"):
        CoadaptSettings(learn=("gamma", "alpha"))
    with pytest.raises(EstimatorError, match="discount"):
        CoadaptSettings(discount=0.2)
    with pytest.raises(EstimatorError, match="outlier_prob"):
        CoadaptSettings(outlier_prob=0.7)
    with pytest.raises(EstimatorError, match="outlier_rad"):
        CoadaptSettings(outlier_rad=0.0)
    with pytest.raises(EstimatorError, match="trial_drift"):
        CoadaptSettings(trial_drift=-0.001)
    f, _ = run(session, "fixed", trials=1)
    co, _ = run(session, trials=1)
    with pytest.raises(EstimatorError, match="coadapt = false"):
        co.restore(f.checkpoint())


def test_population_prior_is_the_spread_of_the_fits():
    fits = [HMLParams(0.1, 3, 2, 1.3, 0.9, 0.1), HMLParams(0.01, 1, 4, 2, 1.1, 0.5), PARAMS,
            HMLParams(0.05, 2, 2.5, 1.0, 1.0, 0.3)]
    prior = ParamPrior.population(fits, shrink=0.2)
    logs = np.log([f.as_array()[:6] for f in fits])
    np.testing.assert_allclose(prior.log_mean, logs.mean(axis=0))
    np.testing.assert_allclose(prior.log_sd, logs.std(axis=0, ddof=1))
    # the correlation of the logarithms, shrunk towards independence, by hand
    sd = logs.std(axis=0, ddof=1)
    dev = (logs - logs.mean(axis=0)) / sd
    r = dev.T @ dev / (len(fits) - 1)
    np.testing.assert_allclose(prior.log_corr, 0.8 * r + 0.2 * np.eye(6), atol=1e-12)
    # drawn: the samples have that spread (200 000 draws: SDs within 1 %, correlations 0.01)
    x = prior.sample(200_000, np.random.default_rng(3))
    np.testing.assert_allclose(x.std(axis=0), sd, rtol=0.01)
    np.testing.assert_allclose(np.corrcoef(x.T), 0.8 * r + 0.2 * np.eye(6), atol=0.01)
    assert ParamPrior.population(fits, shrink=1.0).log_corr is None
    with pytest.raises(EstimatorError):
        ParamPrior.population(fits[:1])
    with pytest.raises(EstimatorError, match="shrinkage"):
        ParamPrior.population(fits, shrink=0.0)


def test_a_prior_widened_along_the_gauge_spreads_there_given_the_rest_and_nowhere_else():
    fits = [HMLParams(0.1, 3, 2, 1.3, 0.9, 0.1), HMLParams(0.01, 1, 4, 2, 1.1, 0.5), PARAMS,
            HMLParams(0.05, 2, 2.5, 1.0, 1.0, 0.3), HMLParams(0.2, 2.5, 3.5, 1.5, 0.8, 0.05),
            HMLParams(0.02, 1.5, 3, 2.2, 1.2, 0.2), HMLParams(0.08, 4, 2.2, 1.1, 0.95, 0.15)]
    prior = ParamPrior.population(fits)
    u = coadapt_kernels.GAUGE
    q = np.linalg.svd(u[None, :])[2][1:].T  # an orthonormal basis of the five other directions

    def conditional_var(cov):  # Var(u.x | q^T x): the Schur complement
        return u @ cov @ u - u @ cov @ q @ np.linalg.solve(q.T @ cov @ q, q.T @ cov @ u)

    before = prior.covariance()
    wide = prior.widened_along_gauge(0.6)
    after = wide.covariance()
    assert conditional_var(before) < 0.6 ** 2
    np.testing.assert_allclose(conditional_var(after), 0.6 ** 2, rtol=1e-9)
    np.testing.assert_allclose(q.T @ after @ q, q.T @ before @ q, atol=1e-12)  # the rest untouched
    np.testing.assert_allclose(after @ q, before @ q, atol=1e-12)
    np.testing.assert_array_equal(wide.log_mean, prior.log_mean)
    x = wide.sample(200_000, np.random.default_rng(5))  # and its draws have that covariance
    np.testing.assert_allclose(np.cov(x.T), after, atol=0.02 * np.abs(after).max())
    # a prior that is already that wide is left as it was
    np.testing.assert_allclose(wide.widened_along_gauge(0.3).covariance(), after, atol=1e-12)
    flat = ParamPrior(prior.log_mean, (0.5, 0.5, 0.0, 0.5, 0.5, 0.5))
    with pytest.raises(EstimatorError, match="spread in every parameter"):
        flat.widened_along_gauge(0.4)


def test_a_prior_correlation_that_is_no_correlation_is_refused():
    m, s = tuple(np.log(PARAMS.as_array()[:6])), (0.5,) * 6
    bad = np.eye(6)
    bad[0, 1] = bad[1, 0] = 1.5  # not positive definite
    for corr in (bad, np.eye(5), np.full((6, 6), np.nan), 2 * np.eye(6)):
        with pytest.raises(EstimatorError, match="correlation matrix"):
            ParamPrior(m, s, tuple(map(tuple, corr)))
    # a parameter every fit shares stays at its value and uncorrelated
    fits = [HMLParams(0.1, 3, 2, 1.3, 0.9, 0.1), HMLParams(0.01, 1, 4, 2, 0.9, 0.5),
            HMLParams(0.05, 2, 2.5, 1.0, 0.9, 0.3)]
    prior = ParamPrior.population(fits)
    x = prior.sample(1000, np.random.default_rng(4))
    np.testing.assert_allclose(x[:, 4], np.log(0.9))
    assert np.all(np.isfinite(x))


def test_every_coadapt_kernel_is_compiled_nogil_and_cached():
    import inspect

    from numba.core.registry import CPUDispatcher

    import core.filter.coadapt_kernels as mod

    for name, obj in vars(mod).items():
        if inspect.isfunction(obj) and obj.__module__ == mod.__name__:
            raise AssertionError(f"{name} is not compiled")
        if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == mod.__name__:
            assert obj.targetoptions.get("nogil") and obj._cache.__class__.__name__ != "NullCache", name


def test_islands_are_independent_filters_pooled_with_equal_mass(session):
    """A cloud of 600 particles with island_size 200 is three filters: island 0 evolves exactly as a
    one-island filter of its own 200 particles would (the other islands' weights never reach it),
    and the pooled estimate gives each island a third of the mass, however unequal their
    likelihoods. Islands drawn from the same prior are none of them lost: the default
    lost-island test replaces none."""
    phi, W, C, data, _ = session
    pooled = CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=600),
                              CoadaptSettings(island_size=200), seed=4)
    alone = CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=200),
                             CoadaptSettings(island_size=0), seed=4)
    assert [(s.start, s.stop) for s in pooled.islands] == [(0, 200), (200, 400), (400, 600)]
    first = pooled.islands[0]
    alone._w_hat, alone._theta = pooled._w_hat[first].copy(), pooled._theta[first].copy()
    for k in range(6):
        est = pooled.update(k, *data[k])
        alone.update(k, *data[k])
        np.testing.assert_array_equal(pooled._w_hat[first], alone._w_hat)
        np.testing.assert_array_equal(pooled._theta[first], alone._theta)
        w_hat, _, weights = pooled.params_cloud()
        np.testing.assert_allclose([weights[s].sum() for s in pooled.islands], 1 / 3, rtol=1e-12)
        # the pool's FME mean is the mean of the three islands' own weighted means
        f = np.empty(600)
        fme_cloud(w_hat, pooled.W, pooled.D, pooled.rrt, pooled.c_norm, f)
        own = [np.exp(pooled._logw[s] - pooled._logw[s].max()) for s in pooled.islands]
        means = [o @ f[s] / o.sum() for o, s in zip(own, pooled.islands)]
        assert est.fme_mean == pytest.approx(np.mean(means), rel=1e-12)
        # the pool's ESS is that of the equal-mass pool: 9 / sum(1 / ESS_i) for three islands
        ess = [o.sum() ** 2 / (o ** 2).sum() for o in own]
        assert est.ess == pytest.approx(9 / np.sum(1 / np.array(ess)), rel=1e-9)
    assert pooled.replaced == []


def _trial_evidence(f, trial, w_hat, theta, resample_below, g=np.full(4, np.nan)):
    """The co-adapted kernel's log evidence for one trial of ``f``'s session from the cloud
    (w_hat, theta) with equal weights, no drift, roughening, move floor or gauge move:
    ``log_norm + logsumexp(logw_end) - log N``, and how many resamplings the trial made."""
    x, z_obs, steps = f.obs
    logw, log_norm = np.zeros(len(w_hat)), np.zeros(1)
    n_res, *_ = coadapt_kernels.coadapt_trial(
        f._p, f.W, f.D, f.settings.sigma_rad, 0.01, 1.0, z_obs, x, steps, f.target, w_hat, theta, logw,
        np.uint64(trial), 0.0, resample_below, 0.0, 0.0, 1.0, np.zeros(6), 0.0, False, 0.0, w_hat[0].reshape(8),
        True, True, g, log_norm)
    return log_norm[0] + np.logaddexp.reduce(logw) - np.log(len(w_hat)), n_res


@pytest.fixture
def one_trial(session):
    """A co-adapted filter holding trial 3's samples (``obs``) and target, for kernel calls."""
    phi, W, C, data, _ = session
    f = CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=2), seed=1)
    t, q, x, target = data[3]
    f.obs, f.target = f.observations(3, t, q, x), np.asarray(target, float)
    return f


def test_the_trial_evidence_is_each_particle_s_likelihood_mixed_with_equal_weight(one_trial):
    """Without resampling, the cloud's evidence is log mean_i exp(l_i) of the particles' own log
    likelihoods, each computed by a cloud of that particle alone (G given, so that a particle's
    likelihood depends on its own values only)."""
    rng = np.random.default_rng(2)
    n = 30
    w_hat = W_HAT0[None] + 0.05 * rng.standard_normal((n, 2, 4))
    theta = PRIOR.sample(n, rng)
    g = WRONG.eta * np.diag(W_HAT0.T @ W_HAT0)
    alone = [_trial_evidence(one_trial, 3, w_hat[i:i + 1].copy(), theta[i:i + 1].copy(), 0.0, g)[0]
             for i in range(n)]
    cloud, _ = _trial_evidence(one_trial, 3, w_hat.copy(), theta.copy(), 0.0, g)
    assert cloud == pytest.approx(np.logaddexp.reduce(alone) - np.log(n), abs=1e-8)
    assert np.ptp(alone) > 1.0  # the particles do differ, so the mixture is not one of them


def test_resampling_keeps_the_trial_evidence(one_trial):
    """A cloud of 400 around one W_hat (SD 0.01 per entry), resampled at every sample (ESS at
    most 400 < 401), estimates the evidence of the same cloud never resampled to within 1 nat
    (Monte Carlo error; measured 0.1 to 0.3): each resampling's log mean weight enters the
    normaliser before the weights are reset. Without that term the estimate is about 28
    nats too high."""
    rng = np.random.default_rng(5)
    w_hat = W_HAT0[None] + 0.01 * rng.standard_normal((400, 2, 4))
    theta = np.repeat(np.log(WRONG.as_array()[None, :6]), 400, axis=0)
    never, none = _trial_evidence(one_trial, 3, w_hat.copy(), theta.copy(), 0.0)
    resampled, n_res = _trial_evidence(one_trial, 10, w_hat, theta, 401.0)
    assert none == 0 and n_res == len(one_trial.obs[0]) - 1  # every sample but the first, which sets z
    assert resampled == pytest.approx(never, abs=1.0)


def test_log_mean_weight_matches_numpy():
    logw = np.array([-3.0, 0.0, -np.inf, -0.5])
    assert coadapt_kernels.log_mean_weight(logw) == pytest.approx(np.log(np.mean(np.exp(logw))), rel=1e-14)
    assert coadapt_kernels.log_mean_weight(np.full(3, -np.inf)) == -np.inf


def test_the_lost_island_test_sums_each_island_s_deficit_over_its_window(session):
    """The rule alone, on given evidences (nats): an island 200 behind the median in each of two
    trials is lost at the second (window 2, threshold 250), not the first; its arrays become
    the source island's and it inherits that island's window; an island without weight (NaN
    evidence) is lost at once; with no finite evidence nothing happens."""
    phi, W, C, _, _ = session
    f = CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=30),
                         CoadaptSettings(island_size=10, lost_island_nats=250.0, lost_island_trials=2), seed=1)
    w_hat, theta, logw = f._w_hat.copy(), f._theta.copy(), np.log(np.arange(1.0, 31.0))
    f.replace_lost_islands(0, np.array([10.0, 0.0, -200.0]), w_hat, theta, logw)
    assert f.replaced == []
    f.replace_lost_islands(1, np.array([0.0, 10.0, -200.0]), w_hat, theta, logw)
    (trial, island, source, behind), = f.replaced
    assert (trial, island, behind) == (1, 2, -400.0) and source in (0, 1)
    src = f.islands[source]
    np.testing.assert_array_equal(w_hat[20:], w_hat[src])
    np.testing.assert_array_equal(theta[20:], theta[src])
    np.testing.assert_array_equal(logw[20:], logw[src])
    assert [d[2] for d in f._deficits] == [d[source] for d in f._deficits]
    f.replace_lost_islands(2, np.array([0.0, np.nan, 1.0]), w_hat, theta, logw)
    assert f.replaced[-1][:2] == (2, 1)
    f.replace_lost_islands(3, np.full(3, np.nan), w_hat, theta, logw)
    assert len(f.replaced) == 2


def test_a_lost_island_is_replaced_by_a_copy_of_a_healthy_one(session):
    """Three islands of 200; island 2 starts with a motor noise sigma_u of 6 (the prior's centre
    is 1), so its evidence falls far behind the others' in every trial. With the test on (50
    nats over 2 trials) it is replaced in its first trials by a copy of island 0 or 1, and
    recorded; islands 0 and 1 evolve bit for bit as with the test off."""
    phi, W, C, data, _ = session
    make = lambda nats: CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR, FilterSettings(n_particles=600),  # noqa: E731
                                         CoadaptSettings(island_size=200, lost_island_nats=nats,
                                                         lost_island_trials=2), seed=4)
    on, off = make(50.0), make(0.0)
    bad = on.islands[2]
    for f in (on, off):
        f._theta[bad, PARAM_NAMES.index("sigma_u")] = np.log(6.0)
    for k in range(4):
        on.update(k, *data[k])
        off.update(k, *data[k])
        healthy = slice(0, 400)
        np.testing.assert_array_equal(on._w_hat[healthy], off._w_hat[healthy])
        np.testing.assert_array_equal(on._theta[healthy], off._theta[healthy])
    assert off.replaced == [] and len(on.replaced) >= 1
    trial, island, source, behind = on.replaced[0]
    assert island == 2 and source in (0, 1) and trial <= 2 and behind < -50.0
    # the copy took the healthy island's motor noise
    assert np.exp(np.median(on._theta[bad, PARAM_NAMES.index("sigma_u")])) < 3.0
    assert np.exp(np.median(off._theta[bad, PARAM_NAMES.index("sigma_u")])) > 3.0


def test_islands_side_by_side_give_the_same_bits(session):
    """parallel = true runs the islands on threads (and the runner's catch-up switches to that
    between trials): every estimate and the cloud are bit for bit those of one thread."""
    phi, W, C, data, _ = session
    make = lambda parallel: CoadaptiveFilter(WRONG, W_HAT0, phi, W, C, PRIOR,  # noqa: E731
                                             FilterSettings(n_particles=600, parallel=parallel),
                                             CoadaptSettings(island_size=200), seed=6)
    serial, threaded, switched = make(False), make(True), make(False)
    assert threaded._threads is not None and serial._threads is None
    for k in range(5):
        if k == 2:
            switched.use_all_cores()
        a, b, c = (f.update(k, *data[k]) for f in (serial, threaded, switched))
        for other in (b, c):
            assert (other.fme_mean, other.fme_lo, other.fme_hi) == (a.fme_mean, a.fme_lo, a.fme_hi)
            np.testing.assert_array_equal(other.params_mean, a.params_mean)
    for f in (threaded, switched):
        np.testing.assert_array_equal(f._w_hat, serial._w_hat)
        np.testing.assert_array_equal(f._theta, serial._theta)
        np.testing.assert_array_equal(f._logw, serial._logw)
