"""The human motor learning (HML) model of Kamboj et al., integrated with Euler-Maruyama.

State zeta = [x, W_hat, dq, u, q] (cursor in game units, the learner's 2 x 4 estimate of the
synergy weights, joint velocity filter in rad/s, motor command in rad/s, joint angles in rad)::

    x'     = C u
    dq'    = -a dq + u + sigma_q xi_q
    W_hat' = -gamma (W_hat - W) Phi dq dq^T Phi^T
    u'     = -eta ((Phi^T W_hat^T W_hat Phi + mu I) u - k_P Phi^T W_hat^T (x_des - x)) + sigma_u xi_u
    q'     = u

Every right-hand side is evaluated at step k (explicit Euler-Maruyama); the white-noise terms
enter as ``sigma * sqrt(dt) * N(0, 1)``. ``C = W Phi`` and the rows of Phi are orthogonal, so
with ``s = Phi u``, ``d = Phi dq`` and ``D = Phi Phi^T`` (diagonal) the cursor and the skill
evolve in a closed 4-D system::

    x' = W s,   d' = -a d + s + sigma_q Phi xi_q,   W_hat' = -gamma (W_hat - W) d d^T,
    s' = -eta (D W_hat^T W_hat s + mu s - k_P D W_hat^T (x_des - x)) + sigma_u Phi xi_u

The joint-space kernel drives the simulated participant (it must produce every joint angle);
the synergy kernel is for fast rollouts (planning, particle filter, fitting). Both are numba
``nogil`` kernels that update the state in place, so worker threads run them in parallel.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba import njit

#: Index of each parameter in the packed float64 array the kernels take.
GAMMA, ETA, MU, K_P, SIGMA_U, SIGMA_Q, A, DT = range(8)

#: The learner's initial estimate used by the authors: 1e-4 [[0, 0, 1, 0], [0, 0, 0, 1]].
W_HAT_0_KAMBOJ = 1e-4 * np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def misaligned_w_hat(W, rotation_deg: float, scale: float = 1.0) -> np.ndarray:
    """A misaligned internal model ``scale * R(theta) @ W`` (2 x 4), R the counter-clockwise
    rotation of the cursor plane by ``rotation_deg`` degrees (the visuomotor-rotation paradigm).

    Its weight error is ``(I - s R) W``; for s = 1 every singular value of ``I - R`` is
    ``2 sin(theta / 2)``, so the FME starts at exactly that (1 at 60 degrees, sqrt 2 at 90).
    """
    theta = np.deg2rad(rotation_deg)
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return scale * R @ np.asarray(W, dtype=float)


@dataclass(frozen=True)
class HMLParams:
    """Parameters of the HML model.

    gamma: learning rate of W_hat (1/s per unit of squared synergy velocity);
    eta: motor command gain (1/s); mu: effort regularisation (dimensionless);
    k_P: proportional gain on the cursor error (1/game unit); sigma_u, sigma_q: noise
    intensities of the command and of the velocity filter (rad/s^1.5); a: velocity filter
    rate (1/s); dt: integration step (s), one step per 100 Hz glove sample.
    """

    gamma: float
    eta: float
    mu: float
    k_P: float
    sigma_u: float
    sigma_q: float
    a: float = 10.0
    dt: float = 0.01

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"HML parameter {f.name} must be finite and >= 0, got {value}")
        if self.dt <= 0:
            raise ValueError("HML parameter dt must be > 0")

    def as_array(self) -> np.ndarray:
        """Pack in the kernel order [gamma, eta, mu, k_P, sigma_u, sigma_q, a, dt]."""
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=np.float64)

    @classmethod
    def from_array(cls, values) -> "HMLParams":
        """Inverse of :meth:`as_array`; accepts 6 values (a and dt default) or 8."""
        return cls(*[float(v) for v in values])


def fme(C: np.ndarray, w_hat: np.ndarray, phi: np.ndarray) -> float:
    """Forward-model error ||C - W_hat Phi||_2 / ||C||_2 with the spectral norm (MATLAB norm)."""
    return float(np.linalg.norm(C - w_hat @ phi, 2) / np.linalg.norm(C, 2))


@njit(cache=True, nogil=True)
def fme_synergy(w_tilde, D):
    """FME from the synergy error W_tilde = W_hat - W (2 x 4) and D = Phi Phi^T (diag, 4).

    ``||W_tilde Phi||_2 = ||W_tilde diag(sqrt(D))||_2``; the caller divides by ``||C||_2``.
    Returns the unnormalised spectral norm (largest singular value of a 2 x 4 matrix).
    """
    m00 = 0.0
    m01 = 0.0
    m11 = 0.0
    for j in range(4):
        a0 = w_tilde[0, j]
        a1 = w_tilde[1, j]
        m00 += a0 * a0 * D[j]
        m01 += a0 * a1 * D[j]
        m11 += a1 * a1 * D[j]
    half_tr = 0.5 * (m00 + m11)
    disc = np.sqrt(max(0.25 * (m00 - m11) ** 2 + m01 * m01, 0.0))
    return np.sqrt(max(half_tr + disc, 0.0))


@njit(cache=True, nogil=True)
def joint_step(p, C, phi, W, x, w_hat, dq, u, q, x_des, xi_u, xi_q):
    """Advance the joint-space state one Euler-Maruyama step in place.

    ``xi_u`` and ``xi_q`` are standard normal draws of length n (the joint count).
    """
    n = u.shape[0]
    dt = p[DT]
    sq_dt = np.sqrt(dt)
    e0 = x_des[0] - x[0]
    e1 = x_des[1] - x[1]
    # synergy-space projections at step k
    d = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for j in range(n):
            acc += phi[i, j] * dq[j]
        d[i] = acc
    # M = W_hat Phi (2 x n); Mu = M u (2)
    M = np.zeros((2, n))
    for r in range(2):
        for j in range(n):
            acc = 0.0
            for i in range(4):
                acc += w_hat[r, i] * phi[i, j]
            M[r, j] = acc
    Mu0 = 0.0
    Mu1 = 0.0
    dx0 = 0.0
    dx1 = 0.0
    for j in range(n):
        Mu0 += M[0, j] * u[j]
        Mu1 += M[1, j] * u[j]
        dx0 += C[0, j] * u[j]
        dx1 += C[1, j] * u[j]
    g0 = Mu0 - p[K_P] * e0
    g1 = Mu1 - p[K_P] * e1
    # W_hat' = -gamma (W_hat - W) d d^T
    dW = np.zeros((2, 4))
    for r in range(2):
        wd = 0.0
        for i in range(4):
            wd += (w_hat[r, i] - W[r, i]) * d[i]
        for i in range(4):
            dW[r, i] = -p[GAMMA] * wd * d[i]
    # update with every right-hand side taken at step k
    x[0] += dt * dx0
    x[1] += dt * dx1
    for j in range(n):
        du = -p[ETA] * (M[0, j] * g0 + M[1, j] * g1 + p[MU] * u[j])
        q[j] += dt * u[j]
        dq[j] += dt * (-p[A] * dq[j] + u[j]) + p[SIGMA_Q] * sq_dt * xi_q[j]
        u[j] += dt * du + p[SIGMA_U] * sq_dt * xi_u[j]
    for r in range(2):
        for i in range(4):
            w_hat[r, i] += dt * dW[r, i]


@njit(cache=True, nogil=True, inline="always")
def synergy_step(p, W, D, x, w_hat, d, s, x_des, nu_u, nu_q):
    """Advance the 4-D synergy state one Euler-Maruyama step in place.

    ``nu_u`` and ``nu_q`` are the noises in synergy space, ``Phi xi`` for standard normal
    joint noise ``xi``, i.e. N(0, diag(D)) draws (length 4).
    """
    dt = p[DT]
    sq_dt = np.sqrt(dt)
    e0 = x_des[0] - x[0]
    e1 = x_des[1] - x[1]
    v0 = 0.0
    v1 = 0.0
    dx0 = 0.0
    dx1 = 0.0
    wd0 = 0.0
    wd1 = 0.0
    for i in range(4):
        v0 += w_hat[0, i] * s[i]
        v1 += w_hat[1, i] * s[i]
        dx0 += W[0, i] * s[i]
        dx1 += W[1, i] * s[i]
        wd0 += (w_hat[0, i] - W[0, i]) * d[i]
        wd1 += (w_hat[1, i] - W[1, i]) * d[i]
    g0 = v0 - p[K_P] * e0
    g1 = v1 - p[K_P] * e1
    x[0] += dt * dx0
    x[1] += dt * dx1
    for i in range(4):
        ds = -p[ETA] * (D[i] * (w_hat[0, i] * g0 + w_hat[1, i] * g1) + p[MU] * s[i])
        di = d[i]
        d[i] += dt * (-p[A] * di + s[i]) + p[SIGMA_Q] * sq_dt * nu_q[i]
        s[i] += dt * ds + p[SIGMA_U] * sq_dt * nu_u[i]
        w_hat[0, i] += -dt * p[GAMMA] * wd0 * di
        w_hat[1, i] += -dt * p[GAMMA] * wd1 * di
