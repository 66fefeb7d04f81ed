"""The SNMPC curriculum: settings, beliefs, planning ahead, and its decision against an oracle."""
import numpy as np
import pytest

from core.curriculum import Belief, PlanContext, TrialSummary
from core.errors import ConfigError, PluginError
from core.game import TARGETS
from core.model import HMLParams, fme, fme_synergy
from core.planning import sequences, softmin
from core.rollout import synergy_trial
from plugins.snmpc import SNMPCCurriculum, load_model
from tests.conftest import orthogonal_phi

W = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
D = np.array([15.6, 8.4, 3.1, 1.6])
W_HAT = np.array([[0.05, 0.6, 0.1, 0.0], [0.0, 0.1, 0.5, 0.05]])
FAST = {"samples": 3, "horizon": 2, "rollout_max_s": 6.0}


def trial(i, start, target):
    return TrialSummary(index=i, block=0, start=start, target=target, duration=2.0, captured=True,
                        re=0.3, sot=0.05)


def context(history=(), trial_index=None, current=2, belief=None, seed=7, cursor=None, params=None):
    k = len(history) if trial_index is None else trial_index
    return PlanContext(trial_index=k, current=current, history=tuple(history), seed=seed,
                       belief=belief, W=W, D=D, params=params, cursor=cursor)


def point_belief(w_hat=W_HAT, n=5):
    return Belief(np.tile(w_hat, (n, 1, 1)), np.full(n, 1.0 / n))


@pytest.mark.parametrize("settings, key", [({"horizon": 0}, "horizon"), ({"horizon": 9}, "horizon"),
                                           ({"samples": 0}, "samples"), ({"tau": -0.1}, "tau"),
                                           ({"beta_W": "big"}, "beta_W"),
                                           ({"skill_error": "frobenius"}, "skill_error"),
                                           ({"fallback": "snmpc"}, "fallback"),
                                           ({"plan_ahead": "yes"}, "plan_ahead"),
                                           ({"model": 3}, "model"), ({"model": "nobody"}, "model")])
def test_bad_settings_name_the_key(settings, key):
    with pytest.raises(ConfigError, match=f"curriculum.settings.{key}"):
        SNMPCCurriculum(settings)


def test_the_decision_is_the_softmin_of_its_q_values():
    plugin = SNMPCCurriculum({**FAST, "tau": 0.5})
    d = plugin.choose(context(belief=point_belief()))
    assert d.candidates == (0, 1, 3) and d.chosen in d.candidates
    np.testing.assert_allclose(d.probabilities, softmin(np.array(d.q_values), 0.5), rtol=1e-12)
    assert np.all(np.isfinite(d.q_values)) and not d.fallback
    again = SNMPCCurriculum({**FAST, "tau": 0.5}).choose(context(belief=point_belief()))
    assert again == d  # repeatable for a seed
    other = plugin.choose(context(belief=point_belief(), seed=8))
    assert other.q_values != d.q_values  # a new seed is a new Monte Carlo draw


def test_tau_zero_is_the_greedy_optimum():
    d = SNMPCCurriculum({**FAST, "tau": 0.0}).choose(context(belief=point_belief()))
    best = int(np.argmin(d.q_values))
    assert d.chosen == d.candidates[best] and d.probabilities[best] == 1.0


def oracle_q(p, x0, w_samples, current, running, seeds_running, seeds_tree, horizon, max_steps,
             beta_w=100.0):
    """Q values computed independently: every sequence rolled from scratch, NumPy metrics."""
    M = len(w_samples)
    buf = np.empty((max_steps, 2))
    costs = np.zeros((M, 3 ** horizon))
    for m in range(M):
        x0m, w0m = np.array(x0, dtype=float), w_samples[m].copy()
        if running is not None:
            synergy_trial(p, W, D, x0m, w0m, TARGETS[running], seeds_running[m, 0], max_steps, buf)
        for s, seq in enumerate(sequences(current, horizon)):
            x, w = x0m.copy(), w0m.copy()
            for d, target in enumerate(seq):
                synergy_trial(p, W, D, x, w, TARGETS[target], seeds_tree[m, d], max_steps, buf)
                costs[m, s] += beta_w * np.linalg.norm(w - W, 2)
    return costs.mean(axis=0).reshape(3, -1).min(axis=1)


def test_q_values_match_an_oracle_while_the_trial_before_still_runs():
    """Planning ahead: trial 4 runs towards ``current`` (history ends at trial 3), so the
    planner rolls every sample through it before the tree (draw order: resampling, running
    trial seeds, tree seeds, all from the decision seed)."""
    plugin = SNMPCCurriculum(FAST)
    history = [trial(i, s, t) for i, (s, t) in enumerate([(2, 0), (0, 1), (1, 3), (3, 0)])]
    particles = np.stack([W_HAT, W_HAT * 0.8, W_HAT + 0.05, W_HAT * 1.1])
    weights = np.array([0.1, 0.5, 0.0, 0.4])
    cursor = (0.45, 4.6)
    ctx = context(history, trial_index=5, current=1, belief=Belief(particles, weights), cursor=cursor)
    d = plugin.choose(ctx)

    rng = np.random.default_rng(ctx.seed)
    u = (rng.random() + np.arange(3)) / 3  # systematic resampling by hand
    idx = [int(np.argmax(np.cumsum(weights) > v)) for v in u]
    seeds_running = rng.integers(0, 2**31 - 1, size=(3, 1))
    seeds_tree = rng.integers(0, 2**31 - 1, size=(3, 2))
    p = load_model("default").params.as_array()
    q = oracle_q(p, cursor, particles[idx], 1, 1, seeds_running, seeds_tree, 2, 601)
    np.testing.assert_allclose(d.q_values, q, rtol=1e-10)
    assert 2 not in idx  # a zero-weight particle is never drawn


def test_after_the_trial_ended_there_is_nothing_to_predict():
    plugin = SNMPCCurriculum(FAST)
    history = [trial(0, 2, 0), trial(1, 0, 3)]
    ctx = context(history, current=3, belief=point_belief(), cursor=(4.5, 4.4))
    d = plugin.choose(ctx)
    rng = np.random.default_rng(ctx.seed)
    rng.random()
    seeds_tree = rng.integers(0, 2**31 - 1, size=(3, 2))
    p = load_model("default").params.as_array()
    q = oracle_q(p, (4.5, 4.4), np.tile(W_HAT, (3, 1, 1)), 3, None, None, seeds_tree, 2, 601)
    np.testing.assert_allclose(d.q_values, q, rtol=1e-10)


def test_a_belief_concentrated_on_one_particle_plans_from_that_particle():
    cloud = np.stack([W_HAT * 0.2, W_HAT, W_HAT * 1.5])
    a = SNMPCCurriculum(FAST).choose(context(belief=Belief(cloud, np.array([0.0, 1.0, 0.0]))))
    b = SNMPCCurriculum(FAST).choose(context(belief=point_belief(W_HAT, n=1)))
    assert a.q_values == b.q_values


def test_an_unusable_belief_is_a_plugin_error():
    bad = Belief(np.tile(W_HAT, (3, 1, 1)), np.array([np.nan, 0.5, 0.5]))
    with pytest.raises(PluginError, match="belief is unusable"):
        SNMPCCurriculum(FAST).choose(context(belief=bad))
    with pytest.raises(PluginError, match="calibrated mapping"):
        SNMPCCurriculum(FAST).choose(PlanContext(0, 2, (), 1))


def test_the_open_loop_belief_is_the_same_built_step_by_step_or_at_once():
    """Without an estimator the plugin rolls its model through the finished trials; kept
    between decisions, it must equal a fresh plugin given the whole history, and it starts
    over for a history that is not a continuation."""
    history = [trial(i, s, t) for i, (s, t) in enumerate([(2, 0), (0, 3), (3, 1), (1, 2), (2, 3)])]
    stepwise = SNMPCCurriculum(FAST)
    for k in range(len(history) + 1):
        d = stepwise.choose(context(history[:k], current=history[k - 1].target if k else 2))
    fresh = SNMPCCurriculum(FAST).choose(context(history, current=3))
    assert d == fresh
    other = [trial(0, 2, 1), trial(1, 1, 3)]
    assert stepwise.choose(context(other, current=3)) == SNMPCCurriculum(FAST).choose(context(other, current=3))


def test_the_open_loop_belief_learns_from_the_trials_played():
    plugin = SNMPCCurriculum(FAST)
    history = [trial(i, s, t) for i, (s, t) in enumerate([(2, 0), (0, 3), (3, 1), (1, 2)] * 5)]
    p = plugin.model.params.as_array()
    x, w = plugin._open_loop_belief(context(history), p, 601)
    w0 = plugin.model.w_hat0(W)
    assert w.shape == (3, 2, 4) and x.shape == (3, 2)
    assert all(np.linalg.norm(wm - W, 2) < np.linalg.norm(w0 - W, 2) - 0.01 for wm in w)


def test_the_fme_skill_error_is_the_forward_model_error():
    phi = orthogonal_phi(20, seed=3, norms=np.sqrt(D))
    C = W @ phi
    plugin = SNMPCCurriculum({"skill_error": "fme"})
    g = plugin._skill_weights(context())
    assert fme_synergy(W_HAT - W, g) == pytest.approx(fme(C, W_HAT, phi), rel=1e-10)
    assert np.array_equal(SNMPCCurriculum()._skill_weights(context()), np.ones(4))


def test_the_estimators_model_is_used_unless_the_setting_names_one():
    other = HMLParams(0.3, 1.0, 1.0, 2.0, 0.5, 0.1)
    assert np.array_equal(SNMPCCurriculum()._params(context(params=other)), other.as_array())
    named = SNMPCCurriculum({"model": "kamboj2024-s03"})
    assert np.array_equal(named._params(context(params=other)),
                          load_model("kamboj2024-s03").params.as_array())
    assert np.array_equal(SNMPCCurriculum()._params(context()), load_model("default").params.as_array())


def test_a_coadapted_belief_rolls_each_sample_with_its_own_particles_parameters():
    """Parameters drawn jointly with W_hat: a cloud whose particles all carry the parameters P1
    plans exactly as the planner given P1 as its model (same random numbers), not as the
    estimator's model P0."""
    p0 = HMLParams(0.12, 3.17, 2.46, 1.6, 0.88, 0.14)
    p1 = HMLParams(0.5, 1.5, 3.3, 3.0, 1.0, 0.05)
    n = 6
    joint = Belief(np.tile(W_HAT, (n, 1, 1)), np.full(n, 1.0 / n), params=np.tile(p1.as_array(), (n, 1)))
    settings = {**FAST, "samples": 4}
    a = SNMPCCurriculum(settings).choose(context(belief=joint, params=p0))
    b = SNMPCCurriculum(settings).choose(context(belief=point_belief(n=n), params=p1))
    np.testing.assert_allclose(a.q_values, b.q_values, rtol=1e-12)
    c = SNMPCCurriculum(settings).choose(context(belief=point_belief(n=n), params=p0))
    assert not np.allclose(c.q_values, b.q_values)
    # a model named in the settings overrides the cloud's parameters
    named = SNMPCCurriculum({**settings, "model": "default"}).choose(context(belief=joint, params=p0))
    ref = SNMPCCurriculum({**settings, "model": "default"}).choose(context(belief=point_belief(n=n), params=p0))
    np.testing.assert_allclose(named.q_values, ref.q_values, rtol=1e-12)
    bad = Belief(joint.w_hat, joint.weights, params=np.full((n, 8), np.nan))
    with pytest.raises(PluginError, match="parameter cloud"):
        SNMPCCurriculum(settings).choose(context(belief=bad))
