"""Ctrl-C and kill -9 against a running `simulate`: how fast it ends, what the file keeps.

Starts the real command line (120 trials, seed 3) N times and, at a random moment after the
file appears, sends SIGINT (or SIGKILL with --kill). For SIGINT it measures the time from the
signal to the process's exit and checks the file: status "aborted", one aborted event, exit
status 130. For both it counts rows written twice (a trial index twice in /trials, /decisions or
/estimates, or a stream time stamp not after the one before), and for SIGKILL the kills that
landed inside a chunk's write (the reader names them "cut off by a kill", sessions/cut_writes.py)
and the files with rows lost. Prints the figures quoted in docs/reliability.md.

    python benchmarks/bench_interrupts.py [--runs 20] [--kill] [--seed 1]
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sessions.session_file import read_session

ARGS = ["--trials", "120", "--blocks", "2", "--seed", "3", "--quiet", "--force"]


def duplicated_rows(d) -> int:
    """Rows written twice: repeated trial indices and stream stamps that do not increase."""
    n = 0
    for group in ("trials", "decisions", "estimates"):
        if d.rows(group):
            k = d.tables[group]["trial"]
            n += len(k) - len(np.unique(k))
    if d.rows("stream"):
        n += int(np.sum(np.diff(d.tables["stream"]["t"]) <= 0))
    return n


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--kill", action="store_true", help="SIGKILL instead of SIGINT")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    rng = random.Random(args.seed)
    sig = signal.SIGKILL if args.kill else signal.SIGINT
    cli = [sys.executable, "-m", "console.cli", "simulate"]
    waits, held, dups, bad, cut, lost = [], [], 0, 0, 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([*cli, "--out", f"{tmp}/warm.h5", *ARGS], check=True)  # warm the caches
        for i in range(args.runs):
            path = Path(tmp) / f"run{i}.h5"
            proc = subprocess.Popen([*cli, "--out", str(path), *ARGS], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            while not path.exists() and proc.poll() is None:
                time.sleep(0.01)
            time.sleep(rng.uniform(0.0, 3.0))
            t = time.perf_counter()
            os.kill(proc.pid, sig)
            rc = proc.wait()
            waits.append(time.perf_counter() - t)
            d = read_session(path)
            held.append(d.rows("trials"))
            dups += duplicated_rows(d)
            cut += any("cut off by a kill" in problem for problem in d.problems)
            lost += any("are lost" in problem for problem in d.problems)
            if not args.kill and rc != 0:  # rc 0: the run had ended before the signal
                kinds = list(d.tables["events"]["kind"])
                bad += not (rc == 130 and d.attrs["status"] == "aborted" and kinds.count("aborted") == 1)
    name = "SIGKILL" if args.kill else "SIGINT"
    print(f"{name} at {args.runs} random moments: trials held {held}")
    print(f"  signal to exit: median {np.median(waits):.2f} s, max {max(waits):.2f} s")
    print(f"  rows duplicated: {dups}" + ("" if args.kill else f"; runs not ending 'aborted'/130: {bad}"))
    if args.kill:
        print(f"  kills inside a chunk's write: {cut}; files with rows lost: {lost}")


if __name__ == "__main__":
    main()
