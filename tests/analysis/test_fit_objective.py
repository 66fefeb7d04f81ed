"""The fit's kernel and objectives against core.rollout / core.game computed independently."""
import numpy as np
import pytest

from core.fit_kernels import fixed_trial, session_metrics
from core.game import TARGETS, reach_error, straightness, trajectory_error
from core.model import W_HAT_0_KAMBOJ
from core.rollout import synergy_trial
from sessions.fit.objective import PENALTY, kernel_params, objectives, prepare, simulate, trial_seeds
from tests.analysis.conftest import TRUE


def _mapping(synthetic_participant):
    p = synthetic_participant
    return p.W, np.einsum("ij,ij->i", p.phi, p.phi)


def test_a_fixed_trial_is_synergy_trial_sample_for_sample_until_capture(synthetic_participant):
    W, D = _mapping(synthetic_participant)
    p = kernel_params(TRUE)
    target = TARGETS[0]
    xa, wa = np.array([2.5, 2.5]), W_HAT_0_KAMBOJ.copy() + 0.3 * W
    xb, wb = xa.copy(), wa.copy()
    out_a, out_b = np.empty((3000, 2)), np.empty((3000, 2))
    n, got = synergy_trial(p, W, D, xa, wa, target, 77, 3000, out_a)
    assert got and 20 < n < 3000
    assert fixed_trial(p, W, D, xb, wb, target, 77, n + 200, out_b, np.zeros((2, 2)))
    np.testing.assert_array_equal(out_a[:n], out_b[:n])  # same steps and noise draws
    assert not np.array_equal(out_b[n:n + 200], np.repeat(out_b[n - 1:n], 200, axis=0))  # it goes on


@pytest.mark.parametrize("carry_x", [False, True])
def test_session_metrics_match_the_game_rules_on_the_kernels_paths(synthetic_participant, carry_x):
    data = prepare(synthetic_participant)
    p = kernel_params(TRUE)
    seeds = trial_seeds(3, data.trials)
    J = data.trials
    re, sot, te = np.zeros(J), np.zeros(J), np.zeros(J)
    w_out = np.zeros((J, 2, 4))
    assert session_metrics(p, data.W, data.D, W_HAT_0_KAMBOJ.copy(), data.x0, data.starts, data.targets,
                           data.n_samples, data.offsets, data.data_xs, data.re_sample, seeds,
                           re, sot, te, w_out, carry_x, data.L) == J
    # replay trial by trial with fixed_trial and measure with core.game
    w_hat = W_HAT_0_KAMBOJ.copy()
    x = data.x0[0].copy()
    for j in range(J):
        n = data.n_samples[j]
        x = x if carry_x else data.x0[j].copy()  # fixed_trial leaves x at the trial's last sample
        xs = np.empty((n, 2))
        fixed_trial(p, data.W, data.D, x, w_hat, data.targets[j], seeds[j], n, xs, data.L)
        t = np.arange(n) * data.dt
        assert re[j] == pytest.approx(reach_error(t, xs, data.targets[j]), rel=1e-12)
        assert sot[j] == pytest.approx(straightness(xs, data.starts[j], data.targets[j]), rel=1e-12)
        off = data.offsets[j]
        assert te[j] == pytest.approx(trajectory_error(xs, data.data_xs[off:off + n]), rel=1e-12)
        np.testing.assert_allclose(w_out[j], w_hat)


def test_prepare_resamples_the_data_at_dt(synthetic_participant):
    data = prepare(synthetic_participant)
    tr = synthetic_participant.trials[2]
    n = data.n_samples[2]
    assert n == int(round((tr.t[-1] - tr.t[0]) / 0.01)) + 1
    grid = tr.t[0] + np.arange(n) * 0.01
    off = data.offsets[2]
    np.testing.assert_allclose(data.data_xs[off:off + n, 1], np.interp(grid, tr.t, tr.x[:, 1]))
    np.testing.assert_array_equal(data.x0[2], tr.x[0])
    np.testing.assert_array_equal(data.targets[2], TARGETS[tr.target])
    assert data.re_sample == 200  # 2 s at 100 Hz
    assert data.re[2] == tr.re and data.sot[2] == tr.sot


def test_objectives_are_the_norms_of_the_per_trial_differences(synthetic_participant):
    data = prepare(synthetic_participant)
    out = simulate(TRUE, data, seed=9)
    F = objectives(TRUE, data, seed=9)
    np.testing.assert_allclose(F, [np.linalg.norm(out["re"] - data.re), np.linalg.norm(out["sot"] - data.sot),
                                   np.linalg.norm(out["te"])])
    np.testing.assert_array_equal(F, objectives(TRUE, data, seed=9))  # a seed repeats exactly
    assert not np.array_equal(F, objectives(TRUE, data, seed=10))
    # the participant's own parameters fit its cursor paths better than a sluggish, noisy learner
    others = np.mean([objectives([0.0, 0.3, 8.0, 0.2, 2.5, 0.9], data, s) for s in range(4)], axis=0)
    mine = np.mean([objectives(TRUE, data, s) for s in range(4)], axis=0)
    assert mine[0] < others[0] and mine[2] < others[2]


def test_a_diverging_parameter_set_gets_the_penalty(synthetic_participant):
    data = prepare(synthetic_participant)
    wild = [0.1, 100.0, 5.0, 1.0, 0.8, 0.1]  # eta mu dt = 5 > 2: explicit Euler is unstable
    out = simulate(wild, data, seed=1)
    if out["completed"] == data.trials:  # pragma: no cover - guard that the case still diverges
        pytest.fail("the wild parameter set no longer diverges; pick a wilder one")
    np.testing.assert_array_equal(objectives(wild, data, seed=1), np.full(3, PENALTY))


def test_the_published_s01_model_reproduces_the_documented_learning(real_session):
    """README of the data: s01 ends at FME about 0.56 after 480 trials on this file's C and Phi."""
    from core.model import fme
    from sessions.analysis.data import load_mat
    from tests.conftest import DATA

    p = load_mat(DATA)
    data = prepare(p)
    out = simulate([0.06638312, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541], data, seed=1)
    assert out["completed"] == 480
    assert fme(p.C, out["w_hat"][-1], p.phi) == pytest.approx(0.56, abs=0.03)


def test_the_residual_factor_is_zero_for_a_synergy_mapping_and_exact_otherwise():
    from core.fit_kernels import residual_factor
    from tests.conftest import orthogonal_phi

    phi = orthogonal_phi(6, seed=2)
    W = np.array([[-0.9, -0.2, 0.03, 0.02], [-0.07, 0.93, 0.05, 0.04]])
    np.testing.assert_array_equal(residual_factor(W @ phi, phi), np.zeros((2, 2)))
    extra = np.random.default_rng(3).standard_normal((2, 6))
    C = W @ phi + extra
    P = np.eye(6) - np.linalg.pinv(phi) @ phi
    L = residual_factor(C, phi)
    np.testing.assert_allclose(L @ L.T, C @ P @ C.T, atol=1e-12)


def test_the_reduced_cursor_matches_the_joint_space_model_in_distribution():
    """With C outside Phi's span, fixed_trial (synergies + residual OU) and core.model.joint_step
    (all joints) give the same cursor distribution; without the residual the spread is too small."""
    from core.fit_kernels import residual_factor
    from core.model import joint_step
    from tests.conftest import orthogonal_phi

    n, steps, runs = 6, 60, 4000
    phi = orthogonal_phi(n, seed=2)
    W = np.array([[-0.9, -0.2, 0.03, 0.02], [-0.07, 0.93, 0.05, 0.04]])
    C = W @ phi + 0.8 * np.random.default_rng(3).standard_normal((2, n)) @ (np.eye(n) - np.linalg.pinv(phi) @ phi)
    D = np.einsum("ij,ij->i", phi, phi)
    p = kernel_params([0.0, 2.0, 1.5, 1.3, 1.0, 0.1])  # gamma = 0: W_hat stays put
    w_hat0 = 0.5 * W
    target = TARGETS[0]
    L = residual_factor(C, phi)
    rng = np.random.default_rng(4)
    joint, reduced, bare = (np.empty((runs, 2)) for _ in range(3))
    xs = np.empty((steps, 2))
    for r in range(runs):
        x, w, dq, u, q = np.array([2.5, 2.5]), w_hat0.copy(), np.zeros(n), np.zeros(n), np.zeros(n)
        for _ in range(steps - 1):
            joint_step(p, C, phi, W, x, w, dq, u, q, target, rng.standard_normal(n), rng.standard_normal(n))
        joint[r] = x
        for out, LL in ((reduced, L), (bare, np.zeros((2, 2)))):
            x = np.array([2.5, 2.5])
            fixed_trial(p, W, D, x, w_hat0.copy(), target, r, steps, xs, LL)
            out[r] = x
    np.testing.assert_allclose(reduced.mean(axis=0), joint.mean(axis=0), atol=0.02)
    cj, cr, cb = (np.cov(a.T) for a in (joint, reduced, bare))
    np.testing.assert_allclose(np.diag(cr), np.diag(cj), rtol=0.12)  # sampling error of a variance: ~3 %
    assert abs(cr[0, 1] - cj[0, 1]) < 0.1 * np.sqrt(cj[0, 0] * cj[1, 1])
    # the synergies alone miss the residual's spread: in total by a quarter, and on each axis by
    # far more than a variance's sampling error (SE ~ sqrt(2 / runs) = 2.2 % of it)
    assert np.trace(cb) < 0.75 * np.trace(cj)
    assert np.all(np.diag(cb) < (1 - 6 * np.sqrt(2 / runs)) * np.diag(cj))
