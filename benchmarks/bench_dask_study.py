"""The same study on 1 and on 2 Dask workers: identical results, and the wall time of each.

    python benchmarks/bench_dask_study.py [--curricula random,heuristic,snmpc] [--runs 2]
        [--trials 120] [--samples 8] [--horizon 2] [--workers 1,2] [--scheduler ADDRESS]

Each configuration gets a fresh LocalCluster of N single-threaded worker processes (or uses the
cluster at --scheduler for every N, which then only checks reproducibility). Results are compared
run by run: the true FME after every trial, the decisions' fallbacks and the final status; wall
times include starting the cluster. SNMPC runs without the particle filter (its open-loop
belief) with small --samples/--horizon to keep the benchmark short.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--curricula", default="random,heuristic,snmpc")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--trials", type=int, default=120)
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--horizon", type=int, default=2)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--scheduler")
    args = ap.parse_args()

    from sessions.study import build_specs, run_study

    specs = build_specs(args.curricula.split(","), args.runs, args.trials, horizons=(args.horizon,),
                        estimator=False, snmpc_settings={"samples": args.samples})
    print(f"{len(specs)} runs of {args.trials} trials: {', '.join(sorted({s.group for s in specs}))}")
    results, walls = {}, {}
    for n in [int(v) for v in args.workers.split(",")]:
        t0 = time.perf_counter()
        results[n] = run_study(specs, workers=n, progress=False, dask=True, scheduler=args.scheduler)
        walls[n] = time.perf_counter() - t0
        print(f"{n} Dask worker(s): {walls[n]:.1f} s wall "
              f"(sum of the runs' own times {sum(r.wall_s for r in results[n]):.1f} s)")
    first = next(iter(results.values()))
    identical = all(np.array_equal(a.fme, b.fme) and np.array_equal(a.fallback, b.fallback)
                    and a.status == b.status for rs in results.values() for a, b in zip(first, rs))
    print(f"identical results on every worker count: {identical}")
    for spec, r in zip(specs, first):
        print(f"  {spec.group:<24} seed {spec.seed}: final true FME {r.fme[-1]:.6f}")
    if len(walls) > 1:
        base = walls[min(walls)]
        print("speed-up: " + ", ".join(f"{n} workers {base / w:.2f}x" for n, w in walls.items()))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
