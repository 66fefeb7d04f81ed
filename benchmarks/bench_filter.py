"""Particle-filter speed on one core: glove samples per second for N = 1000, 2000, 5000, 10000
particles (acceptance: >= 2000 samples/s, 20 x real time, at N = 2000), and the ratio against
the plain NumPy version of the same filter (the oracle of tests/core/test_filter_numpy.py), and
the parallel kernel on all of numba's threads (both cores here; the same results bit for bit).

The trial is a synthetic one of the model itself (tests/core/test_filter_numpy.py) of --samples
samples; each figure is the best of a few runs. The machine may be shared: run it when nothing
else is busy.

    python benchmarks/bench_filter.py [--sizes 1000 2000 5000 10000] [--samples 3000]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "core"))

from test_filter_numpy import numpy_filter_trial, synthetic_trial  # noqa: E402

from core.filter.kernels import filter_trial, filter_trial_parallel, parallel_kernels_safe  # noqa: E402


def inputs(n, samples):
    p, W, D, z_obs, xs, steps, target, _ = synthetic_trial(T=samples, gaps=False)
    rng = np.random.default_rng(0)
    w0 = np.array([[0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.4, 0.0]]) + 0.02 * rng.standard_normal((n, 2, 4))
    tune = (0.003, 0.5 * n, 0.1, 1e-3, 0.05, np.zeros(8))
    return p, W, D, z_obs, xs, steps, target, w0, tune


def time_numba(n, samples, repeat=3, clock=time.perf_counter, parallel=False):
    """Samples per second of the numba filter (best of ``repeat`` runs), timed with ``clock``
    (wall time by default; ``time.thread_time`` counts only this thread's CPU, which a shared
    machine does not inflate); ``parallel``: the kernel on numba's threads (wall time only)."""
    kernel = filter_trial_parallel if parallel else filter_trial
    p, W, D, z_obs, xs, steps, target, w0, tune = inputs(n, samples)
    best = np.inf
    for _ in range(repeat):
        w, lw = w0.copy(), np.zeros(n)
        s, d, z = (np.zeros((n, 4)) for _ in range(3))
        t0 = clock()
        kernel(p, W, D, 0.003, z_obs, xs, steps, target, w, lw, s, d, z, np.uint64(1), *tune)
        best = min(best, clock() - t0)
    return samples / best


def time_numpy(n, samples, repeat=2):
    p, W, D, z_obs, xs, steps, target, w0, tune = inputs(n, samples)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        numpy_filter_trial(p, W, D, 0.003, z_obs, xs, steps, target, w0, np.zeros(n), 1, *tune)
        best = min(best, time.perf_counter() - t0)
    return samples / best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000])
    ap.add_argument("--samples", type=int, default=3000, help="samples per timed run")
    ap.add_argument("--numpy-samples", type=int, default=300, help="samples per NumPy run (slow)")
    args = ap.parse_args()
    parallel = parallel_kernels_safe()
    time_numba(100, 50)  # compile / load the cache outside the timing
    if parallel:
        time_numba(100, 50, parallel=True)
    print(f"{'N':>6} {'numba samples/s':>16} {'x real time':>12} {'numpy samples/s':>16} {'ratio':>7} "
          f"{'all threads, x real time':>25}")
    for n in args.sizes:
        fast = time_numba(n, args.samples)
        slow = time_numpy(n, args.numpy_samples)
        both = f"{time_numba(n, args.samples, parallel=True) / 100:.1f}" if parallel else "(no tbb/omp)"
        print(f"{n:>6} {fast:>16.0f} {fast / 100:>12.1f} {slow:>16.1f} {fast / slow:>7.1f} {both:>25}",
              flush=True)
        if n == 2000:
            print(f"       N = 2000: {'meets' if fast >= 2000 else 'MISSES'} the 2000 samples/s target")


if __name__ == "__main__":
    main()
