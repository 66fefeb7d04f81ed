"""kill -9 inside a flush's writes: how often a kill cuts a chunk's write short, and what is kept.

A child process writes a session file as fast as it can (trials of 450 samples of 20 joints,
each trial's samples then its trial row, one flush per trial, values known in advance), so most
of its time is spent inside HDF5's writes, where ``simulate`` spends a few per cent of its own.
The parent kills it at a random moment, N times, and reads each file back with the session
reader. It counts the kills that cut a chunk's write short (the reader names them, see
sessions/cut_writes.py), and checks every file: every stream row kept holds exactly the value
written, every trial row kept has all its samples, and nothing is reported lost.

    python benchmarks/bench_cut_writes.py [--kills 200] [--seed 1]
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from sessions.session_file import read_session

ROWS_PER_TRIAL = 450
N_JOINTS = 20

WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from benchmarks.bench_cut_writes import expected, ROWS_PER_TRIAL, N_JOINTS
    from sessions.session_file import SessionWriter
    w = SessionWriter(sys.argv[1], {"participant": "bench", "config_toml": ""}, n_joints=N_JOINTS)
    k = 0
    while True:
        rows = np.arange(k * ROWS_PER_TRIAL, (k + 1) * ROWS_PER_TRIAL)
        t, q, x = expected(rows)
        w.append("stream", t=t, q=q, x=x, trial=np.full(len(rows), k))
        w.append("trials", trial=[k], block=[0], target=[[0.5, 4.5]], start=[[2.5, 2.5]],
                 t_start=[t[0]], duration=[t[-1] - t[0]], captured=[1], re=[0.5], sot=[0.1],
                 score=[50], interrupted=[0])
        w.flush()
        k += 1
""")


def expected(rows: np.ndarray):
    """The values the writer gives stream rows ``rows``: t (s), q (rad), x (game units)."""
    t = rows / 300.0
    q = np.sin(rows[:, None] * 0.01 + np.arange(N_JOINTS)) * 0.5
    return t, q, q[:, :2] * 4 + 2.5


def check(d) -> list[str]:
    """What is wrong with a killed file: rows that differ from what was written, trials
    without all their samples, rows reported lost."""
    wrong = [p for p in d.problems if "are lost" in p]
    s = d.tables.get("stream", {})
    n = d.rows("stream")
    if n:
        t, q, x = expected(np.arange(n))
        if not (np.array_equal(s["t"], t) and np.array_equal(s["q"], q.astype("f4"))
                and np.array_equal(s["x"], x.astype("f4"))
                and np.array_equal(s["trial"], np.arange(n) // ROWS_PER_TRIAL)):
            wrong.append("a stream row kept differs from the one written")
    for k in d.tables.get("trials", {}).get("trial", []):
        if n < (k + 1) * ROWS_PER_TRIAL:
            wrong.append(f"trial {k} has a row but not all its samples")
    return wrong


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kills", type=int, default=200)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    rng = random.Random(args.seed)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    cut = wrong = 0
    trials = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.kills):
            path = Path(tmp) / f"k{i % 2}.h5"
            path.unlink(missing_ok=True)
            proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], env=env)
            while not path.exists() and proc.poll() is None:
                time.sleep(0.005)
            time.sleep(rng.uniform(0.2, 1.0))
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            d = read_session(path)
            trials.append(d.rows("trials"))
            cut += any("cut off by a kill" in q or "never written" in q for q in d.problems)
            problems = check(d)
            wrong += bool(problems)
            for problem in problems:
                print(f"kill {i}: {problem}")
    print(f"kill -9 inside a writer that flushes continuously, {args.kills} kills "
          f"(trials held: median {int(np.median(trials))}, {min(trials)} to {max(trials)})")
    print(f"  kills that cut a chunk's write short (found and repaired by the reader): {cut}")
    print(f"  files with a wrong or missing row, a trial without its samples, or rows lost: {wrong}")


if __name__ == "__main__":
    main()
