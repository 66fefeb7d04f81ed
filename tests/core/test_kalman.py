"""EKF and UKF over the synergy model, and the consistency analysis that compares them with
the particle filter."""
from __future__ import annotations

import numpy as np

from core.calibration import Mapping
from core.filter.compare import consistency_analysis
from core.kalman import ExtendedKalmanFilter, UnscentedKalmanFilter, propagate, step_jacobian
from core.model import HMLParams, synergy_step

PARAMS = HMLParams(0.12, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541)
W = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
D = np.array([15.6, 8.4, 3.1, 1.6])
CURSOR = np.array([2.1, 3.0])
TARGET = np.array([0.5, 4.5])


def random_state(seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([0.5 * rng.standard_normal(8), 0.3 * rng.standard_normal(4),
                           rng.standard_normal(4), rng.standard_normal(4)])


def test_propagate_is_the_model_step_with_z_integrating_s():
    x = random_state()
    X = x[None].copy()
    propagate(PARAMS.as_array(), W, D, X, CURSOR, TARGET)
    w, d, s, z = x[:8].reshape(2, 4).copy(), x[8:12].copy(), x[12:16].copy(), x[16:].copy()
    z_next = z + PARAMS.dt * s
    synergy_step(PARAMS.as_array(), W, D, CURSOR.copy(), w, d, s, TARGET, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(X[0], np.concatenate([w.ravel(), d, s, z_next]), rtol=1e-14)


def test_jacobian_matches_central_differences():
    p = PARAMS.as_array()
    for seed in range(3):
        x = random_state(seed)
        F = step_jacobian(p, W, D, x, CURSOR, TARGET)
        h = 1e-6
        num = np.empty((20, 20))
        for j in range(20):
            a, b = x.copy(), x.copy()
            a[j] += h
            b[j] -= h
            A, B = a[None].copy(), b[None].copy()
            propagate(p, W, D, A, CURSOR, TARGET)
            propagate(p, W, D, B, CURSOR, TARGET)
            num[:, j] = (A[0] - B[0]) / (2 * h)
        np.testing.assert_allclose(F, num, atol=1e-7)


def test_ekf_and_ukf_agree_where_the_model_is_linear():
    """With no learning (gamma = 0) and W_hat known exactly, the model is linear in (d, s, z):
    the UKF's sigma points are then exact and must give the EKF's (exact) moments."""
    params = HMLParams(0.0, *PARAMS.as_array()[1:6])
    rng = np.random.default_rng(2)
    w = np.array([[0.1, 0.7, 0.0, 0.1], [0.0, 0.1, 0.6, 0.0]])
    z_obs = np.cumsum(0.01 * rng.standard_normal((40, 4)), axis=0)
    cursor = 2.5 + 0.1 * rng.standard_normal((40, 2))
    filters = [cls(params, W, D) for cls in (ExtendedKalmanFilter, UnscentedKalmanFilter)]
    for f in filters:
        f.start(w, np.zeros((8, 8)), z_obs[0])
        f.run(z_obs, cursor, TARGET)
    np.testing.assert_allclose(filters[0].x, filters[1].x, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(filters[0].P, filters[1].P, rtol=1e-6, atol=1e-12)


def test_consistency_analysis_runs_all_three_filters_and_they_learn_from_the_trial():
    rng = np.random.default_rng(0)
    phi = np.linalg.qr(rng.standard_normal((20, 4)))[0].T * np.sqrt(D)[:, None]
    mapping = Mapping(phi=phi, W=W, C=W @ phi, q_mean=np.zeros(20), unit=1.0,
                      eigenvalues=np.ones(20), explained=1.0)
    w_true = np.array([[0.0, 0.5, 0.0, 0.0], [0.05, 0.0, 0.3, 0.0]])
    res = consistency_analysis(PARAMS, mapping, w_true, runs=3, samples=250, perturb=0.1,
                               particles=300, seed=1)
    for name in ("EKF", "UKF", "PF"):
        e = res.w_error[name]
        assert e.shape == (3,) and np.all(np.isfinite(e))
        assert np.median(e) < np.median(res.initial_error), name


def test_the_filters_command_writes_its_figure_and_rejects_bad_options(tmp_path, capsys):
    from console.cli import main

    out = tmp_path / "cmp.png"
    assert main(["filters", "--runs", "2", "--samples", "120", "--particles", "100",
                 "--warmup-trials", "5", "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
    text = capsys.readouterr().out
    assert all(name in text for name in ("EKF", "UKF", "PF"))
    assert main(["filters", "--runs", "0", "--out", str(out)]) == 2
    assert main(["filters", "--out", str(tmp_path / "missing" / "x.png")]) == 2
