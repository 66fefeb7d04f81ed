"""How much can any curriculum speed up the ``default`` participant? An upper-bound analysis.

The SNMPC curriculum of a real session sees the learner only through the particle filter. This
script removes that handicap: the planner is handed the simulated learner's *true* state (cursor
and W_hat), so what it cannot gain here no estimator can give it. Both parts run the HML model
in the synergy reduction (``core.rollout.synergy_trial``) on the mapping of the synthetic ASL
calibration of the ``default`` preset, i.e. the same learner as ``simulate`` without the glove
noise and the joint-space kernel.

1. *Per-trial leverage* (``--leverage``): at trials 0, 50, ..., 250 of one random-curriculum
   run, the mean FME drop over the next trial for each of the three admissible targets, from
   ``--leverage-samples`` noise draws each. Large differences mean the choice of one target
   matters for that trial.
2. *Oracle planners* (``--runs``): trials to FME ``--threshold`` for the random curriculum and
   for greedy tree searches (tau = 0) on the true state, with the stage cost on the paper's
   ``||W_tilde||_2`` ("w") and on the FME itself ("fme"), horizon 1 and 2, M = 16 (P = 1) or
   8 (P >= 2) samples. Each run is one seed, the same seeds for every planner.

``--set name=value,...`` replaces parameters of the preset (names of
:class:`core.model.HMLParams`), e.g. the paper's fitted values.

    python benchmarks/curriculum_leverage.py [--runs 40] [--trials 420] [--planners random,w P=1]
        [--set eta=0.6348,k_P=11.34] [--no-leverage]

About 6 minutes on 2 cores with the defaults.
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from core.curriculum import admissible
from core.game import TARGETS
from core.model import DT, HMLParams, fme_synergy
from core.planning import N_BRANCH, propagate, q_values, re_index, softmin, tree_costs
from core.rollout import synergy_trial
from sessions.config import resolve
from sessions.resources import load_preset
from sessions.simulate import build_simulated
from sessions.study import mean_ci

MAX_STEPS = 3001  #: a simulated trial ends after 30 s whatever happens (it never does here)
PLAN_STEPS = 1001  #: the planner's rollout limit, the plugin's default of 10 s
#: planner name -> (skill norm, horizon P, samples M); None = the random curriculum
PLANNERS = {"random": None, "w P=1": ("w", 1, 16), "w P=2": ("w", 2, 8), "w P=3": ("w", 3, 8),
            "fme P=1": ("fme", 1, 16), "fme P=2": ("fme", 2, 8)}


def default_learner(overrides: dict[str, float]):
    """(params, W, D, ||C||_2, W_hat(0)) of the ``default`` preset on its synthetic calibration,
    with the parameters in ``overrides`` replaced."""
    config = resolve({"protocol.blocks": 1, "protocol.trials_per_block": 1, "estimator.enabled": False})
    session = build_simulated(config, None)
    session.runner.run()
    mapping = session.runner.mapping
    preset = load_preset("default")
    W, D = np.asarray(mapping.W, float), np.asarray(mapping.D, float)
    params = dataclasses.replace(preset.params, **overrides)
    return params.as_array(), W, D, fme_synergy(W, D), preset.w_hat0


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


def leverage(learner, samples: int, seed: int = 3):
    """Print the mean one-trial FME drop per candidate target along a random run."""
    p, W, D, c_norm, w0 = learner
    rng = np.random.default_rng(seed)
    x, w, cur = TARGETS[2].copy(), w0.copy(), 2
    buf = np.empty((MAX_STEPS, 2))
    for k in range(251):
        if k % 50 == 0:
            f0 = fme_synergy(w - W, D) / c_norm
            cells = []
            for t in admissible(cur):
                xs, ws = np.tile(x, (samples, 1)), np.tile(w, (samples, 1, 1))
                seeds = (np.arange(samples) + 10_000 * k).reshape(samples, 1)
                propagate(p, W, D, xs, ws, np.array([t]), seeds, PLAN_STEPS)
                drop = f0 - np.array([fme_synergy(ws[m] - W, D) for m in range(samples)]) / c_norm
                cells.append(f"to {t}: {drop.mean() * 1e3:5.2f} ± {drop.std() / np.sqrt(samples) * 1e3:4.2f}")
            print(f"  trial {k:3d}, FME {f0:.3f}, at target {cur}; mean drop x 1e3 " + ", ".join(cells),
                  flush=True)
        nxt = admissible(cur)[rng.integers(N_BRANCH)]
        synergy_trial(p, W, D, x, w, TARGETS[nxt].copy(), int(rng.integers(2**31 - 1)), MAX_STEPS, buf)
        cur = nxt


def trials_to_threshold(learner, planner, seed: int, trials: int, threshold: float) -> int:
    """Trials until the true FME first falls below ``threshold`` (``trials + 1`` if never)."""
    p, W, D, c_norm, w0 = learner
    rng = np.random.default_rng(seed)
    x, w, cur = TARGETS[2].copy(), w0.copy(), 2
    buf = np.empty((MAX_STEPS, 2))
    betas = np.array([100.0, 0.0, 0.0, 1.0])
    for k in range(trials):
        candidates = admissible(cur)
        if planner is None:
            nxt = candidates[rng.integers(N_BRANCH)]
        else:
            norm, horizon, m = planner
            weights = np.ones(4) if norm == "w" else D / c_norm**2
            seeds = rng.integers(0, 2**31 - 1, size=(m, horizon))
            costs = np.empty((m, N_BRANCH**horizon))
            tree_costs(p, W, D, weights, np.tile(x, (m, 1)), np.tile(w, (m, 1, 1)), cur, horizon, seeds,
                       PLAN_STEPS, betas, re_index(p[DT]), costs)
            nxt = candidates[int(np.argmax(softmin(q_values(costs), 0.0)))]
        synergy_trial(p, W, D, x, w, TARGETS[nxt].copy(), int(rng.integers(2**31 - 1)), MAX_STEPS, buf)
        cur = nxt
        if fme_synergy(w - W, D) / c_norm < threshold:
            return k + 1
    return trials + 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--trials", type=int, default=420)
    ap.add_argument("--threshold", type=float, default=0.2)
    ap.add_argument("--leverage-samples", type=int, default=3000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--planners", default=",".join(PLANNERS), help=f"from {', '.join(PLANNERS)}")
    ap.add_argument("--set", default="", help="parameter overrides, e.g. eta=0.6348,k_P=11.34")
    ap.add_argument("--no-leverage", action="store_true", help="skip part 1")
    args = ap.parse_args()
    unknown = set(args.planners.split(",")) - set(PLANNERS)
    if unknown:
        raise SystemExit(f"--planners: unknown {sorted(unknown)}; choose from {', '.join(PLANNERS)}")
    overrides = parse_overrides(args.set)
    learner = default_learner(overrides)
    print(f"default preset{' with ' + args.set if overrides else ''}")
    if not args.no_leverage:
        print("1. mean FME drop over one trial per candidate target (oracle state, x 1e-3 ± SE)")
        leverage(learner, args.leverage_samples)
    print(f"2. trials to FME {args.threshold} with the true state known, {args.runs} seeds "
          f"(never reached counts as {args.trials + 1})")
    names = args.planners.split(",")
    base = None  # mean of the first planner named, the reference of the others
    for name in names:
        planner = PLANNERS[name]
        start = time.perf_counter()
        with ThreadPoolExecutor(args.workers) as pool:
            t = np.array(list(pool.map(lambda s: trials_to_threshold(learner, planner, s, args.trials,
                                                                     args.threshold),
                                       range(1, args.runs + 1))))
        mean, half = mean_ci(t)
        base = mean if base is None else base
        print(f"  {name:8s} mean {mean:6.1f} ± {half:5.1f} "
              f"(95 % CI), median {np.median(t):5.0f}; {1 - mean / base:+.1%} fewer than {names[0]} "
              f"({time.perf_counter() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
