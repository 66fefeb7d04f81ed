"""``leverage``: how much could any curriculum speed this learner up? Random against planners
that know the learner's true state (:mod:`sessions.leverage`); a table with 95 % intervals, a
CSV and a PNG. Run it before spending a human study on a new mapping or model."""
from __future__ import annotations

import csv
import time
from pathlib import Path

from core.errors import ConfigError


def add_parser(sub):
    from sessions.leverage import PLANNERS

    p = sub.add_parser("leverage", help="bound what any curriculum can gain for a learner (oracle planners)",
                       description="Trials to the FME threshold for the random curriculum and for greedy "
                                   "tree searches that know the learner's true state; the best one's gain "
                                   "bounds what any curriculum can achieve. Writes leverage.csv and "
                                   "leverage.png into --out.")
    p.add_argument("--model", default="default", help="the learner's model preset, name or .toml (default: default)")
    p.add_argument("--calibration", default="synthetic",
                   help="'synthetic' (the simulated participant's ASL calibration) or the public .mat data "
                        "for that participant's C and Phi (default synthetic)")
    p.add_argument("--runs", type=int, default=10, help="seeds per planner (default 10)")
    p.add_argument("--seed", type=int, default=1, help="first seed (default 1)")
    p.add_argument("--trials", type=int, default=480, help="trials at most per run (default 480)")
    p.add_argument("--threshold", type=float, default=0.2, help="FME threshold (default 0.2)")
    p.add_argument("--planners", default=",".join(PLANNERS), help=f"comma-separated, from {', '.join(PLANNERS)}")
    p.add_argument("--workers", type=int, default=0, help="parallel runs (default: one per core)")
    p.add_argument("--out", required=True, help="folder for leverage.csv and leverage.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from sessions.leverage import check_arguments, learner_for, oracle_gain, plot_leverage, run_leverage, summary_rows

    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    check_arguments(args.runs, args.trials, args.threshold, planners)
    if args.workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder")
    learner = learner_for(args.model, args.calibration, args.seed)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = run_leverage(learner, args.runs, args.trials, args.threshold, planners, args.seed,
                           args.workers, progress=not args.quiet)
    rows = summary_rows(results, args.trials)
    wall = time.perf_counter() - t0
    print(f"learner '{learner.name}' ({args.calibration} calibration), FME at the start "
          f"{learner.fme(learner.w_hat0):.3f}; trials to FME {args.threshold:g} over {args.runs} runs "
          f"(not reached by trial {args.trials} counts as {args.trials + 1})")
    print(f"{'planner':<12} {'mean':>7} {'95 % CI':>9} {'median':>7} {'reached':>8} {'gain':>7}")
    for row in rows:
        print(f"{row['planner']:<12} {row['trials_mean']:7.1f} {'+-':>3}{row['trials_ci95']:5.1f} "
              f"{row['trials_median']:7.0f} {row['reached']:>4}/{row['runs']:<3} {row['gain_vs_random']:+7.1%}"
              + ("  <- bound" if row["bound"] else ""))
    print(f"oracle bound: at most {oracle_gain(rows):.1%} fewer trials than random for any curriculum "
          f"({wall:.0f} s)")
    with open(out / "leverage.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_leverage(rows, out / "leverage.png", f"learner '{learner.name}', {args.runs} runs", args.threshold)
    print(f"wrote {out / 'leverage.csv'}, {out / 'leverage.png'}")
    return 0
