"""The paper's simulation study (Fig. 2b) and robustness study (Fig. 5) with `sessions.study`.

Studies (``--which``, comma-separated):

- ``default``: the ``default`` participant on the synthetic ASL calibration; random, heuristic
  and SNMPC with P = 3, 4, 6 (issue 10: SNMPC P = 4 reaches FME 0.2 in >= 25 % fewer trials
  than random; the same as ``curriculum-console study --horizons 3,4,6``);
- ``s01``: the same grid for ``kamboj2024-s01`` on the real calibration (C and Phi of the public
  participant, ``--data``);
- ``mismatch``: the participant from ``default``, the filter and the planner from
  ``kamboj2024-s01`` (model A-B of the paper), P = 2, 4, 6;
- ``tau``: SNMPC P = 4 with tau = 0, 0.03, 0.2, 1, with and without the model mismatch.

Each study writes ``runs.csv``, ``summary.csv`` and ``fme.png`` under ``--out/<study>``
(default ``curriculum-study`` in the current folder); ``--docs`` also copies the plot to the
repository's ``docs/study_<study>.png``. The summary table is printed as Markdown.

    python benchmarks/curriculum_study.py --which default,s01 --runs 10 [--horizons 3,4,6] [--docs]

A full ``default`` study (50 sessions of 480 trials, the particle filter in every SNMPC
session) takes a few hours on 2 cores, most of it SNMPC with P = 6.
"""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from sessions.study import build_specs, run_study, write_outputs

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "kamboj2024_subject01.mat"


def grids(args) -> dict[str, list]:
    """The run specs of every study asked for."""
    horizons = [int(h) for h in args.horizons.split(",")]
    common = dict(runs=args.runs, trials=args.trials, seed0=args.seed)
    out = {}
    for name in args.which.split(","):
        if name == "default":
            out[name] = build_specs(["random", "heuristic", "snmpc"], horizons=horizons, **common)
        elif name == "s01":
            out[name] = build_specs(["random", "heuristic", "snmpc"], horizons=horizons,
                                    model="kamboj2024-s01", calibration=str(args.data), **common)
        elif name == "mismatch":
            out[name] = (build_specs(["snmpc"], horizons=(2, 4, 6), **common)
                         + build_specs(["snmpc"], horizons=(2, 4, 6), planner_model="kamboj2024-s01",
                                       **common))
        elif name == "tau":
            taus = (0.0, 0.03, 0.2, 1.0)
            out[name] = (build_specs(["snmpc"], horizons=(4,), taus=taus, **common)
                         + build_specs(["snmpc"], horizons=(4,), taus=taus,
                                       planner_model="kamboj2024-s01", **common))
        else:
            raise SystemExit(f"unknown study {name!r}; choose from default, s01, mismatch, tau")
    return out


def markdown(rows, threshold) -> str:
    lines = [f"| group | runs | reached FME {threshold:g} | trials to FME {threshold:g} (mean ± 95 % CI) "
             "| mean curve crosses | final FME | planning ms (median) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['group']} | {r['runs']} | {r['reached']} | "
                     f"{r['trials_to_threshold_mean']:.1f} ± {r['trials_to_threshold_ci95']:.1f} | "
                     f"{r['mean_curve_crossing']:.0f} | {r['final_fme_mean']:.3f} | "
                     f"{r['planning_ms_median']:.1f} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--which", default="default,s01")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--horizons", default="3,4,6")
    ap.add_argument("--threshold", type=float, default=0.2)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--data", type=Path, default=DATA, help="the public .mat data (study s01)")
    ap.add_argument("--out", type=Path, default=Path("curriculum-study"))
    ap.add_argument("--docs", action="store_true", help="copy each plot to docs/study_<study>.png")
    args = ap.parse_args()
    for name, specs in grids(args).items():
        print(f"== study '{name}': {len(specs)} sessions of {args.trials} trials", flush=True)
        results = run_study(specs, workers=args.workers)
        paths, rows = write_outputs(results, args.out / name, args.threshold, title=f"study '{name}'")
        if args.docs:
            shutil.copy(paths["plot"], ROOT / "docs" / f"study_{name}.png")
        print(markdown(rows, args.threshold))
        random = next((r for r in rows if r["group"] == "random"), None)
        if random is not None:
            for r in rows:
                if r["group"] != "random":
                    gain = 1 - r["trials_to_threshold_mean"] / random["trials_to_threshold_mean"]
                    print(f"  {r['group']}: {gain:+.1%} fewer trials than random")
        print(f"wrote {', '.join(str(p) for p in paths.values())}"
              + (f", docs/study_{name}.png" if args.docs else ""), flush=True)


if __name__ == "__main__":
    main()
