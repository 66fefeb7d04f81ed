"""Wall time of a full 480-trial `simulate` (random curriculum), cold and warm numba cache.

Runs the real command line in subprocesses: first with an empty numba cache directory (the
first-run compile time), then twice with that cache warm. Prints the figures.

    python benchmarks/bench_simulate.py [--trials 480] [--curriculum random]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(out: Path, cache: str, args) -> tuple[float, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--trials", str(args.trials),
                          "--curriculum", args.curriculum, "--seed", "1", "--out", str(out), "--force"],
                         env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t
    ready = float(re.search(r"ready in ([\d.]+) s", res.stdout).group(1))
    return wall, ready


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--curriculum", default="random")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "numba-cache")
        out = Path(tmp) / "run.h5"
        cold, cold_ready = run(out, cache, args)
        print(f"cold cache: {cold:.1f} s wall for {args.trials} trials "
              f"(of which kernel compilation/warm-up {cold_ready:.1f} s)")
        for i in range(2):
            warm, warm_ready = run(out, cache, args)
            print(f"warm cache run {i + 1}: {warm:.1f} s wall (warm-up {warm_ready:.1f} s)")
        print(f"file size {out.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
