"""NSGA-II fits: the selection rule by hand, the paper's defaults, progress of the search, and a
fit that repeats exactly whatever executes it."""
import numpy as np
import pytest

pytest.importorskip("pymoo", reason="the fit extra (pymoo) is not installed")

from sessions.distributed import ThreadExecutor, task_seed  # noqa: E402,F401
from sessions.fit import nsga  # noqa: E402
from sessions.fit.objective import objectives, prepare  # noqa: E402

TINY = nsga.FitSettings(runs=1, seed=3).scaled(generations=(4, 4), population=(10, 8), resample_every=2,
                                                resamples=2)


def _run(i, offers):
    X = np.array([[i, k, 0, 0, 0, 0] for k in range(len(offers))], dtype=float)
    return nsga.FitRun(i, X, np.array(offers, dtype=float), X, np.array(offers, dtype=float), 0, 0.0)


def test_the_selection_rule_of_the_appendix():
    runs = [_run(0, [(10, 5, 1), (12, 1, 1)]),   # offers (10, 5): its least-f_RE member
            _run(1, [(9, 7, 1), (30, 0.5, 1)]),  # offers (9, 7): least f_RE overall, but SoT above average
            _run(2, [(11, 3, 1)])]               # offers (11, 3)
    # average f_SoT of the offers = 5; only run 2 has f_SoT < 5 (run 0's 5 is not below it)
    chosen, X, F = nsga.select(runs)
    assert chosen == 2 and F.tolist() == [11, 3, 1] and X[0] == 2
    runs.append(_run(3, [(10.5, 2, 1)]))  # average now 4.25: runs 2 and 3 qualify, 3 has less f_RE
    assert nsga.select(runs)[0] == 3
    assert nsga.select([_run(5, [(4, 4, 4)])])[0] == 5  # a single run offers the fit


def test_the_defaults_are_the_papers_settings():
    s = nsga.FitSettings()
    ex, ep = s.exploration, s.exploitation
    assert (ex.generations, ex.population, ex.sbx_prob, ex.sbx_eta, ex.pm_prob, ex.pm_eta) == (250, 256, 0.9, 15, 0.17, 10)
    assert (ep.generations, ep.population, ep.sbx_prob, ep.sbx_eta, ep.pm_prob, ep.pm_eta) == (250, 128, 0.9, 20, 0.1, 15)
    assert (ep.resample_every, ep.resamples, s.runs, s.a) == (5, 3, 10, 10.0)
    published = [0.06638312, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541]
    mean_model = [0.0001, 0.6348, 5.7399, 11.3432, 0.8358, 0.0010]
    for v in (published, mean_model):
        assert all(lo <= x <= hi for x, (lo, hi) in zip(v, s.bounds))


def test_a_fit_repeats_exactly_on_one_or_two_threads(synthetic_participant):
    data = prepare(synthetic_participant)
    with ThreadExecutor(1) as one:
        a = nsga.fit(data, TINY, one)
    with ThreadExecutor(2) as two:
        b = nsga.fit(data, TINY, two)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.runs[0].pop_F, b.runs[0].pop_F)
    assert a.runs[0].evaluations == b.runs[0].evaluations > 10
    # the chosen parameters lie in the box and on the final front
    lo, hi = np.array(TINY.bounds).T
    assert np.all(a.params >= lo) and np.all(a.params <= hi)
    assert any(np.array_equal(a.params, x) for x in a.runs[0].front_X)


def test_the_search_improves_on_its_random_start_and_resampling_costs_evaluations(synthetic_participant):
    data = prepare(synthetic_participant)
    settings = nsga.FitSettings(runs=1, seed=4).scaled(generations=(6, 4), population=(16, 8),
                                                      resample_every=0, resamples=0)
    with ThreadExecutor(2) as ex:
        plain = nsga.fit(data, settings, ex)
        resampled = nsga.fit(data, settings.scaled(resample_every=1, resamples=2), ex)
    rng = np.random.default_rng(0)
    lo, hi = np.array(settings.bounds).T
    start = [objectives(lo + rng.random(6) * (hi - lo), data, seed=s)[0] for s in range(16)]
    assert plain.objectives[0] < np.median(start)
    assert resampled.runs[0].evaluations > plain.runs[0].evaluations


def test_the_mean_model_is_the_arithmetic_mean():
    np.testing.assert_allclose(nsga.mean_params([[1, 2, 3, 4, 5, 6], [3, 2, 1, 0, 1, 2]]), [2, 2, 2, 2, 3, 4])
    with pytest.raises(ValueError):
        nsga.mean_params([[1, 2, 3]])


def test_select_compare_takes_a_front_member_no_worse_than_the_reference(synthetic_participant):
    from sessions.fit.objective import mean_objectives

    data = prepare(synthetic_participant)
    weak = [0.02, 1.0, 5.0, 0.8, 2.0, 0.5]  # a sluggish, noisy learner: easy to beat
    with ThreadExecutor(2) as ex:
        res = nsga.fit(data, TINY, ex, rule="compare", reference=weak, select_seeds=3)
        assert res.rule == "compare" and "no worse than the reference" in res.note
        seeds = [task_seed(TINY.seed, nsga.SELECT_KEY, r) for r in range(3)]
        mine = mean_objectives(res.params, data, seeds)["mean"]
        ref = mean_objectives(weak, data, seeds)["mean"]
        np.testing.assert_allclose(res.objectives, mine)  # the recorded F are those common-seed means
        assert mine[0] <= ref[0] and mine[1] <= ref[1]
        # nothing qualifying on the pooled fronts has a smaller f_RE (the archive may add better ones)
        X = np.unique(np.vstack([r.front_X for r in res.runs]), axis=0)
        F = np.array([mean_objectives(x, data, seeds)["mean"] for x in X])
        ok = (F[:, 0] <= ref[0]) & (F[:, 1] <= ref[1])
        assert not ok.any() or mine[0] <= F[ok, 0].min() + 1e-12
        assert any(np.array_equal(res.params, x) for r in res.runs for x in r.archive_X)
        # a front of diverging parameter sets beats nothing: the paper's choice stands
        wild = np.array([[0.1, 100.0, 5.0, 1.0, 0.8, 0.1]])
        bad = nsga.FitRun(0, wild, np.full((1, 3), 1e6), wild, np.full((1, 3), 1e6), 1, 0.0)
        assert nsga.select_no_worse([bad], data, TINY, ex, weak, 2) is None


def test_a_warm_start_puts_the_given_parameters_first():
    from tests.analysis.conftest import TRUE

    s = TINY.scaled(population=(10, 8))
    assert nsga.initial_population(s, 0) is None
    warm = nsga.FitSettings(runs=1, seed=3, init=(tuple(TRUE),)).scaled(generations=(2, 2), population=(10, 8))
    X = nsga.initial_population(warm, 0)
    lo, hi = np.array(warm.bounds).T
    assert X.shape == (10, 6) and np.array_equal(X[0], TRUE)
    assert np.all(X >= lo) and np.all(X <= hi)
    np.testing.assert_array_equal(X, nsga.initial_population(warm, 0))  # seeded
    assert not np.array_equal(X[1:], nsga.initial_population(warm, 1)[1:])  # another run, other draws
    with pytest.raises(ValueError):
        nsga.initial_population(nsga.FitSettings(init=((9.0, 1, 1, 1, 1, 1),)), 0)  # gamma outside the box
