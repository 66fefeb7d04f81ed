"""The HML model: joint-space and synergy kernels against each other and against NumPy."""
import numpy as np
import pytest

from core.model import W_HAT_0_KAMBOJ, HMLParams, fme, fme_synergy, joint_step, synergy_step
from tests.conftest import orthogonal_phi

S01 = HMLParams(0.06638312, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541)


def numpy_step(p: HMLParams, C, phi, W, x, w_hat, dq, u, q, x_des, xi_u, xi_q):
    """The design notes' equations in matrix form, an independent oracle."""
    n = len(u)
    dt = p.dt
    dx = C @ u
    ddq = -p.a * dq + u
    dW = -p.gamma * (w_hat - W) @ phi @ np.outer(dq, dq) @ phi.T
    A = phi.T @ w_hat.T @ w_hat @ phi + p.mu * np.eye(n)
    du = -p.eta * (A @ u - p.k_P * phi.T @ w_hat.T @ (x_des - x))
    s = np.sqrt(dt)
    return (x + dt * dx, w_hat + dt * dW, dq + dt * ddq + p.sigma_q * s * xi_q,
            u + dt * du + p.sigma_u * s * xi_u, q + dt * u)


def test_joint_step_matches_matrix_equations(synthetic_mapping):
    C, phi, W = synthetic_mapping
    rng = np.random.default_rng(3)
    state = [rng.uniform(0, 5, 2), rng.standard_normal((2, 4)) * 0.3, rng.standard_normal(20) * 0.1,
             rng.standard_normal(20) * 0.1, rng.standard_normal(20) * 0.2]
    x_des = np.array([0.5, 4.5])
    for _ in range(20):
        xi_u, xi_q = rng.standard_normal(20), rng.standard_normal(20)
        expected = numpy_step(S01, C, phi, W, *state, x_des, xi_u, xi_q)
        joint_step(S01.as_array(), C, phi, W, *state, x_des, xi_u, xi_q)
        for got, want in zip(state, expected):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_synergy_reduction_agrees_with_joint_space_on_the_same_noise(synthetic_mapping):
    C, phi, W = synthetic_mapping
    D = np.einsum("ij,ij->i", phi, phi)
    p = S01.as_array()
    rng = np.random.default_rng(7)
    x_j, x_s = np.array([2.5, 2.5]), np.array([2.5, 2.5])
    wj, ws = W_HAT_0_KAMBOJ.copy(), W_HAT_0_KAMBOJ.copy()
    dq, u, q = np.zeros(20), np.zeros(20), np.zeros(20)
    d, s = np.zeros(4), np.zeros(4)
    path_j, path_s = [], []
    for k in range(3000):  # 30 s, four targets in turn
        target = np.array([[0.5, 4.5], [2.5, 0.5], [4.5, 4.5], [2.5, 2.5]][(k // 750) % 4])
        xi_u, xi_q = rng.standard_normal(20), rng.standard_normal(20)
        joint_step(p, C, phi, W, x_j, wj, dq, u, q, target, xi_u, xi_q)
        synergy_step(p, W, D, x_s, ws, d, s, target, phi @ xi_u, phi @ xi_q)
        path_j.append(x_j.copy())
        path_s.append(x_s.copy())
    np.testing.assert_allclose(np.array(path_s), np.array(path_j), rtol=0, atol=1e-9)
    np.testing.assert_allclose(ws, wj, rtol=0, atol=1e-9)
    assert np.abs(wj - W_HAT_0_KAMBOJ).max() > 1e-3  # W_hat actually moved: the check has teeth
    np.testing.assert_allclose(phi @ u, s, atol=1e-9)


def test_noise_free_learner_with_perfect_estimate_reaches_the_target(synthetic_mapping):
    C, phi, W = synthetic_mapping
    p = HMLParams(0.0, 3.0, 2.0, 2.0, 0.0, 0.0).as_array()
    x, w_hat = np.array([2.5, 2.5]), W.copy()
    dq, u, q = np.zeros(20), np.zeros(20), np.zeros(20)
    zero = np.zeros(20)
    target = np.array([4.5, 4.5])
    for _ in range(2000):
        joint_step(p, C, phi, W, x, w_hat, dq, u, q, target, zero, zero)
    np.testing.assert_allclose(x, target, atol=1e-3)
    np.testing.assert_allclose(x, C @ q + 2.5, atol=1e-9)  # x' = C u and q' = u stay consistent


def test_learning_never_increases_the_weight_error(synthetic_mapping):
    """W_tilde(k+1) = W_tilde(k) (I - gamma dt d d^T): a contraction while gamma dt |d|^2 <= 2."""
    C, phi, W = synthetic_mapping
    D = np.einsum("ij,ij->i", phi, phi)
    p = HMLParams(2.0, 3.17, 2.46, 1.31, 0.88, 0.14).as_array()
    rng = np.random.default_rng(1)
    x, w_hat, d, s = np.array([2.5, 2.5]), W_HAT_0_KAMBOJ.copy(), np.zeros(4), np.zeros(4)
    errors = []
    for _ in range(2000):
        synergy_step(p, W, D, x, w_hat, d, s, np.array([0.5, 4.5]),
                     np.sqrt(D) * rng.standard_normal(4), np.sqrt(D) * rng.standard_normal(4))
        errors.append(np.linalg.norm(w_hat - W))
    assert np.all(np.diff(errors) <= 1e-12)
    assert errors[-1] < 0.9 * np.linalg.norm(W_HAT_0_KAMBOJ - W)


def test_fme_uses_the_spectral_norm(synthetic_mapping):
    C, phi, W = synthetic_mapping
    w_hat = W + np.array([[0.3, 0, 0, 0], [0, 0, 0, 0.1]])
    E = C - w_hat @ phi
    expected = np.sqrt(np.linalg.eigvalsh(E @ E.T).max()) / np.sqrt(np.linalg.eigvalsh(C @ C.T).max())
    assert fme(C, w_hat, phi) == pytest.approx(expected, rel=1e-12)
    assert fme(C, w_hat, phi) != pytest.approx(np.linalg.norm(E) / np.linalg.norm(C), rel=1e-3)
    D = np.einsum("ij,ij->i", phi, phi)
    assert fme_synergy(w_hat - W, D) / np.linalg.norm(C, 2) == pytest.approx(expected, rel=1e-10)
    assert fme(C, W_HAT_0_KAMBOJ, phi) == pytest.approx(1.0, abs=0.01)


def test_parameters_round_trip_and_reject_nonsense():
    assert HMLParams.from_array(S01.as_array()) == S01
    assert list(S01.as_array()[-2:]) == [10.0, 0.01]
    with pytest.raises(ValueError, match="gamma"):
        HMLParams(-1.0, 1, 1, 1, 1, 1)
    with pytest.raises(ValueError, match="sigma_u"):
        HMLParams(0.1, 1, 1, 1, float("nan"), 1)


def test_phi_helper_has_orthogonal_rows():
    phi = orthogonal_phi(19, norms=(2, 2.45, 3.49, 4.27))
    gram = phi @ phi.T
    np.testing.assert_allclose(gram, np.diag(np.diag(gram)), atol=1e-12)
