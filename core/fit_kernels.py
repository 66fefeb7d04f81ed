"""Kernels for fitting the HML model to recorded sessions: whole sessions of fixed-length
trials in the synergy reduction, with the fit's per-trial metrics.

A model trial lasts exactly as long as the participant's trial did (the paper's appendix: "the
duration of each trial of the HML model was consistent with the human experiment data"), so it
runs a fixed number of samples instead of stopping at capture. Within a trial the steps, the
noise draws and their order are those of :func:`core.rollout.synergy_trial` (the two agree
sample for sample until that one captures). W_hat carries over from trial to trial; the
cursor starts every trial where the participant's did, so that trajectories compare trial by
trial. Units: game units for the cursor, seconds for time (one sample per ``p[DT]``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from core.model import DT, ETA, MU, SIGMA_U, synergy_step
from core.random import normal, seed_state
from core.rollout import synergy_noise

#: |x| beyond this many game units (or a non-finite value) ends a rollout as diverged
DIVERGED = 1e4


def residual_factor(C: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """L (2 x 2, lower triangular) with L L^T = C P C^T, P the projector on the complement of
    Phi's row space: the cursor's share of the joint command outside the synergies.

    When C = W Phi exactly (our calibrations) L is zero. When it is not (the public data: C is
    about 41 % outside Phi's span), the part u_perp = P u of the joint command is, by the model,
    an Ornstein-Uhlenbeck process ``u_perp' = -eta mu u_perp + sigma_u P xi`` (the synergy terms
    do not reach it), and it moves the cursor by ``v = C u_perp``: a 2-D OU process
    ``v' = -eta mu v + sigma_u L zeta`` with zeta ~ N(0, I_2), exactly in distribution.
    """
    C = np.asarray(C, dtype=float)
    phi = np.asarray(phi, dtype=float)
    D = np.einsum("ij,ij->i", phi, phi)
    P = np.eye(phi.shape[1]) - phi.T @ (phi / D[:, None])
    M = C @ P @ C.T
    M = 0.5 * (M + M.T)
    vals, vecs = np.linalg.eigh(M)
    if vals.max() <= 1e-12 * max(float(np.sum(C * C)), 1e-300):
        return np.zeros((2, 2))
    return np.linalg.cholesky(M + 1e-15 * np.eye(2) * vals.max())


@njit(cache=True, nogil=True)
def fixed_trial(p, W, D, x, w_hat, target, seed, n_samples, xs_out, L):
    """One trial of exactly ``n_samples`` samples, in place on ``x`` (2) and ``w_hat`` (2 x 4).

    ``xs_out[:n_samples]`` receives the cursor at each sample (the first is the start). ``L``
    (2 x 2, :func:`residual_factor`) adds the cursor motion of the joint command outside the
    synergies; when it is zero no extra noise is drawn. Returns False when the state diverged
    (the rest of ``xs_out`` is then undefined).
    """
    state = np.empty(4, dtype=np.uint64)
    seed_state(seed, state)
    d = np.zeros(4)
    s = np.zeros(4)
    sq_d = np.sqrt(D)
    nu_u = np.empty(4)
    nu_q = np.empty(4)
    residual = L[0, 0] != 0.0 or L[1, 0] != 0.0 or L[1, 1] != 0.0
    v0 = 0.0
    v1 = 0.0
    dt = p[DT]
    decay = p[ETA] * p[MU]
    amp = p[SIGMA_U] * np.sqrt(dt)
    for k in range(n_samples):
        xs_out[k, 0] = x[0]
        xs_out[k, 1] = x[1]
        if not (abs(x[0]) < DIVERGED and abs(x[1]) < DIVERGED):
            return False
        if k == n_samples - 1:
            break
        synergy_noise(state, sq_d, nu_u, nu_q)
        synergy_step(p, W, D, x, w_hat, d, s, target, nu_u, nu_q)
        if residual:
            z0 = normal(state)
            z1 = normal(state)
            x[0] += dt * v0
            x[1] += dt * v1
            n0 = amp * L[0, 0] * z0
            n1 = amp * (L[1, 0] * z0 + L[1, 1] * z1)
            v0 += -dt * decay * v0 + n0
            v1 += -dt * decay * v1 + n1
    for r in range(2):
        for i in range(4):
            if not abs(w_hat[r, i]) < DIVERGED:
                return False
    return True


@njit(cache=True, nogil=True)
def session_metrics(p, W, D, w_hat0, x0, starts, targets, n_samples, offsets, data_xs, re_sample,
                    seeds, re_out, sot_out, te_out, w_hat_out, carry_x, L):
    """Simulate a whole session of fixed-length trials and measure every trial.

    Per trial j (J trials): start cursor ``x0[j]``, previous target ``starts[j]``, target
    ``targets[j]``, ``n_samples[j]`` samples, noise seed ``seeds[j]``, residual factor ``L`` (see
    :func:`fixed_trial`); the participant's cursor
    resampled on the model's time grid is ``data_xs[offsets[j]:offsets[j] + n_samples[j]]``.
    With ``carry_x`` only the first trial starts at ``x0[0]`` and every later one where the
    model's previous trial ended (the authors' session code); otherwise each starts at ``x0[j]``.
    Writes RE (game units, at sample ``min(re_sample, n - 1)``), SoT (dimensionless) and TE
    (Frobenius norm of model minus data path, game units) of each trial, and W_hat after it
    into ``w_hat_out`` (J x 2 x 4). Returns the number of trials simulated: J, or the trial at
    which the state diverged (its metrics and the later ones are left untouched).
    """
    J = targets.shape[0]
    w_hat = w_hat0.copy()
    longest = 1
    for j in range(J):
        longest = max(longest, n_samples[j])
    xs = np.empty((longest, 2))
    x = np.empty(2)
    for j in range(J):
        n = n_samples[j]
        if j == 0 or not carry_x:
            x[0] = x0[j, 0]
            x[1] = x0[j, 1]
        else:
            x[0] = xs[n_samples[j - 1] - 1, 0]
            x[1] = xs[n_samples[j - 1] - 1, 1]
        if not fixed_trial(p, W, D, x, w_hat, targets[j], seeds[j], n, xs, L):
            return j
        k = min(re_sample, n - 1)
        re_out[j] = np.hypot(xs[k, 0] - targets[j, 0], xs[k, 1] - targets[j, 1])
        l0 = targets[j, 0] - starts[j, 0]
        l1 = targets[j, 1] - starts[j, 1]
        length = np.hypot(l0, l1)
        worst = 0.0
        te = 0.0
        off = offsets[j]
        for k in range(n):
            r0 = xs[k, 0] - starts[j, 0]
            r1 = xs[k, 1] - starts[j, 1]
            worst = max(worst, abs(r0 * l1 - r1 * l0))
            e0 = xs[k, 0] - data_xs[off + k, 0]
            e1 = xs[k, 1] - data_xs[off + k, 1]
            te += e0 * e0 + e1 * e1
        sot_out[j] = worst / (length * length)
        te_out[j] = np.sqrt(te)
        for r in range(2):
            for i in range(4):
                w_hat_out[j, r, i] = w_hat[r, i]
    return J
