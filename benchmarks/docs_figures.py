"""Regenerate the figures in docs/: the one script that writes into the repository on purpose.

Every other command and benchmark writes where its ``--out`` says (the current folder by
default). This script runs them with ``--out`` pointing into ``docs/``, one entry per figure,
from the repository root. ``--list`` shows the entries with their rough cost on this project's
2-core machine; ``--only NAME[,NAME]`` runs some; without it every entry runs (hours: the
studies dominate).

    python benchmarks/docs_figures.py --list
    python benchmarks/docs_figures.py --only fme_default,filter_accuracy
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "kamboj2024_subject01.mat"
PY = sys.executable
CLI = [PY, "-m", "console.cli"]

#: name -> (what it draws, rough cost, commands; "{tmp}" is a scratch folder, copies after)
FIGURES = {
    "fme_default": ("docs/fme_default.png: the default participant under random targets", "2 min",
                    [[PY, "benchmarks/fme_curve.py", "--seeds", "10", "--out", "docs/fme_default.png"]]),
    "filter_accuracy": ("docs/filter_accuracy.png: the filter against the true FME", "5 min",
                        [[PY, "benchmarks/filter_accuracy.py", "--presets", "--out", "docs/filter_accuracy.png"]]),
    "filter_comparison": ("docs/filter_comparison.png: EKF, UKF and PF (the appendix)", "3 min",
                          [CLI + ["filters", "--out", "docs/filter_comparison.png"]]),
    "replay_real_data": ("docs/replay_real_data.png: the filter on the public participant", "2 min",
                         [[PY, "benchmarks/replay_real_data.py", "--data", str(DATA),
                           "--out", "docs/replay_real_data.png"]]),
    "study_default": ("docs/study_default.png: the paper's simulation study on default", "11 min",
                      [CLI + ["study", "--horizons", "3,4,6", "--runs", "10", "--out", "{tmp}/study", "--quiet"],
                       ["cp", "{tmp}/study/fme.png", "docs/study_default.png"]]),
    "study_sweep": ("docs/study_sweep.png: gains per misalignment theta, with the oracle bound", "30 min",
                    [CLI + ["study", "--curricula", "random,snmpc", "--rotations", "0,30,60,90,120", "--runs", "5",
                            "--out", "{tmp}/sweep", "--quiet"],
                     ["cp", "{tmp}/sweep/sweep.png", "docs/study_sweep.png"]]),
    "leverage_default": ("docs/leverage_default.png: the oracle bound on default", "1 min",
                         [CLI + ["leverage", "--model", "default", "--runs", "10", "--out", "{tmp}/lev", "--quiet"],
                          ["cp", "{tmp}/lev/leverage.png", "docs/leverage_default.png"]]),
    "study_s01": ("docs/study_s01.png: kamboj2024-s01 on the public participant's mapping", "60 min",
                  [[PY, "benchmarks/curriculum_study.py", "--which", "s01", "--out", "{tmp}", "--docs"]]),
    "analysis_example": ("docs/analysis_example/: the analysis report over 18 simulated sessions", "15 min",
                         [[PY, "benchmarks/bench_analyze.py", "--out", "{tmp}/analyze", "--docs",
                           "docs/analysis_example"]]),
    "fit_s01": ("docs/fit_s01.png: the fit against the public participant", "30 min",
                [[PY, "benchmarks/bench_fit.py", "--figure", "docs/fit_s01.png"]]),
    "screenshots": ("docs/screenshots/: the GUI", "2 min",
                    [[PY, "-m", "console.gui.screenshots", "--out", "docs/screenshots"]]),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the figures and stop")
    ap.add_argument("--only", default="", help=f"comma-separated, from {', '.join(FIGURES)}")
    args = ap.parse_args()
    if args.list:
        for name, (what, cost, _) in FIGURES.items():
            print(f"{name:<18} {cost:>7}  {what}")
        return 0
    names = [n for n in args.only.split(",") if n] or list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise SystemExit(f"--only: unknown {', '.join(unknown)}; choose from {', '.join(FIGURES)}")
    for name in names:
        what, cost, commands = FIGURES[name]
        print(f"== {name} ({cost}): {what}", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            for cmd in commands:
                cmd = [c.replace("{tmp}", tmp) for c in cmd]
                if cmd[0] == "cp":
                    shutil.copy(cmd[1], ROOT / cmd[2])
                else:
                    subprocess.run(cmd, cwd=ROOT, check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
