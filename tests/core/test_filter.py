"""The particle filter: its generator, resampling, FME, repeatability, threads, checkpoints and
whether it tracks a learner (numbers checked against independent computations)."""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from scipy import stats

from core.errors import EstimatorError
from core.filter import FilterSettings, ParticleFilter
from core.filter.kernels import fme_cloud, systematic_indices
from core.filter.particle import ready_parallel_kernel, sample_steps, weighted_quantile
from core.random import fill_normal, next_u64, seed_state, uniform
from core.model import HMLParams, fme, joint_step

PARAMS = HMLParams(0.5, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541)
W_HAT0 = 1e-4 * np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def draws(seed, n):
    state = np.empty(4, dtype=np.uint64)
    seed_state(seed, state)
    out = np.empty(n)
    fill_normal(state, out)
    return out


def test_ziggurat_draws_are_standard_normal_including_the_tail():
    x = draws(7, 2_000_000)
    assert abs(x.mean()) < 0.003 and abs(x.var() - 1) < 0.005
    assert stats.kstest(x[:200_000], "norm").pvalue > 1e-3
    # the tail beyond the base layer (r = 3.654) has its own branch in the sampler
    expected = 2 * stats.norm.sf(3.6541528853610088) * len(x)
    observed = np.sum(np.abs(x) > 3.6541528853610088)
    assert abs(observed - expected) < 5 * np.sqrt(expected)
    expected45 = 2 * stats.norm.sf(4.5) * len(x)
    assert abs(np.sum(np.abs(x) > 4.5) - expected45) < 5 * np.sqrt(expected45) + 1


def test_generator_repeats_for_a_seed_and_uniforms_are_uniform():
    np.testing.assert_array_equal(draws(3, 100), draws(3, 100))
    assert not np.array_equal(draws(3, 100), draws(4, 100))
    state = np.empty(4, dtype=np.uint64)
    seed_state(5, state)
    u = np.array([uniform(state) for _ in range(50_000)])
    assert u.min() >= 0 and u.max() < 1
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def linear_complexity(bits) -> int:
    """Berlekamp-Massey over GF(2): the length of the shortest LFSR that produces ``bits``
    (about len / 2 for random bits)."""
    s = [int(b) for b in bits]
    n = len(s)
    c, b = [1] + [0] * n, [1] + [0] * n
    L, m = 0, -1
    for i in range(n):
        d = s[i]
        for j in range(1, L + 1):
            d ^= c[j] & s[i - j]
        if d:
            t = c[:]
            for j in range(n + 1 - (i - m)):
                c[j + i - m] ^= b[j]
            if 2 * L <= i:
                L, m, b = i + 1 - L, i, t
    return L


def xoshiro256_plus_low_bits(seed: int, n: int) -> np.ndarray:
    """The lowest bit of n words of xoshiro256+ (the scrambler this generator replaced), same
    state update as :func:`core.random.next_u64`, in plain Python."""
    state = np.empty(4, dtype=np.uint64)
    seed_state(seed, state)
    s0, s1, s2, s3 = (int(v) for v in state)
    mask = 2**64 - 1
    out = []
    for _ in range(n):
        out.append((s0 + s3) & 1)
        t = (s1 << 17) & mask
        s2 ^= s0
        s3 ^= s1
        s1 ^= s2
        s0 ^= s3
        s2 ^= t
        s3 = ((s3 << 45) | (s3 >> 19)) & mask
    return np.array(out)


def test_the_low_bits_that_pick_the_ziggurat_layer_are_random():
    """The ziggurat takes its layer from bits 0-7. In xoshiro256+ the lowest bit is a plain
    LFSR of degree 256 (linear complexity 256 however many bits one looks at); xoshiro256++'s
    is not. Also the low byte's frequencies (chi-square) and its lag-1 serial correlation."""
    state = np.empty(4, dtype=np.uint64)
    seed_state(11, state)
    words = np.array([next_u64(state) for _ in range(200_000)], dtype=np.uint64)
    low = (words & np.uint64(255)).astype(int)
    assert linear_complexity(low[:1200] & 1) > 550  # random: about 600
    assert linear_complexity(xoshiro256_plus_low_bits(11, 1200)) <= 260  # the weakness it would catch
    counts = np.bincount(low, minlength=256)
    assert stats.chisquare(counts).pvalue > 1e-4
    r = np.corrcoef(low[:-1], low[1:])[0, 1]
    assert abs(r) < 4 / np.sqrt(len(low))


def test_systematic_resampling_against_searchsorted_and_clamped_at_the_end():
    rng = np.random.default_rng(0)
    for n in (1, 7, 500):
        w = rng.random(n) ** 3
        w /= w.sum()
        u = rng.random()
        out = np.empty(n, dtype=np.int64)
        systematic_indices(w, u, out)
        ref = np.minimum(np.searchsorted(np.cumsum(w), (u + np.arange(n)) / n, side="left"), n - 1)
        np.testing.assert_array_equal(out, ref)
        counts = np.bincount(out, minlength=n)
        assert np.all(counts >= np.floor(n * w) - 1) and np.all(counts <= np.ceil(n * w) + 1)
    # cumulative weights stopping short of 1 (round-off) must not index past the end
    w = np.full(10, 0.1 * (1 - 1e-9))
    out = np.empty(10, dtype=np.int64)
    systematic_indices(w, 1 - 1e-12, out)
    assert out.max() == 9 and np.all(np.diff(out) >= 0)


@pytest.mark.parametrize("residual", [False, True])
def test_fme_of_the_cloud_equals_the_matrix_definition(residual):
    rng = np.random.default_rng(1)
    phi = np.linalg.qr(rng.standard_normal((20, 4)))[0].T * np.array([[4.0], [2.9], [1.8], [1.3]])
    W = rng.standard_normal((2, 4))
    C = W @ phi
    if residual:  # like the real data: C is not exactly W Phi; W = C pinv(Phi)
        C = C + 0.5 * rng.standard_normal((2, 20))
        W = C @ np.linalg.pinv(phi)
    w_hat = rng.standard_normal((6, 2, 4))
    D = np.einsum("ij,ij->i", phi, phi)
    R = C - W @ phi
    out = np.empty(6)
    fme_cloud(w_hat, W, D, R @ R.T, np.linalg.norm(C, 2), out)
    np.testing.assert_allclose(out, [fme(C, w, phi) for w in w_hat], rtol=1e-10)


def test_weighted_quantile_and_sample_steps():
    v = np.array([3.0, 1.0, 2.0, 4.0])
    w = np.array([0.1, 0.4, 0.1, 0.4])
    assert weighted_quantile(v, w, 0.05) == 1.0
    assert weighted_quantile(v, w, 0.5) == 2.0  # cumulative 0.4, 0.5, 0.6, 1.0
    assert weighted_quantile(v, w, 0.95) == 4.0
    t = np.array([0.0, 0.01, 0.01, 0.05, 0.06, 2.0])
    np.testing.assert_array_equal(sample_steps(t, 0.01, 50), [1, 1, 0, 4, 1, 50])


def simulated_session(n_trials, seed=0):
    """A learner in joint space (the simulated participant's kernel) on a synthetic mapping,
    with glove noise: list of (t, q, x, target) per trial and the true FME after each."""
    rng = np.random.default_rng(seed)
    n = 20
    phi = np.linalg.qr(rng.standard_normal((n, 4)))[0].T * np.sqrt([[15.6], [8.4], [3.1], [1.6]])
    W = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    C = W @ phi
    targets = np.array([[0.5, 4.5], [2.5, 0.5], [2.5, 2.5], [4.5, 4.5]])
    p = PARAMS.as_array()
    q = np.zeros(n)
    x = np.array([2.5, 2.5])
    w_hat = W_HAT0.copy()
    trials, truth = [], []
    tk = 0
    for j in range(n_trials):
        target = targets[rng.integers(4)]
        u, dq = np.zeros(n), np.zeros(n)
        T = 250
        qs, xs, ts = np.empty((T, n)), np.empty((T, 2)), np.empty(T)
        for k in range(T):
            xi = rng.standard_normal(2 * n)
            joint_step(p, C, phi, W, x, w_hat, dq, u, q, target, xi[:n], xi[n:])
            qs[k] = q + 0.003 * rng.standard_normal(n)
            xs[k] = C @ qs[k] + 2.5
            ts[k] = tk * 0.01
            tk += 1
        trials.append((ts, qs, xs, target))
        truth.append(fme(C, w_hat, phi))
    return phi, W, C, trials, np.array(truth)


@pytest.fixture(scope="module")
def session():
    return simulated_session(40)


def run_filter(session, n=300, seed=5, trials=None, settings=None):
    phi, W, C, data, _ = session
    pf = ParticleFilter(PARAMS, W_HAT0, phi, W, C, settings or FilterSettings(n_particles=n), seed=seed)
    ests = [pf.update(k, *data[k]) for k in range(trials or len(data))]
    return pf, ests


def test_filter_tracks_the_learners_fme_and_its_band_covers_it(session):
    truth = session[4]
    _, ests = run_filter(session)
    mean = np.array([e.fme_mean for e in ests])
    lo = np.array([e.fme_lo for e in ests])
    hi = np.array([e.fme_hi for e in ests])
    assert truth[0] - truth[-1] > 0.2, "the learner must learn for the test to mean something"
    assert np.sqrt(np.mean((mean - truth) ** 2)) < 0.05
    assert np.mean((truth >= lo) & (truth <= hi)) >= 0.6
    assert np.all(lo <= mean) and np.all(mean <= hi)
    assert all(1 <= e.ess <= 300 for e in ests)


def test_filter_repeats_for_a_seed_in_any_thread(session):
    _, a = run_filter(session, trials=3)
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("r", run_filter(session, trials=3)[1]))
    th.start()
    th.join()
    _, c = run_filter(session, trials=3, seed=6)
    for x, y in zip(a, box["r"]):
        np.testing.assert_array_equal(x.w_hat_mean, y.w_hat_mean)
    assert not np.array_equal(a[-1].w_hat_mean, c[-1].w_hat_mean)


def test_the_parallel_setting_gives_the_same_estimates(session):
    """``FilterSettings(parallel=True)`` runs the kernel on numba's threads (a cloud of several
    blocks); the estimates are the serial kernel's, bit for bit."""
    from core.filter.kernels import BLOCK, parallel_kernels_safe

    if not parallel_kernels_safe():
        pytest.skip("LOUD SKIP: numba has no thread-safe threading layer here (tbb or omp)")
    n = 2 * BLOCK + 40
    pf, serial = run_filter(session, trials=4, settings=FilterSettings(n_particles=n))
    pp, parallel = run_filter(session, trials=4, settings=FilterSettings(n_particles=n, parallel=True))
    assert pp.kernels.parallel() and not pf.kernels.parallel(), "the setting must pick the kernel"
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a.w_hat_mean, b.w_hat_mean)
        assert a.fme_lo == b.fme_lo and a.fme_hi == b.fme_hi and a.resampled == b.resampled


def test_use_all_cores_lets_the_faster_kernel_run_with_the_same_estimates(session):
    """A session's catch-up calls ``use_all_cores`` between two trials (from another thread):
    the next trials run on both kernels in turn (the choice by time), and every estimate is
    the serial kernel's, bit for bit."""
    from core.filter.kernels import BLOCK, parallel_kernels_safe

    if not parallel_kernels_safe():
        pytest.skip("LOUD SKIP: numba has no thread-safe threading layer here (tbb or omp)")
    n = 2 * BLOCK + 40
    _, serial = run_filter(session, trials=6, settings=FilterSettings(n_particles=n))
    phi, W, C, data, _ = session
    pf = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=n), seed=5)
    ran = []
    chosen = pf.kernels.parallel
    pf.kernels.parallel = lambda: ran.append(chosen()) or ran[-1]
    switched = [pf.update(k, *data[k]) for k in range(2)]
    assert ready_parallel_kernel()  # simulate's warm-up does this
    pf.use_all_cores()
    switched += [pf.update(k, *data[k]) for k in range(2, 6)]
    # serial before the hint; then the parallel kernel (untimed: it may be loading), the
    # parallel one timed, the serial one timed, then the faster of the two
    assert ran[:5] == [False, False, True, True, False]
    for a, b in zip(serial, switched):
        np.testing.assert_array_equal(a.w_hat_mean, b.w_hat_mean)
        assert a.fme_lo == b.fme_lo and a.fme_hi == b.fme_hi and a.resampled == b.resampled


def test_use_all_cores_never_compiles_the_parallel_kernel(session, monkeypatch):
    """Compiling it takes seconds of the GIL: without a ready parallel kernel (simulate's
    warm-up readies it) the hint changes nothing and the serial kernel goes on."""
    import core.filter.particle as particle

    phi, W, C, data, _ = session
    pf = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=300), seed=5)
    pf.update(0, *data[0])
    monkeypatch.setattr(particle, "parallel_kernel_ready", lambda: False)
    pf.use_all_cores()
    pf.update(1, *data[1])
    assert not pf.kernels.parallel()


def test_the_kernel_choice_runs_the_faster_kernel_and_times_the_other_again_now_and_then():
    from core.filter.kernel_choice import RETRY_EVERY, KernelChoice

    choice = KernelChoice(parallel_setting=False)
    choice.took(False, 1.0, 100)  # the serial kernel's first trial, before the hint
    assert not choice.parallel()
    choice.all_cores()
    seen = []

    def trial(cost_per_sample):
        parallel = choice.parallel()
        seen.append(parallel)
        choice.took(parallel, cost_per_sample[parallel] * 200, 200)

    slow_parallel = {True: 2e-5, False: 1e-5}  # a busy second core: one thread is faster
    for _ in range(3 + 2 * RETRY_EVERY):
        trial(slow_parallel)
    # parallel untimed, parallel timed, serial timed; then serial, with the parallel kernel
    # timed again on every RETRY_EVERY th timed trial
    assert seen[:3] == [True, True, False]
    rest = seen[3:]
    assert rest.count(True) == 2 and all(not p for k, p in enumerate(rest) if (k + 3) % RETRY_EVERY)
    fast_parallel = {True: 0.5e-5, False: 1e-5}  # the core is free again: the retry shows it
    for _ in range(RETRY_EVERY):
        trial(fast_parallel)
    assert seen[-3:] == [True, True, True]
    fixed = KernelChoice(parallel_setting=True)  # [estimator] parallel = true: always
    fixed.all_cores()
    fixed.took(True, 1.0, 10)
    fixed.took(True, 9.0, 10)
    assert fixed.parallel()


def test_restored_checkpoint_continues_exactly(session):
    pf, full = run_filter(session, trials=6)
    pf3, _ = run_filter(session, trials=3)
    state = pf3.checkpoint()
    phi, W, C, data, _ = session
    fresh = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=300), seed=5)
    fresh.restore(state)
    assert fresh.trials_done == 3
    rest = [fresh.update(k, *data[k]) for k in range(3, 6)]
    np.testing.assert_array_equal(rest[-1].w_hat_mean, full[-1].w_hat_mean)
    assert rest[-1].fme_hi == full[-1].fme_hi


def test_bad_checkpoints_and_inputs_raise_our_errors(session):
    pf, _ = run_filter(session, trials=1)
    state = pf.checkpoint()
    phi, W, C, data, _ = session
    other = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=10), seed=5)
    with pytest.raises(EstimatorError, match="same \\[estimator\\] settings"):
        other.restore(state)
    bad = dict(state, w_hat=np.full_like(state["w_hat"], np.nan))
    with pytest.raises(EstimatorError, match="damaged"):
        pf.restore(bad)
    with pytest.raises(EstimatorError, match="expected"):
        pf.update(1, data[1][0], data[1][1][:, :5], data[1][2], data[1][3])
    with pytest.raises(EstimatorError, match="n_particles"):
        FilterSettings(n_particles=1)


def test_nan_samples_are_skipped_and_the_cloud_survives_a_blow_up(session):
    phi, W, C, data, _ = session
    pf = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=200), seed=1)
    t, q, x, target = data[0]
    q = q.copy()
    q[10:13] = np.nan
    est = pf.update(0, t, q, x, target)
    assert est.missing == 3 and est.recovered == 0
    # a cloud far outside anything the model can integrate (W_hat ~ 1e155) overflows to NaN
    state = pf.checkpoint()
    pf.restore(dict(state, w_hat=np.full_like(state["w_hat"], 1e155)))
    est = pf.update(1, *data[1])
    # its W_hat turn NaN within a step, so the cloud restarts around W_hat(0)
    assert est.recovered >= 1
    assert np.all(np.isfinite(est.w_hat_mean)) and np.isfinite(est.fme_mean)
    assert np.all(np.abs(est.w_hat_mean - W_HAT0) < 0.5)


def test_the_kernel_releases_the_gil(session):
    """While the filter runs in a worker thread, the main thread keeps counting."""
    phi, W, C, data, _ = session
    t = np.concatenate([d[0] for d in data[:8]])
    q = np.concatenate([d[1] for d in data[:8]])
    x = np.concatenate([d[2] for d in data[:8]])
    pf = ParticleFilter(PARAMS, W_HAT0, phi, W, C, FilterSettings(n_particles=3000), seed=2)
    pf.update(0, t[:20], q[:20], x[:20], data[0][3])  # compiled and warm

    done = threading.Event()

    def spin(seconds):
        """Loop iterations per second until ``done`` or ``seconds`` pass (same body both times)."""
        n, t0 = 0, time.perf_counter()
        end = t0 + seconds
        while not done.is_set() and time.perf_counter() < end:
            n += 1
        return n, time.perf_counter() - t0

    n, took = spin(0.3)
    solo = n / took

    def work():
        """Filter calls back to back for at least 0.6 s, however fast the kernel has become."""
        k, t0 = 1, time.perf_counter()
        while time.perf_counter() - t0 < 0.6:
            pf.update(k, t, q, x, data[0][3])
            k += 1
        done.set()

    th = threading.Thread(target=work)
    th.start()
    n, busy = spin(60.0)
    th.join()
    assert busy > 0.3, "the filter call must be long enough to tell"
    # a kernel holding the GIL would stop this loop for its whole duration (rate ~ 0)
    assert n / busy > 0.25 * solo, (n / busy, solo)  # about 1 with a free second core


def test_every_kernel_is_compiled_nogil_and_cached():
    """Every function the kernels module defines is a numba dispatcher with nogil and cache,
    but for the factory the two filter kernels are built from and the check of the threading
    layer (plain Python by design); the parallel kernel is a parallel one."""
    import inspect

    from numba.core.registry import CPUDispatcher

    import core.filter.kernels as kernels
    import core.random as rnd

    for mod in (kernels, rnd):
        for name, obj in vars(mod).items():
            plain = ("_tables", "_make_filter_trial", "parallel_kernels_safe")
            if inspect.isfunction(obj) and obj.__module__ == mod.__name__ and name not in plain:
                raise AssertionError(f"{mod.__name__}.{name} is not compiled")
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == mod.__name__:
                assert obj.targetoptions.get("nogil") and obj._cache.__class__.__name__ != "NullCache", name
    assert kernels.filter_trial_parallel.targetoptions.get("parallel")
    assert not kernels.filter_trial.targetoptions.get("parallel")


def test_the_weights_exponential_is_within_one_ulp_of_numpys():
    """kernels._reweigh_block writes exp out so that it vectorises; it must stay as exact."""
    from core.filter.kernels import _reweigh_block

    rng = np.random.default_rng(5)
    ll = np.concatenate([-rng.uniform(0, 708, 200_000), -rng.uniform(0, 2, 100_000),
                         [0.0, -1e-300, -708.0, -708.1, -745.0, -800.0, -np.inf, np.nan]]) + 3.0
    n = len(ll)
    logw, w, bits = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
    s1, s2 = _reweigh_block(np.uint64(0), np.uint64(n), ll, 3.0, logw, w, bits, bits.view(np.float64))
    np.testing.assert_array_equal(logw[:-1], ll[:-1] - 3.0)
    normal = logw >= -708.0
    ref = np.exp(logw[normal])
    assert np.max(np.abs(w[normal] - ref) / np.spacing(ref)) <= 1.0
    assert w[logw == 0.0][0] == 1.0
    np.testing.assert_array_equal(w[~normal], 0.0)  # below -708, -inf and NaN: weight 0
    assert s1 == pytest.approx(math.fsum(w), rel=1e-12)
    assert s2 == pytest.approx(math.fsum(w * w), rel=1e-12)
