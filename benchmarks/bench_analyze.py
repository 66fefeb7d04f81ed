"""Simulated sessions per curriculum, then ``analyze`` over them: the example report in docs/.

    python benchmarks/bench_analyze.py [--per-curriculum 6] [--blocks 8] [--trials-per-block 60]
        [--curricula random,heuristic,snmpc] [--workers 2] [--sessions DIR] [--out DIR]
        [--docs docs/analysis_example]

Sessions are written as real session files by the simulated participant (default preset),
seeds 1..N shared by the curricula, on a local Dask cluster (sessions.distributed); files that
already exist complete are reused. The particle filter runs for SNMPC only (it needs the
belief); Figure 3a uses the simulated participant's true FME for every group (--fme true) so
that the groups compare like with like. Decisions wait for the planner (no deadline
fallbacks), as in ``study``. Prints the time to simulate and to analyse, and the report's key
numbers; with --docs copies report.md, the two figures and the small tables there.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def make_session(spec: tuple) -> tuple[str, float, str]:
    """Simulate one session into its file; returns (path, wall s, status)."""
    curriculum, seed, blocks, per_block, path = spec
    from sessions.config import resolve
    from sessions.estimation import make_estimator
    from sessions.simulate import build_simulated

    config = resolve({"session.seed": seed, "session.curriculum": curriculum,
                      "session.participant": f"{curriculum}-{seed:02d}",
                      "protocol.blocks": blocks, "protocol.trials_per_block": per_block,
                      "protocol.decision_deadline_s": 3600.0,
                      "estimator": {"enabled": curriculum == "snmpc"}})
    t0 = time.perf_counter()
    session = build_simulated(config, path, estimator=make_estimator(config))
    status = session.runner.run()
    return path, time.perf_counter() - t0, status


def complete(path: Path, trials: int) -> bool:
    from sessions.session_file import read_session

    try:
        d = read_session(path)
    except Exception:  # noqa: BLE001 - any unreadable file is simulated again
        return False
    return d.attrs.get("status") == "completed" and d.rows("trials") >= trials


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-curriculum", type=int, default=6)
    ap.add_argument("--blocks", type=int, default=8)
    ap.add_argument("--trials-per-block", type=int, default=60)
    ap.add_argument("--curricula", default="random,heuristic,snmpc")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sessions", default="/tmp/cc_analyze_sessions")
    ap.add_argument("--out", default="/tmp/cc_analyze_report")
    ap.add_argument("--docs", help="copy report.md and the figures into this folder")
    ap.add_argument("--count", choices=("session", "pair"), default="session",
                    help="trials to a threshold as session trial numbers or the pair's own trials")
    args = ap.parse_args()

    from sessions.analysis.report import AnalysisOptions, run
    from sessions.distributed import make_executor

    sessions = Path(args.sessions)
    sessions.mkdir(parents=True, exist_ok=True)
    trials = args.blocks * args.trials_per_block
    specs = [(c, seed, args.blocks, args.trials_per_block, str(sessions / f"{c}-{seed:02d}.h5"))
             for c in args.curricula.split(",") for seed in range(1, args.per_curriculum + 1)]
    todo = [s for s in specs if not complete(Path(s[4]), trials)]
    print(f"{len(specs)} sessions of {trials} trials, {len(todo)} to simulate")
    if todo:
        t0 = time.perf_counter()
        with make_executor(None, args.workers, dask=True, progress=True) as ex:
            out = ex.map(make_session, todo, desc="sessions")
        wall = time.perf_counter() - t0
        per = {}
        for (c, *_), (_, w, status) in zip(todo, out):
            per.setdefault(c, []).append(w)
            if status != "completed":
                sys.exit(f"a session ended {status}")
        print(f"simulated in {wall:.0f} s wall on {args.workers} Dask workers; "
              + ", ".join(f"{c} {sum(v) / len(v):.0f} s per session" for c, v in per.items()))
    t0 = time.perf_counter()
    result = run([s[4] for s in specs], args.out, AnalysisOptions(fme="true", count=args.count))
    print(f"analysed {len(specs)} sessions in {time.perf_counter() - t0:.1f} s; report {result.files['report']}")
    th = result.thresholds
    for thr, cell in th.groupby("threshold"):
        means = cell.groupby("group")["trials"].mean()
        print(f"  trials to SoT {thr:g}: " + ", ".join(f"{g} {v:.1f}" for g, v in means.items()))
    for r in result.table1:
        print(f"  {r['label']:<20} {r['contrast']:<22} estimate {r['estimate']:+.4g}  p {r['p']:.4g}  "
              f"Bonferroni {r['p_bonferroni']:.4g}")
    tot = result.ucm_totals.groupby(["group", "phase"])["total_fraction"].mean()
    print("  total V_UCM fraction: " + ", ".join(f"{g} phase {p}: {v:.3f}" for (g, p), v in tot.items()))
    for r in result.ucm_anova:
        print(f"  UCM ANOVA {r['source']}: F({r['df_num']}, {r['df_den']}) = {r['F']:.2f}, p = {r['p']:.4g}")
    if args.docs:
        docs = Path(args.docs)
        docs.mkdir(parents=True, exist_ok=True)
        for name in ("report.md", "figure3.png", "figure4.png", "table1.csv", "ucm_totals.csv", "ucm_anova.csv"):
            if (Path(args.out) / name).exists():  # too few sessions per group write no ANOVA
                shutil.copy(Path(args.out) / name, docs / name)
        print(f"copied the report and figures to {docs}")


if __name__ == "__main__":
    main()
