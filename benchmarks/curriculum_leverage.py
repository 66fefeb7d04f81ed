"""Per-trial leverage of the target choice, and the oracle bound, for a model preset.

The oracle bound itself is the ``leverage`` command (:mod:`sessions.leverage`: random against
greedy tree searches that know the learner's true state). This script adds what a developer
studying a learner wants beside it:

1. *Per-trial leverage* (``--leverage``): at trials 0, 50, ..., 250 of one random-curriculum
   run, the mean FME drop over the next trial for each of the three admissible targets, from
   ``--leverage-samples`` noise draws each. Large differences mean the choice of one target
   matters for that trial.
2. *Oracle planners* (``--runs``): :func:`sessions.leverage.run_leverage` with the planners
   named, on a preset whose parameters ``--set`` may change.

``--set name=value,...`` replaces parameters of the preset (names of
:class:`core.model.HMLParams`), e.g. the paper's fitted values.

    python benchmarks/curriculum_leverage.py [--model default] [--runs 10] [--trials 480]
        [--planners "random,oracle P=1"] [--set eta=0.6348,k_P=11.34] [--no-leverage]
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from core.curriculum import admissible
from core.game import TARGETS
from core.model import HMLParams
from core.planning import N_BRANCH, propagate
from core.rollout import synergy_trial
from sessions.leverage import MAX_STEPS, PLAN_STEPS, PLANNERS, learner_for, run_leverage, summary_rows


def parse_overrides(text: str) -> dict[str, float]:
    """``"eta=0.63,k_P=11"`` -> {"eta": 0.63, "k_P": 11.0}; names checked against HMLParams."""
    names = {f.name for f in dataclasses.fields(HMLParams)}
    out = {}
    for item in filter(None, text.split(",")):
        name, _, value = item.partition("=")
        if name.strip() not in names:
            raise SystemExit(f"--set: unknown parameter {name!r}; choose from {sorted(names)}")
        out[name.strip()] = float(value)
    return out


def with_overrides(learner, overrides: dict[str, float]):
    """The learner with the parameters in ``overrides`` replaced."""
    params = dataclasses.replace(HMLParams.from_array(learner.p), **overrides)
    return dataclasses.replace(learner, p=params.as_array())


def leverage(learner, samples: int, seed: int = 3):
    """Print the mean one-trial FME drop per candidate target along a random run."""
    p, W, D = learner.p, learner.W, learner.D
    rng = np.random.default_rng(seed)
    x, w, cur = TARGETS[2].copy(), learner.w_hat0.copy(), 2
    buf = np.empty((MAX_STEPS, 2))
    for k in range(251):
        if k % 50 == 0:
            f0 = learner.fme(w)
            cells = []
            for t in admissible(cur):
                xs, ws = np.tile(x, (samples, 1)), np.tile(w, (samples, 1, 1))
                seeds = (np.arange(samples) + 10_000 * k).reshape(samples, 1)
                propagate(p, W, D, xs, ws, np.array([t]), seeds, PLAN_STEPS)
                drop = f0 - np.array([learner.fme(ws[m]) for m in range(samples)])
                cells.append(f"to {t}: {drop.mean() * 1e3:5.2f} ± {drop.std() / np.sqrt(samples) * 1e3:4.2f}")
            print(f"  trial {k:3d}, FME {f0:.3f}, at target {cur}; mean drop x 1e3 " + ", ".join(cells),
                  flush=True)
        nxt = admissible(cur)[rng.integers(N_BRANCH)]
        synergy_trial(p, W, D, x, w, TARGETS[nxt].copy(), int(rng.integers(2**31 - 1)), MAX_STEPS, buf)
        cur = nxt


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="default")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--threshold", type=float, default=0.2)
    ap.add_argument("--leverage-samples", type=int, default=3000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--planners", default=",".join(PLANNERS), help=f"from {', '.join(PLANNERS)}")
    ap.add_argument("--set", default="", help="parameter overrides, e.g. eta=0.6348,k_P=11.34")
    ap.add_argument("--no-leverage", action="store_true", help="skip part 1")
    args = ap.parse_args()
    learner = with_overrides(learner_for(args.model), parse_overrides(args.set))
    print(f"preset {args.model}{' with ' + args.set if args.set else ''}, FME at the start {learner.fme(learner.w_hat0):.3f}")
    if not args.no_leverage:
        print("1. mean FME drop over one trial per candidate target (oracle state, x 1e-3 ± SE)")
        leverage(learner, args.leverage_samples)
    print(f"2. trials to FME {args.threshold} with the true state known, {args.runs} seeds "
          f"(never reached counts as {args.trials + 1})")
    start = time.perf_counter()
    planners = args.planners.split(",")
    rows = summary_rows(run_leverage(learner, args.runs, args.trials, args.threshold, planners,
                                     workers=args.workers), args.trials)
    for row in rows:
        print(f"  {row['planner']:10s} mean {row['trials_mean']:6.1f} ± {row['trials_ci95']:5.1f} (95 % CI), "
              f"median {row['trials_median']:5.0f}; {row['gain_vs_random']:+.1%} fewer than random")
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
