"""``analyze``: the paper's analysis over session files (and the public .mat data): SoT curves,
trials to SoT thresholds, mixed-model contrasts (Table 1), UCM analysis, figures and a report."""
from __future__ import annotations

from pathlib import Path

from core.errors import ConfigError


def _floats(text):
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"--thresholds must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise ConfigError("--thresholds is empty")
    return values


def add_parser(sub):
    p = sub.add_parser("analyze", help="analyse sessions as in the paper and write a report with figures",
                       description="Group sessions by curriculum and write SoT curves, trials to SoT "
                                   "thresholds, linear mixed-model contrasts, the UCM analysis, "
                                   "figures and report.md into --out (needs the stats extra).")
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="session files (.h5) and/or the public Kamboj et al. data (.mat)")
    p.add_argument("--out", required=True, help="folder for the report, figures and CSV tables")
    p.add_argument("--thresholds", default="0.24,0.29,0.34,0.39",
                   help="SoT thresholds, comma-separated (default 0.24,0.29,0.34,0.39)")
    p.add_argument("--window", type=int, default=3,
                   help="trials of a target pair averaged before comparing with a threshold (default 3)")
    p.add_argument("--grid", type=int, default=1001,
                   help="points of normalised time in the UCM analysis (default 1001: 0.1 %% steps)")
    p.add_argument("--min-trials", type=int, default=2,
                   help="fewest trials of a target pair in a phase for the UCM (default 2)")
    p.add_argument("--smooth", type=int, default=10,
                   help="moving mean of each participant's SoT in Figure 3b, trials (default 10; 1 = raw)")
    p.add_argument("--count", choices=("session", "pair"), default="session",
                   help="trials to a threshold as session trial numbers (default) or as the pair's own trials")
    p.add_argument("--fme", choices=("auto", "estimated", "true"), default="auto",
                   help="FME of Figure 3a: the particle filter's estimate when the file has one, else the "
                        "simulated participant's truth (auto, default), or only one of them")
    p.set_defaults(run=run)


def run(args) -> int:
    from sessions.analysis.report import AnalysisOptions
    from sessions.analysis.report import run as run_analysis

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder")
    options = AnalysisOptions(thresholds=_floats(args.thresholds), window=args.window, grid=args.grid,
                              min_trials=args.min_trials, smooth=args.smooth, fme=args.fme,
                              count=args.count)
    result = run_analysis(args.files, out, options)
    groups = {}
    for p in result.participants:
        groups.setdefault(p.group, []).append(p)
    for g, ps in groups.items():
        print(f"{g:<12} {len(ps)} participant(s), {sum(len(p.trials) for p in ps)} trials")
    for note in result.notes:
        print(f"note: {note}")
    print(f"wrote {result.files['report']} and {len(result.files) - 1} tables and figures in {out}")
    return 0
