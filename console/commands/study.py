"""``study``: many simulated sessions (curricula x horizons x taus x seeds), a CSV summary and
plots (the paper's simulation study, Figs. 2b and 5)."""
from __future__ import annotations

from pathlib import Path

from core.errors import ConfigError


def _list(kind, convert):
    def parse(text):
        try:
            values = [convert(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise ConfigError(f"--{kind} must be a comma-separated list, got {text!r}") from None
        if not values:
            raise ConfigError(f"--{kind} is empty")
        return values
    return parse


def add_parser(sub):
    p = sub.add_parser("study", help="run a simulation study of curricula and write CSV summaries and a plot",
                       description="Run simulated sessions for every curriculum x horizon x tau x seed "
                                   "in parallel and write runs.csv, summary.csv and fme.png.")
    p.add_argument("--curricula", default="random,heuristic,snmpc",
                   help="comma-separated curriculum names (default random,heuristic,snmpc)")
    p.add_argument("--horizons", default="4", help="SNMPC horizons P, comma-separated (default 4)")
    p.add_argument("--taus", default="", help="SNMPC softmin temperatures to sweep, comma-separated "
                                              "(default: the plugin's, 0.2)")
    p.add_argument("--runs", type=int, default=10, help="seeds per group (default 10)")
    p.add_argument("--seed", type=int, default=1, help="first seed (default 1)")
    p.add_argument("--trials", type=int, default=480, help="trials per session (default 480)")
    p.add_argument("--model", default="default", help="the simulated participant's model preset")
    p.add_argument("--planner-model", default="",
                   help="model preset the filter and the SNMPC planner assume (default: the participant's)")
    p.add_argument("--calibration", default="synthetic",
                   help="'synthetic' (calibrate on the simulated ASL postures) or the path of the public "
                        ".mat data to use that participant's C and Phi")
    p.add_argument("--samples", type=int, help="SNMPC Monte Carlo samples M (default: the plugin's)")
    p.add_argument("--after-trial", action="store_true",
                   help="SNMPC plans after each trial ends, as in the paper (default: plans ahead)")
    p.add_argument("--no-estimator", action="store_true",
                   help="run SNMPC without the particle filter (on its open-loop belief)")
    p.add_argument("--rotations", metavar="THETAS",
                   help="misalignment sweep: for each theta (degrees, -180..180, comma-separated) the "
                        "--model learner starting at W_hat(0) = s R(theta) W, with the oracle bound "
                        "(see the leverage command) beside the curricula; writes sweep.csv and sweep.png")
    p.add_argument("--no-oracle", action="store_true", help="with --rotations: skip the oracle bound")
    p.add_argument("--threshold", type=float, default=0.2, help="FME threshold (default 0.2)")
    p.add_argument("--workers", type=int, default=0, help="parallel runs (default: one per core)")
    p.add_argument("--dask", action="store_true",
                   help="run on a local Dask cluster of --workers processes (needs the cluster extra)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask cluster at ADDRESS, e.g. tcp://host:8786 (needs the cluster extra)")
    p.add_argument("--out", required=True, help="folder for runs.csv, summary.csv and fme.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from plugins import registry
    from sessions.resources import load_preset
    from sessions.study import (build_specs, check_rotations, rotated_preset, run_study, sweep_table,
                                write_outputs, write_sweep)

    curricula = _list("curricula", str.strip)(args.curricula)
    known = registry.available()
    unknown = [c for c in curricula if c not in known]
    if unknown:
        raise ConfigError(f"--curricula names {', '.join(unknown)}; known curricula: {', '.join(sorted(known))}")
    horizons = _list("horizons", int)(args.horizons)
    taus = _list("taus", float)(args.taus) if args.taus else [None]
    if args.workers < 0 or not 0 < args.threshold < 1:
        raise ConfigError("--workers must be >= 0 and --threshold between 0 and 1")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder")
    settings = {"samples": args.samples} if args.samples is not None else {}
    rotations = check_rotations(_list("rotations", float)(args.rotations)) if args.rotations else [None]
    load_preset(args.model)  # an unknown preset is one line before anything is written
    specs, points = [], []
    for theta in rotations:
        model = args.model if theta is None else str(rotated_preset(args.model, theta, out / "presets"))
        specs += build_specs(curricula, args.runs, args.trials, horizons=horizons, taus=taus,
                             model=model, planner_model=args.planner_model,
                             calibration=args.calibration, seed0=args.seed,
                             plan_ahead=not args.after_trial, estimator=not args.no_estimator,
                             snmpc_settings=settings, rotation_deg=theta)
        if theta is not None:
            points.append(_oracle_point(theta, model, args))
    results = run_study(specs, workers=args.workers, progress=not args.quiet, dask=args.dask,
                        scheduler=args.scheduler)
    title = f"participant '{args.model}'" + (f", planner '{args.planner_model}'" if args.planner_model else "")
    if args.calibration != "synthetic":
        title += f", calibration {Path(args.calibration).name}"
    paths, rows = write_outputs(results, out, args.threshold, title)
    for row in rows:
        print(f"{row['group']:<28} trials to FME {args.threshold:g}: "
              f"{row['trials_to_threshold_mean']:.1f} +- {row['trials_to_threshold_ci95']:.1f} "
              f"({row['reached']}/{row['runs']} reached), final FME {row['final_fme_mean']:.3f}")
    if points:
        table = sweep_table(points, results, args.threshold)
        paths.update(write_sweep(table, out, f"When do curricula matter? participant '{args.model}'"))
        _print_sweep(table)
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    failed = [r for r in results if r.status != "completed"]
    return 1 if failed else 0


def _oracle_point(theta: float, model: str, args):
    """The sweep point of one theta, with the oracle bound unless --no-oracle."""
    from sessions.leverage import learner_for, run_leverage, summary_rows
    from sessions.study import SweepPoint

    learner = learner_for(model, args.calibration, args.seed)
    rows = ()
    if not args.no_oracle:
        if not args.quiet:
            print(f"theta = {theta:g}: the oracle bound over {args.runs} runs ...", flush=True)
        rows = tuple(summary_rows(run_leverage(learner, args.runs, args.trials, args.threshold,
                                               seed0=args.seed, workers=args.workers), args.trials))
    return SweepPoint(theta, Path(model), learner.fme(learner.w_hat0), rows)


def _print_sweep(table: list[dict]) -> None:
    gains = [k for k in dict.fromkeys(k for row in table for k in row) if k.endswith(" gain") and k != "oracle_gain"]
    print(f"{'theta':>6} {'FME(0)':>7} {'oracle':>8} " + " ".join(f"{g[:-5]:>14}" for g in gains))
    for row in table:
        print(f"{row['theta_deg']:6g} {row['fme_start']:7.3f} {row['oracle_gain']:+8.1%} "
              + " ".join(f"{row.get(g, float('nan')):+14.1%}" for g in gains))
