"""Every figure of issue 14's table in one command: today's value next to the target, as JSON.

    python -m benchmarks [--quick] [--only NAME,NAME] [--out benchmarks.json] [--busy]

Run from the repository root with the project installed (``pip install -e ".[test]"``). Each
figure runs in its own child process (``python -m benchmarks --figure NAME``) so that numba's
thread count and the CPU affinity are its own: a one-core figure is pinned to one core
(``os.sched_setaffinity``, like ``taskset -c``) with ``NUMBA_NUM_THREADS=1``; a both-cores
figure gets every core. The figures come from the scripts beside this file:

| figure | script | one core? |
| --- | --- | --- |
| ``snmpc_p4_ms``, ``snmpc_p6_ms``: median thread CPU ms of one decision, M = 16 | bench_snmpc.py | yes |
| ``filter_n2000_x``, ``filter_n10000_x``: filter speed in multiples of real time (100 Hz) | bench_filter.py | yes / both |
| ``simulate_s``: wall s of ``simulate`` (480 trials, random, filter on), warm cache, median of 3 runs | bench_simulate.py | both |
| ``session_mb``: that session's file size, MB | bench_simulate.py | - |
| ``study_min``: the paper's study (random, heuristic, SNMPC P = 3, 4, 6; 10 seeds x 480 trials), 2 workers | curriculum_study.py | both |
| ``repaint_gap_ms``: longest gap between two game-view repaints in training (SNMPC P = 4, filter, real time) | bench_gui_latency.py | both |
| ``repaint_gap_busy_ms``: the same with a busy-loop process pinned to core 0 beside it | bench_gui_latency.py | both |

``--quick`` shrinks the runs (fewer decisions, samples, trials, seeds, seconds; ``simulate``
always runs its 480 trials) so the whole table takes a few minutes; figures it has to scale up (study, simulate, file size from fewer
trials) are marked ``"estimated": true`` with the factor in ``"how"``. The machine is usually
shared: the load average before and after each figure is written beside it, so a figure
measured under contention says so.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: name -> (target, "<=" or ">=", unit, one_core, the issue's "today" before the work)
FIGURES = {
    "snmpc_p4_ms": (30.0, "<=", "ms", True, "95 ms (38 ms after the fast generator)"),
    "snmpc_p6_ms": (250.0, "<=", "ms", True, "807 ms (331 ms after the fast generator)"),
    "filter_n2000_x": (150.0, ">=", "x real time", True, "66 x"),
    "filter_n10000_x": (50.0, ">=", "x real time", False, "13 x"),
    "simulate_s": (6.0, "<=", "s", False, "11 to 22 s"),
    "session_mb": (8.0, "<=", "MB", False, "24 MB"),
    "study_min": (15.0, "<=", "min", False, "71 to 77 min (39 min after the fast generator)"),
    "repaint_gap_ms": (33.0, "<=", "ms", False, "52 ms quiet"),
    "repaint_gap_busy_ms": (33.0, "<=", "ms", False, "210 to 444 ms loaded"),
}
#: figures measured together by one child process
GROUPS = {"snmpc_p4_ms": "snmpc", "snmpc_p6_ms": "snmpc", "simulate_s": "simulate",
          "session_mb": "simulate"}


# -- the figures (each runs in a child process) --------------------------------------------------
def fig_snmpc(quick: bool) -> dict:
    import numpy as np

    from benchmarks.bench_snmpc import decision_times, random_session

    trials, points = (120, 8) if quick else (480, 40)
    history, truth, mapping = random_session(trials, 1)
    out = {}
    for h in (4, 6):
        wall, cpu = decision_times(h, history, truth, mapping, points)
        out[f"snmpc_p{h}_ms"] = {"value": float(np.median(cpu)), "wall_median_ms": float(np.median(wall)),
                                 "p90_ms": float(np.percentile(cpu, 90)),
                                 "how": f"median thread CPU of {points} decisions over a {trials}-trial session"}
    return out


def fig_filter(quick: bool, n: int, one_core: bool) -> dict:
    """One core: the serial kernel, this thread's CPU time (a shared machine does not inflate
    it); both cores: the parallel kernel on numba's threads, wall time."""
    from benchmarks.bench_filter import time_numba
    from core.filter.kernels import parallel_kernels_safe

    samples = 600 if quick else 3000
    parallel = not one_core and parallel_kernels_safe()
    time_numba(100, 50, parallel=parallel)  # compile / load the cache outside the timing
    cpu = time_numba(n, samples, clock=time.thread_time)
    wall = time_numba(n, samples, parallel=parallel)
    rate = cpu if one_core else wall
    kernel = "serial kernel, thread CPU time" if one_core else (
        "parallel kernel, wall time" if parallel else "serial kernel (no tbb/omp here), wall time")
    return {f"filter_n{n}_x": {"value": rate / 100.0, "samples_per_s": rate, "wall_x": wall / 100.0,
                               "cpu_x": cpu / 100.0,
                               "how": f"best of 3 runs of {samples} samples, N = {n}, {kernel}"}}


def fig_simulate(quick: bool) -> dict:
    """Always the full 480 trials (about 25 s): start-up does not scale with the trials. The
    median of three runs: single runs of the same code spread by +-10 % on this shared VM."""
    import numpy as np

    trials = 480
    scale = 480 / trials
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.h5"
        cmd = [sys.executable, "-m", "console.cli", "simulate", "--curriculum", "random",
               "--trials", str(trials), "--seed", "1", "--out", str(out), "--force"]
        if trials % 60 == 0:
            cmd += ["--blocks", str(trials // 60)]
        subprocess.run(cmd, check=True, capture_output=True, text=True)  # warms the cache
        walls = []
        for _ in range(3):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            walls.append(time.perf_counter() - t)
        wall = float(np.median(walls))
        size = out.stat().st_size / 1e6
    how = f"{trials} trials, warm cache, median of 3 runs" + (f", scaled x{scale:g} to 480" if scale != 1 else "")
    return {"simulate_s": {"value": wall * scale if scale != 1 else wall, "estimated": scale != 1, "how": how,
                           "runs_s": walls},
            "session_mb": {"value": size * scale, "estimated": scale != 1,
                           "how": f"file of {trials} trials" + (f", scaled x{scale:g}" if scale != 1 else "")}}


def fig_study(quick: bool) -> dict:
    from sessions.study import build_specs, run_study

    runs, trials = (1, 60) if quick else (10, 480)
    specs = build_specs(["random", "heuristic", "snmpc"], horizons=[3, 4, 6], runs=runs, trials=trials,
                        seed0=1)
    t = time.perf_counter()
    run_study(specs, workers=2, progress=False)
    minutes = (time.perf_counter() - t) / 60
    scale = (10 / runs) * (480 / trials)
    return {"study_min": {"value": minutes * scale, "estimated": scale != 1,
                          "how": f"{len(specs)} sessions of {trials} trials, 2 workers"
                                 + (f", scaled x{scale:g} to 10 seeds x 480 trials" if scale != 1 else "")}}


def fig_gui(quick: bool, busy: bool) -> dict:
    name = "repaint_gap_busy_ms" if busy else "repaint_gap_ms"
    seconds = 15 if quick else 60
    loop = None
    if busy:  # a busy-loop process on core 0 beside the console, as the developers' guide asks
        loop = subprocess.Popen([sys.executable, "-c", "import os; os.sched_setaffinity(0, {0})\nwhile True: pass"])
    try:
        with tempfile.TemporaryDirectory() as tmp:
            js = Path(tmp) / "gui.json"
            env = {**os.environ, "QT_QPA_PLATFORM": os.environ.get("QT_QPA_PLATFORM", "offscreen")}
            subprocess.run([sys.executable, str(HERE / "bench_gui_latency.py"), "--seconds", str(seconds),
                            "--json", str(js)], env=env, capture_output=True, text=True, timeout=seconds + 300)
            data = json.loads(js.read_text())
    finally:
        if loop is not None:
            loop.kill()
            loop.wait(timeout=10)
    return {name: {"value": data["repaint_gap_max_ms"], "p99_ms": data["repaint_gap_p99_ms"],
                   "poll_gap_max_ms": data["poll_gap_max_ms"], "long_gaps_unchanged": data["long_gaps_unchanged"],
                   "repaints": data["repaints"], "trials": data["trials"],
                   "how": f"{seconds} s of training, offscreen Qt" + (", busy loop on core 0" if busy else "")}}


def run_figure(name: str, quick: bool, one_core: bool = False) -> dict:
    if name == "snmpc":
        return fig_snmpc(quick)
    if name == "simulate":
        return fig_simulate(quick)
    if name.startswith("filter_n"):
        return fig_filter(quick, int(name[len("filter_n"):-len("_x")]), one_core)
    if name == "study_min":
        return fig_study(quick)
    if name in ("repaint_gap_ms", "repaint_gap_busy_ms"):
        return fig_gui(quick, busy=name == "repaint_gap_busy_ms")
    raise SystemExit(f"benchmarks: error: unknown figure {name!r}")


# -- the driver ---------------------------------------------------------------------------------
def child(name: str, quick: bool, one_core: bool) -> dict:
    """Run one figure group in a child process; returns its figures (or an error per figure)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    if one_core:
        env["NUMBA_NUM_THREADS"] = "1"
    cmd = [sys.executable, "-m", "benchmarks", "--figure", name] + (["--quick"] if quick else [])
    if one_core:
        cmd += ["--one-core"]
    res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    lines = [line for line in res.stdout.splitlines() if line.startswith("{")]
    if res.returncode != 0 or not lines:
        tail = (res.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"{name} failed (exit {res.returncode}): {tail}"}
    return json.loads(lines[-1])


def verdict(value, target, op) -> str:
    if value is None:
        return "n/a"
    return "met" if (value <= target if op == "<=" else value >= target) else "MISSED"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small runs; scaled figures are marked estimated")
    ap.add_argument("--only", default="", help="comma-separated figure names (default: all)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks.json"), help="JSON results file")
    ap.add_argument("--figure", help=argparse.SUPPRESS)  # child mode
    ap.add_argument("--one-core", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if not args.figure:  # the children run the kernels this parent made current
        from sessions.kernel_cache import clear_stale_kernels

        clear_stale_kernels()
    if args.figure:
        if args.one_core:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
        print(json.dumps(run_figure(args.figure, args.quick, args.one_core)), flush=True)
        return 0
    names = [n for n in args.only.split(",") if n] or list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        print(f"benchmarks: error: unknown figure(s) {', '.join(unknown)}; choose from "
              f"{', '.join(FIGURES)}", file=sys.stderr)
        return 2
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    results = {"commit": commit, "utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               "quick": args.quick, "cpus": os.cpu_count(), "figures": {}}
    print(f"{'figure':<22} {'today':>10} {'target':>12}  verdict   load  how")
    done: dict[str, dict] = {}
    for name in names:
        target, op, unit, one_core, before = FIGURES[name]
        group = GROUPS.get(name, name)
        if group not in done:
            load0 = os.getloadavg()[0]
            t = time.perf_counter()
            done[group] = child(group, args.quick, one_core)
            for fig in done[group].values():
                if isinstance(fig, dict):
                    fig.update(load_before=load0, load_after=os.getloadavg()[0],
                               seconds=time.perf_counter() - t)
        fig = done[group].get(name) or {"value": None, "how": done[group].get("error", "not measured")}
        fig.update(target=target, op=op, unit=unit, one_core=one_core, issue_before=before,
                   verdict=verdict(fig["value"], target, op))
        results["figures"][name] = fig
        value = "-" if fig["value"] is None else f"{fig['value']:.1f}" + ("~" if fig.get("estimated") else "")
        load = fig.get("load_before")
        print(f"{name:<22} {value:>10} {op} {target:>6g} {unit:<3} {fig['verdict']:<8} "
              f"{'' if load is None else f'{load:4.1f}'}  {fig['how']}", flush=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out} (~ = estimated from a smaller run; load = 1-min load average before)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
