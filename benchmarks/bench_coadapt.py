"""Speed of the co-adapted filter against the fixed-model filter, in the same run, on one core.

Ten trials of a simulated `default` session are recorded once; each filter (N particles)
filters them after a warm-up (numba compiled and cached). Printed: samples per second and the
multiple of real time (100 samples/s) of the fixed filter and of the co-adapted one's
sequential kernel (what it runs after its start), as islands (the default, ``--island-size``),
as one cloud of all N (``coadapt_island_size = 0``) and with its islands side by side on all
cores (``parallel = true``). Acceptance for the co-adapted filter at N = 2000 on one core:
>= 2000 samples/s (20 x real time). Then the tempered start of the co-adapted filter
(``--start-trials`` trials, :mod:`core.filter.tempered_start`, an option): the seconds each
of its trials takes against the trial's own duration, and the lag the estimate has behind the
session when the start ends. Run on a quiet machine; under load the figures drop.

    python benchmarks/bench_coadapt.py [--particles 2000] [--trials 10] [--repeats 3] [--start-trials 2]
        [--island-size 500]
"""
from __future__ import annotations

import argparse
import os
import time

from core.filter import FilterSettings, ParticleFilter
from core.filter.coadapt import CoadaptSettings, CoadaptiveFilter
from sessions.config import POPULATION
from sessions.estimation import population_prior
from sessions.resources import load_preset

from coadapt_accuracy import record  # noqa: E402  (benchmarks/ is on sys.path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--start-trials", type=int, default=2, help="trials of the tempered start timed (0: none)")
    ap.add_argument("--island-size", type=int, default=CoadaptSettings().island_size,
                    help="particles per island of the co-adapted filter")
    args = ap.parse_args()
    mapping, trials, _ = record("default", 1, args.trials)
    preset = load_preset("default")
    samples = sum(len(tr[0]) for tr in trials)
    common = (preset.params, preset.w_hat0(mapping.W), mapping.phi, mapping.W, mapping.C)
    settings = FilterSettings(n_particles=args.particles)
    prior = population_prior(POPULATION)
    islands = CoadaptSettings(start_trials=0, island_size=args.island_size)
    one = CoadaptSettings(start_trials=0, island_size=0)
    on_all_cores = FilterSettings(n_particles=args.particles, parallel=True)
    m = islands.islands(args.particles)
    make = {"fixed": lambda: ParticleFilter(*common, settings, seed=1),
            f"co-adapted, {m} islands": lambda: CoadaptiveFilter(*common, prior, settings, islands, seed=1),
            "co-adapted, one cloud": lambda: CoadaptiveFilter(*common, prior, settings, one, seed=1),
            f"co-adapted, {m} islands on all cores": lambda: CoadaptiveFilter(
                *common, prior, on_all_cores, islands, seed=1)}
    print(f"{samples} samples in {len(trials)} trials, N = {args.particles}, load average "
          f"{os.getloadavg()[0]:.1f}")
    for name, new in make.items():
        new().update(0, *trials[0])  # warm-up
        best = 0.0
        for _ in range(args.repeats):
            f = new()
            t0 = time.perf_counter()
            for k, tr in enumerate(trials):
                f.update(k, *tr)
            best = max(best, samples / (time.perf_counter() - t0))
        print(f"{name}: {best:.0f} samples/s ({best / 100:.0f} x real time), best of {args.repeats}")
    co = CoadaptSettings(start_trials=args.start_trials, island_size=args.island_size)
    f = CoadaptiveFilter(*common, prior, settings, co, seed=1)
    done = played = 0.0  # when the filter is done with the trials so far / when they ended (s)
    for k in range(min(co.start_trials, len(trials))):
        t0 = time.perf_counter()
        est = f.update(k, *trials[k])
        took, lasted = time.perf_counter() - t0, len(trials[k][0]) / 100
        played += lasted
        done = max(done, played) + took  # a trial is filtered once it has ended
        print(f"tempered start, trial {k + 1}: {took:.1f} s for a trial of {lasted:.1f} s "
              f"({est.resampled} temperatures, {co.start_moves} moves each)")
    if co.start_trials:
        print(f"the start's last estimate comes {done - played:.0f} s after its trial ends (the sequential "
              "kernel then catches up at the speed above)")


if __name__ == "__main__":
    main()
