"""SNMPC on participants who are not the planner's model: trials to an FME threshold with the
co-adapted filter's belief (parameters and W_hat drawn jointly) against the fixed mean model.

The participant is a published fit (`kamboj2024-sNN`) or `default`; the planner starts from the
population either way: the fixed filter (and so SNMPC) assumes the mean of the six fits, the
co-adapted filter learns the parameters of the `[estimator]` defaults from the population prior
and SNMPC rolls every Monte Carlo sample out with its particle's own parameters. Same seeds for
both. Printed per participant and seed: the trial at which the true FME first falls below
--threshold (or "not reached"), the final true FME and how many decisions the fallback made
(a plan late for its deadline; it should be 0, else the run measures the fallback).

    python benchmarks/coadapt_snmpc.py [--presets default,kamboj2024-s04] [--seeds 2] [--first-seed 1]
        [--trials 480] [--threshold 0.3] [--particles 500] [--horizon 3]
        [the co-adapted filter's tuning and prior options of coadapt_accuracy.py, e.g. --start-trials 2]
"""
from __future__ import annotations

import argparse

import numpy as np

from sessions.config import resolve
from sessions.config import POPULATION
from sessions.estimation import ParticleFilterEstimator
from sessions.simulate import run_without_file

from coadapt_accuracy import add_coadapt_arguments, prior_from, settings_from  # noqa: E402  (benchmarks/ is on sys.path)
from filter_accuracy import mean_model  # noqa: E402


def fallback_summary(fallback) -> str:
    """How many decisions the fallback made and in which trials (1-based), e.g. "3 (trials 1 to 2, 40)"."""
    trials = np.flatnonzero(fallback) + 1
    if not len(trials):
        return "0"
    runs = np.split(trials, np.flatnonzero(np.diff(trials) > 1) + 1)
    return f"{len(trials)} (trials " + ", ".join(
        str(r[0]) if len(r) == 1 else f"{r[0]} to {r[-1]}" for r in runs) + ")"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="default,kamboj2024-s04")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--threshold", type=float, default=0.3)
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--horizon", type=int, default=3)
    add_coadapt_arguments(ap)
    args = ap.parse_args()
    pooled = mean_model(list(POPULATION))
    prior = prior_from(args)
    settings, coadapt = settings_from(args)
    results = {}
    for name in args.presets.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            config = resolve({"session.seed": seed, "session.model": name, "session.curriculum": "snmpc",
                              "curriculum.settings": {"horizon": args.horizon},
                              "protocol.blocks": max(1, args.trials // 60),
                              "protocol.trials_per_block": min(60, args.trials)})
            for tag, est in (("fixed", ParticleFilterEstimator(pooled, settings)),
                             ("coadapt", ParticleFilterEstimator(pooled, settings, coadapt, prior))):
                run = run_without_file(config, est)
                fme = run["fme"]
                below = np.flatnonzero(fme < args.threshold)
                reached = int(below[0]) + 1 if len(below) else None
                results.setdefault((name, tag), []).append(reached)
                print(f"{name} seed {seed} {tag}: trials to FME {args.threshold:g} "
                      f"{reached if reached else 'not reached'}, final FME {fme[-1]:.3f}, "
                      f"fallback decisions {fallback_summary(run['fallback'])}", flush=True)
    print(f"\n| participant | fixed mean model: trials to FME {args.threshold:g} | co-adapted |")
    print("| --- | --- | --- |")
    for name in args.presets.split(","):
        cells = []
        for tag in ("fixed", "coadapt"):
            r = results[(name, tag)]
            cells.append(", ".join(str(v) if v else "not reached" for v in r))
        print(f"| {name} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
