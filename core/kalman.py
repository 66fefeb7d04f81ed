"""Extended and unscented Kalman filters over the same model as the particle filter (the
paper's Appendix compares the three).

State (20): ``[W_hat (8, row-major 2 x 4), d (4), s (4), z (4)]`` of the synergy reduction
(:mod:`core.model`; s = Phi u in rad/s, z = Phi q in rad). One prediction per 100 Hz sample is
:func:`core.model.synergy_step` without noise (plus ``z += dt s``), with the cursor shown to the
participant as an input; process noise ``Q = diag(q_w (8), sigma_q^2 dt D, sigma_u^2 dt D, 0)``.
Observation ``z_obs = z + N(0, sigma_rad^2 D)`` (linear, so both filters update with the Kalman
equations; the UKF differs in its prediction through sigma points).

EKF: Jacobian of the step (:func:`step_jacobian`, analytic, checked against finite differences
in the tests). UKF: scaled sigma points (van der Merwe) with alpha = 1, beta = 2, kappa = 0,
i.e. 2n + 1 points at +-sqrt(n) standard deviations and non-negative weights.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from core.errors import EstimatorError
from core.model import A, DT, ETA, GAMMA, K_P, MU, HMLParams, synergy_step

N_STATE = 20
W_SLICE = slice(0, 8)
D_SLICE = slice(8, 12)
S_SLICE = slice(12, 16)
Z_SLICE = slice(16, 20)


@njit(cache=True, nogil=True)
def propagate(p, W, D, X, cursor, target):
    """One noise-free model step of every row of ``X`` (m x 20), in place."""
    zero = np.zeros(4)
    x_tmp = np.empty(2)
    for i in range(X.shape[0]):
        row = X[i]
        for j in range(4):
            row[16 + j] += p[DT] * row[12 + j]
        x_tmp[0] = cursor[0]
        x_tmp[1] = cursor[1]
        w_hat = row[0:8].reshape((2, 4))
        synergy_step(p, W, D, x_tmp, w_hat, row[8:12], row[12:16], target, zero, zero)


@njit(cache=True, nogil=True)
def step_jacobian(p, W, D, state, cursor, target):
    """Jacobian (20 x 20) of :func:`propagate` at ``state`` (20)."""
    dt = p[DT]
    F = np.eye(20)
    w = state[0:8].reshape((2, 4))
    d = state[8:12]
    s = state[12:16]
    g = np.empty(2)
    wd = np.empty(2)
    for r in range(2):
        v = 0.0
        acc = 0.0
        for i in range(4):
            v += w[r, i] * s[i]
            acc += (w[r, i] - W[r, i]) * d[i]
        g[r] = v - p[K_P] * (target[r] - cursor[r])
        wd[r] = acc
    for r in range(2):
        for i in range(4):
            row = 4 * r + i
            for j in range(4):
                F[row, 4 * r + j] -= dt * p[GAMMA] * d[j] * d[i]
                F[row, 8 + j] = -dt * p[GAMMA] * (w[r, j] - W[r, j]) * d[i]
            F[row, 8 + i] -= dt * p[GAMMA] * wd[r]
    for i in range(4):
        F[8 + i, 8 + i] = 1.0 - dt * p[A]
        F[8 + i, 12 + i] = dt
        for r in range(2):
            for j in range(4):
                dij = 1.0 if i == j else 0.0
                F[12 + i, 4 * r + j] = -dt * p[ETA] * D[i] * (dij * g[r] + w[r, i] * s[j])
        for j in range(4):
            acc = 0.0
            for r in range(2):
                acc += w[r, i] * w[r, j]
            F[12 + i, 12 + j] = (1.0 - dt * p[ETA] * p[MU] if i == j else 0.0) - dt * p[ETA] * D[i] * acc
        F[16 + i, 12 + i] = dt
    return F


class _KalmanBase:
    """Shared parts: the model, noise covariances and the linear observation update.

    ``params``: the HML model; ``W`` (2 x 4) and ``D`` (4): the mapping in synergy space;
    ``sigma_rad``: glove noise SD per joint (rad); ``q_w``: process noise variance per step of
    each W_hat entry (synergy-weight units^2; 0 = the model's deterministic learning).
    """

    def __init__(self, params: HMLParams, W, D, sigma_rad: float = 0.003, q_w: float = 0.0):
        self.p = params.as_array()
        self.W = np.ascontiguousarray(W, dtype=float)
        self.D = np.ascontiguousarray(D, dtype=float)
        if self.W.shape != (2, 4) or self.D.shape != (4,) or np.any(self.D <= 0):
            raise EstimatorError("the Kalman filters need W (2 x 4) and D (4, > 0) of the mapping")
        dt = params.dt
        self.Q = np.diag(np.concatenate([np.full(8, q_w), params.sigma_q ** 2 * dt * self.D,
                                         params.sigma_u ** 2 * dt * self.D, np.zeros(4)]))
        self.R = np.diag(sigma_rad ** 2 * self.D)
        self.x = np.zeros(N_STATE)
        self.P = np.zeros((N_STATE, N_STATE))

    def start(self, w_hat0, w_cov, z0) -> None:
        """A trial's start: W_hat ~ N(w_hat0, w_cov (8 x 8)), d = s = 0, z = z0 +- R."""
        self.x = np.zeros(N_STATE)
        self.x[W_SLICE] = np.asarray(w_hat0, dtype=float).reshape(8)
        self.x[Z_SLICE] = z0
        self.P = np.zeros((N_STATE, N_STATE))
        self.P[W_SLICE, W_SLICE] = w_cov
        self.P[Z_SLICE, Z_SLICE] = self.R

    def correct(self, z_obs) -> None:
        """Kalman update with an observation of z (Joseph form, so P stays symmetric PSD)."""
        if not np.all(np.isfinite(z_obs)):
            return
        Pzz = self.P[Z_SLICE, Z_SLICE] + self.R
        K = np.linalg.solve(Pzz, self.P[Z_SLICE, :]).T  # (20 x 4) = P H^T S^-1
        self.x = self.x + K @ (z_obs - self.x[Z_SLICE])
        IKH = np.eye(N_STATE)
        IKH[:, Z_SLICE] -= K
        self.P = IKH @ self.P @ IKH.T + K @ self.R @ K.T

    def run(self, z_obs, cursor, target) -> np.ndarray:
        """Filter a trial after :meth:`start` (the first observation placed z); one step per
        sample as the particle filter does (the cursor of the sample before, ``cursor`` T x 2 as
        shown). Returns the W_hat estimate (2 x 4) after the last sample."""
        for k in range(len(z_obs)):
            self.predict(cursor[k - 1 if k else 0], target)
            if k:
                self.correct(z_obs[k])
        return self.x[W_SLICE].reshape(2, 4).copy()

    @property
    def w_hat(self) -> np.ndarray:
        return self.x[W_SLICE].reshape(2, 4).copy()


class ExtendedKalmanFilter(_KalmanBase):
    """EKF: the state through the model step, the covariance through its Jacobian."""

    def predict(self, cursor, target) -> None:
        c = np.asarray(cursor, dtype=float)
        tg = np.asarray(target, dtype=float)
        F = step_jacobian(self.p, self.W, self.D, self.x, c, tg)
        X = self.x[None].copy()
        propagate(self.p, self.W, self.D, X, c, tg)
        self.x = X[0]
        self.P = F @ self.P @ F.T + self.Q


class UnscentedKalmanFilter(_KalmanBase):
    """UKF: 2n + 1 sigma points through the model step (alpha = 1, beta = 2, kappa = 0)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        n = N_STATE
        self.scale = np.sqrt(n)
        self.wm = np.full(2 * n + 1, 1.0 / (2 * n))
        self.wm[0] = 0.0
        self.wc = self.wm.copy()
        self.wc[0] = 2.0  # beta: 1 - alpha^2 + beta with alpha = 1

    def predict(self, cursor, target) -> None:
        n = N_STATE
        # symmetric square root via eigh: P may be singular (d, s start known exactly)
        vals, vecs = np.linalg.eigh(0.5 * (self.P + self.P.T))
        root = vecs * np.sqrt(np.clip(vals, 0.0, None))
        X = np.empty((2 * n + 1, n))
        X[0] = self.x
        X[1:n + 1] = self.x + self.scale * root.T
        X[n + 1:] = self.x - self.scale * root.T
        propagate(self.p, self.W, self.D, X, np.asarray(cursor, dtype=float), np.asarray(target, dtype=float))
        self.x = self.wm @ X
        dev = X - self.x
        self.P = (self.wc[:, None] * dev).T @ dev + self.Q
