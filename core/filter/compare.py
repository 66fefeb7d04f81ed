"""The paper's consistency analysis of nonlinear filters (Appendix, "Choice of Nonlinear
Filter"): Monte Carlo runs of one game trial, each with a perturbed initial state, and the
distribution of the final W_hat errors of the EKF, the UKF and the particle filter.

Per run r: the learner (joint-space model, :func:`core.model.joint_step`, with glove noise)
starts the trial at the true W_hat ``w_true``; every filter starts at ``w_true + delta_r`` with
``delta_r ~ N(0, perturb^2)`` per entry and that covariance (the PF draws its cloud from it),
knowing s = d = 0 and z from the first observation; all use the same model (the synergy
reduction) and see the same samples. Error = Frobenius norm of W_hat_est - W_hat_true at the
trial's end (synergy-weight units), and the FME error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.calibration import Mapping
from core.filter.particle import FilterSettings, ParticleFilter
from core.game import TARGETS
from core.kalman import ExtendedKalmanFilter, UnscentedKalmanFilter
from core.model import HMLParams, fme, joint_step

FILTERS = ("EKF", "UKF", "PF")


@dataclass(frozen=True)
class ConsistencyResult:
    """``w_error[name]`` and ``fme_error[name]`` (runs,) per filter; ``initial_error`` (runs,)
    the perturbation's norm; ``w_true`` (2 x 4) the learner's W_hat at the trial start."""

    w_error: dict
    fme_error: dict
    initial_error: np.ndarray
    w_true: np.ndarray
    samples: int


def learner_trial(params: HMLParams, mapping: Mapping, w_hat, q0, target, samples, rng,
                  glove_noise_rad=0.003):
    """One trial of the joint-space learner from ``w_hat`` at posture ``q0``: measured joint
    angles (samples x n), the cursor shown (samples x 2) and the true W_hat at the end."""
    n = mapping.phi.shape[1]
    p = params.as_array()
    q = np.array(q0, dtype=float)
    w = np.array(w_hat, dtype=float)
    x = mapping.cursor(q)
    u = np.zeros(n)
    dq = np.zeros(n)
    qs = np.empty((samples, n))
    for k in range(samples):
        xi = rng.standard_normal(2 * n)
        joint_step(p, mapping.C, mapping.phi, mapping.W, x, w, dq, u, q, np.asarray(target, float), xi[:n], xi[n:])
        qs[k] = q + glove_noise_rad * rng.standard_normal(n)
    return qs, mapping.cursor(qs), w


def consistency_analysis(params: HMLParams, mapping: Mapping, w_true, runs=100, samples=300,
                         perturb=0.1, particles=1000, seed=0, sigma_rad=0.003) -> ConsistencyResult:
    """Run the analysis (see the module docstring). ``perturb`` in synergy-weight units."""
    W = mapping.W
    D = mapping.D
    errors = {k: np.empty(runs) for k in FILTERS}
    fme_err = {k: np.empty(runs) for k in FILTERS}
    init = np.empty(runs)
    w_cov = perturb ** 2 * np.eye(8)
    for r in range(runs):
        rng = np.random.default_rng(np.random.SeedSequence([seed, r]))
        target = TARGETS[[0, 1, 3][r % 3]]
        qs, xs, w_end = learner_trial(params, mapping, w_true, mapping.q_mean, target, samples, rng)
        delta = perturb * rng.standard_normal((2, 4))
        w0 = w_true + delta
        init[r] = np.linalg.norm(delta)
        z_obs = qs @ mapping.phi.T
        true_fme = fme(mapping.C, w_end, mapping.phi)
        for name, cls in (("EKF", ExtendedKalmanFilter), ("UKF", UnscentedKalmanFilter)):
            kf = cls(params, W, D, sigma_rad=sigma_rad)
            kf.start(w0, w_cov, z_obs[0])
            est = kf.run(z_obs, xs, target)
            errors[name][r] = np.linalg.norm(est - w_end) if np.all(np.isfinite(est)) else np.inf
            fme_err[name][r] = abs(fme(mapping.C, est, mapping.phi) - true_fme) if np.all(np.isfinite(est)) else np.inf
        pf = ParticleFilter(params, w0, mapping.phi, W, mapping.C,
                            FilterSettings(n_particles=particles, prior="preset", prior_std=perturb, trial_drift=0.0,
                                           sigma_rad=sigma_rad), seed=int(seed) * 1000 + r)
        est = pf.update(0, np.arange(samples) * params.dt, qs, xs, target)
        errors["PF"][r] = np.linalg.norm(est.w_hat_mean - w_end)
        fme_err["PF"][r] = abs(est.fme_mean - true_fme)
    return ConsistencyResult(errors, fme_err, init, np.asarray(w_true), samples)
