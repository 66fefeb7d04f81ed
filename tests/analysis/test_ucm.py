"""UCM analysis against hand-computed variances, and the mixed ANOVA against the classical
split-plot sums of squares."""
import numpy as np
import pytest

from sessions.analysis.ucm import subspaces, time_normalise, ucm_variance


def test_constant_trials_give_the_hand_computed_variances():
    # C reads joints 1 and 2: the UCM is joints 3..5 (3 DoF), the task space joints 1, 2 (2 DoF)
    C = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0]])
    q = [np.array([1.0, 0, 2, 0, 0]), np.array([-1.0, 0, 0, 1, 0]), np.array([0.0, 0, -2, -1, 0])]
    r = ucm_variance([np.tile(v, (4, 1)) for v in q], C)
    # mean is 0; task-space squares 1 + 1 = 2 over 2 DoF x 3 trials; null-space 4 + 1 + 5 = 10 over 3 x 3
    np.testing.assert_allclose(r.v_ort, 2 / 6)
    np.testing.assert_allclose(r.v_ucm, 10 / 9)
    np.testing.assert_allclose(r.fraction, 10 / 13)
    assert r.n_trials == 3


def test_an_oblique_mapping_projects_on_its_own_null_space():
    # C = [[1, 1, 0], [0, 0, 1]]: the UCM is the line (1, -1, 0)/sqrt(2)
    C = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    devs = [np.array([1.0, -1.0, 0.0]), np.array([-1.0, 1.0, 0.0]),   # along the UCM
            np.array([1.0, 1.0, 0.0]), np.array([-1.0, -1.0, 0.0])]   # along the task space
    r = ucm_variance([np.tile(d, (3, 1)) for d in devs], C)
    # |P_ucm d|^2 = 2, 2, 0, 0 -> 4 / (1 DoF x 4); |P_ort d|^2 = 0, 0, 2, 2 -> 4 / (2 DoF x 4)
    np.testing.assert_allclose(r.v_ucm, 1.0)
    np.testing.assert_allclose(r.v_ort, 0.5)
    np.testing.assert_allclose(r.fraction, 2 / 3)
    null, rng = subspaces(C)
    assert null.shape == (3, 1) and rng.shape == (3, 2)
    np.testing.assert_allclose(C @ null, 0, atol=1e-12)


def test_time_normalisation_maps_trials_of_any_length_onto_the_grid():
    # q(t) = a + b t / T is a + b tau on the normalised grid, whatever T and the sample times
    t = np.array([0.0, 0.01, 0.01, 0.05, 0.2, 0.3])  # a repeated stamp and a gap
    q = np.column_stack([2 + 4 * t / 0.3, -t / 0.3])
    out = time_normalise(t, q, grid=5)
    tau = np.linspace(0, 1, 5)
    np.testing.assert_allclose(out, np.column_stack([2 + 4 * tau, -tau]), atol=1e-12)


def test_linear_trials_of_different_lengths_vary_linearly_in_normalised_time():
    C = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    # three trials, q3 (UCM) = c_i tau, q1 (task) = e_i, different durations and sample counts
    specs = [(1.0, 0.5, 50), (-1.0, -0.5, 80), (0.0, 0.0, 120)]
    trajs = []
    for c, e, n in specs:
        t = np.linspace(0, n / 100, n)
        tau = t / t[-1]
        trajs.append(time_normalise(t, np.column_stack([e + 0 * tau, 0 * tau, c * tau]), grid=11))
    r = ucm_variance(trajs, C)
    tau = np.linspace(0, 1, 11)
    # deviations: c_i tau with c = (1, -1, 0): sum of squares 2 tau^2 over 1 DoF x 3 trials;
    # e = (0.5, -0.5, 0): 0.5 over 2 DoF x 3 trials
    np.testing.assert_allclose(r.v_ucm, 2 * tau ** 2 / 3, atol=1e-12)
    np.testing.assert_allclose(r.v_ort, 0.5 / 6, atol=1e-12)


def _split_plot_by_hand(data):
    """Classical mixed ANOVA, balanced: data[g] is (subjects, 2 phases)."""
    from scipy import stats

    k = len(data)
    n = data[0].shape[0]
    N = k * n
    grand = np.mean([d.mean() for d in data])
    subj_means = [d.mean(axis=1) for d in data]
    ss_groups = 2 * n * sum((d.mean() - grand) ** 2 for d in data)
    ss_subj_within = 2 * sum(((m - d.mean()) ** 2).sum() for m, d in zip(subj_means, data))
    phase_means = np.mean([d.mean(axis=0) for d in data], axis=0)
    ss_phase = N * ((phase_means - grand) ** 2).sum()
    cells = [d.mean(axis=0) for d in data]
    ss_inter = n * sum(((c - d.mean() - phase_means + grand) ** 2).sum() for c, d in zip(cells, data))
    ss_total = sum(((d - grand) ** 2).sum() for d in data)
    ss_err = ss_total - ss_groups - ss_subj_within - ss_phase - ss_inter
    df_err = N - k
    f_group = (ss_groups / (k - 1)) / (ss_subj_within / df_err)
    f_phase = ss_phase / (ss_err / df_err)
    f_inter = (ss_inter / (k - 1)) / (ss_err / df_err)
    return {"group": (f_group, stats.f.sf(f_group, k - 1, df_err)),
            "phase": (f_phase, stats.f.sf(f_phase, 1, df_err)),
            "phase x group": (f_inter, stats.f.sf(f_inter, k - 1, df_err))}, df_err


def test_mixed_anova_matches_the_classical_split_plot():
    pd = pytest.importorskip("pandas", reason="the stats extra (pandas, statsmodels) is not installed")
    pytest.importorskip("statsmodels", reason="the stats extra is not installed")
    from sessions.analysis.ucm import mixed_anova

    rng = np.random.default_rng(4)
    data = [rng.normal(0.6 + 0.05 * g, 0.05, (5, 2)) + np.array([0.0, -0.1 + 0.03 * g]) for g in range(3)]
    rows = [{"participant": f"g{g}s{i}", "group": f"g{g}", "phase": ph + 1, "value": data[g][i, ph]}
            for g in range(3) for i in range(5) for ph in range(2)]
    got = {r["source"]: r for r in mixed_anova(pd.DataFrame(rows))}
    want, df_err = _split_plot_by_hand(data)
    for source, (F, p) in want.items():
        assert got[source]["F"] == pytest.approx(F, rel=1e-9)
        assert got[source]["p"] == pytest.approx(p, rel=1e-7)
        assert got[source]["df_den"] == df_err == 12
    assert got["phase"]["df_num"] == 1 and got["group"]["df_num"] == 2
