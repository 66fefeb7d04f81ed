"""``fit``: fit the HML model to participants' sessions with NSGA-II and write a model preset
(the paper's appendix); several files also give the population mean model."""
from __future__ import annotations

from core.errors import ConfigError


def _pair(kind, text):
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or min(values) < 1:
        raise ConfigError(f"--{kind} takes one or two positive integers (exploration,exploitation), got {text!r}")
    return tuple(values)


def _bounds(items):
    from sessions.fit.nsga import BOUNDS
    from sessions.fit.objective import NAMES

    bounds = dict(BOUNDS)
    for item in items or []:
        key, _, rng = item.partition("=")
        lo, _, hi = rng.partition(":")
        if key not in bounds:
            raise ConfigError(f"--bounds names '{key}'; the fitted parameters are {', '.join(NAMES)}")
        try:
            lo, hi = float(lo), float(hi)
        except ValueError:
            raise ConfigError(f"--bounds {item!r} must look like {key}=LOW:HIGH") from None
        if not 0 <= lo < hi:
            raise ConfigError(f"--bounds {item!r}: need 0 <= LOW < HIGH")
        bounds[key] = (lo, hi)
    return tuple(bounds[n] for n in NAMES)


def add_parser(sub):
    p = sub.add_parser("fit", help="fit the HML model to session files with NSGA-II and write a preset",
                       description="Fit [gamma, eta, mu, k_P, sigma_u, sigma_q] to each participant's trials "
                                   "with the paper's two-phase NSGA-II (objectives f_RE, f_SoT, f_TE) and "
                                   "write a model preset; with several files, also the population mean "
                                   "model. Defaults are the paper's settings (hours of CPU); scale them "
                                   "down with --generations, --population and --runs. Needs the fit "
                                   "extra; runs on Dask when the cluster extra is installed.")
    p.add_argument("files", nargs="*", metavar="FILE", help="session files (.h5) and/or the public .mat data")
    p.add_argument("--out", required=True, help="preset file to write (.toml)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--name", help="preset name (default fit-<participant>, or fit-mean)")
    p.add_argument("--runs", type=int, default=10, help="independent NSGA-II runs per participant (default 10)")
    p.add_argument("--generations", default="250,250",
                   help="generations of the exploration and exploitation phases (default 250,250)")
    p.add_argument("--population", default="256,128",
                   help="population of the exploration and exploitation phases (default 256,128)")
    p.add_argument("--resample-every", type=int, default=5,
                   help="re-estimate the front's objectives every N exploitation generations (default 5; 0 = never)")
    p.add_argument("--resamples", type=int, default=3, help="fresh evaluations per re-estimate (default 3)")
    p.add_argument("--bounds", action="append", metavar="NAME=LOW:HIGH",
                   help="search range of a parameter (repeatable), e.g. --bounds k_P=0.1:5")
    p.add_argument("--a", type=float, default=10.0, help="perceptual recency a, 1/s (fixed, default 10)")
    p.add_argument("--carry-cursor", action="store_true",
                   help="model trials start where the model's previous trial ended (the authors' session "
                        "code) instead of where the participant's did")
    p.add_argument("--seed", type=int, default=1, help="seed of the whole fit (default 1)")
    p.add_argument("--verify", type=int, default=10,
                   help="seeds on which the chosen parameters are re-evaluated (default 10)")
    p.add_argument("--compare", metavar="PRESET",
                   help="also evaluate this preset (name or .toml) on the same seeds, e.g. kamboj2024-s01")
    p.add_argument("--init", nargs="+", metavar="PRESET",
                   help="warm start: put these presets' parameters into every run's first population "
                        "(e.g. the published kamboj2024-s01 ... s06)")
    p.add_argument("--select", choices=("paper", "compare"), default="paper",
                   help="paper: the appendix's rule (default); compare: the least-f_RE front member no worse "
                        "than the --compare preset on f_RE and f_SoT (re-estimated on --select-seeds seeds)")
    p.add_argument("--select-seeds", type=int, default=5,
                   help="seeds shared by the front and the reference for --select compare (default 5)")
    p.add_argument("--mean-of", nargs="+", metavar="PRESET",
                   help="write the mean model of these presets instead of fitting")
    p.add_argument("--workers", type=int, default=0, help="Dask workers / threads (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at ADDRESS (tcp://host:8786)")
    p.add_argument("--threads", action="store_true", help="run on local threads, not Dask")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from pathlib import Path

    from sessions.fit.run import fit_files, mean_of_presets

    if Path(args.out).exists() and not args.force:
        raise ConfigError(f"{args.out} exists; choose another --out or pass --force to overwrite it")
    if args.mean_of:
        if args.files:
            raise ConfigError("give either FILES to fit or --mean-of PRESETS, not both")
        path = mean_of_presets(args.mean_of, Path(args.out), args.name)
        print(f"wrote {path}")
        return 0
    if not args.files:
        raise ConfigError("fit needs session files (.h5) or the .mat data, or --mean-of PRESETS")
    if args.threads and args.scheduler:
        raise ConfigError("--threads and --scheduler exclude each other")
    if args.runs < 1 or args.workers < 0 or args.resample_every < 0 or args.resamples < 0:
        raise ConfigError("--runs must be >= 1 and --workers, --resample-every, --resamples >= 0")
    if not args.a > 0:
        raise ConfigError("--a must be > 0")
    from sessions.fit.nsga import FitSettings

    from sessions.fit.objective import NAMES
    from sessions.resources import load_preset

    bounds = _bounds(args.bounds)
    init = []
    for name in args.init or []:
        pr = load_preset(name)
        vec = [getattr(pr.params, k) for k in NAMES]
        outside = [k for k, v, (lo, hi) in zip(NAMES, vec, bounds) if not lo <= v <= hi]
        if outside:
            raise ConfigError(f"--init {name}: {', '.join(outside)} outside the search box; widen it with --bounds")
        if pr.params.a != args.a:
            raise ConfigError(f"--init {name} has a = {pr.params.a:g}, the fit uses --a {args.a:g}")
        init.append(tuple(vec))
    settings = FitSettings(bounds=bounds, a=args.a, seed=args.seed, carry_x=args.carry_cursor,
                           init=tuple(init)).scaled(
        generations=_pair("generations", args.generations), population=_pair("population", args.population),
        runs=args.runs, resample_every=args.resample_every, resamples=args.resamples)
    compare = load_preset(args.compare) if args.compare else None
    report = fit_files(args.files, args.out, settings, verify=args.verify, scheduler=args.scheduler,
                       workers=args.workers, dask=False if args.threads else None, progress=not args.quiet,
                       compare=compare, rule=args.select, select_seeds=args.select_seeds)
    for f in report.fits:
        v, s = f.verified["mean"], f.verified["std"]
        print(f"{f.data.name}: " + ", ".join(f"{k} {x:.6g}" for k, x in zip(NAMES, f.result.params)))
        print(f"  fit      on {len(report.seeds)} seeds: f_RE {v[0]:.4f} +- {s[0]:.4f}, f_SoT {v[1]:.4f} "
              f"+- {s[1]:.4f}, f_TE {v[2]:.2f} +- {s[2]:.2f}")
        if f.paper_verified is not None:
            c, cs = f.paper_verified["mean"], f.paper_verified["std"]
            print(f"  paper's rule would give: f_RE {c[0]:.4f} +- {cs[0]:.4f}, f_SoT {c[1]:.4f} +- {cs[1]:.4f}, "
                  f"f_TE {c[2]:.2f} +- {cs[2]:.2f}")
        if f.compared is not None:
            c, cs = f.compared["mean"], f.compared["std"]
            print(f"  {compare.name:<8} on the same seeds: f_RE {c[0]:.4f} +- {cs[0]:.4f}, f_SoT {c[1]:.4f} "
                  f"+- {cs[1]:.4f}, f_TE {c[2]:.2f} +- {cs[2]:.2f}")
        print(f"  wrote {f.path}")
    if report.mean_path is not None:
        print("mean model: " + ", ".join(f"{k} {x:.6g}" for k, x in zip(NAMES, report.mean_params)))
        print(f"wrote {report.mean_path}")
    return 0
