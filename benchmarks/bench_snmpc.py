"""SNMPC decision time (P = 3, 4, 6 at the default M, one core) and, optionally, how long the
game waits for the next target in a simulated session played in real time.

Decision time: a random-curriculum session of the ``default`` participant is simulated once
(virtual clock); at ``--points`` trials spread over it, the planner decides from a belief of
2000 particles around the participant's true W_hat at that trial (SD 0.01 per entry), with
the session's history and calibration, on the calling thread only (numba kernels, no
parallelism: one core). Prints the median, 90th percentile and maximum per horizon; the issue
asks for a median of at most 250 ms at P = 4 and 3 s at P = 6.

Waiting (``--realtime-trials N``): a session of N trials with the simulated glove paced at
100 Hz of wall time, SNMPC P = 4 planning ahead on the particle filter's belief; prints the
share of trials for which the game waited less than 1 ms for the decision (the issue: >= 99 %
wait 0 ms) and the longest waits. 480 trials take about 25 minutes.

    python benchmarks/bench_snmpc.py [--points 40] [--horizons 3,4,6] [--realtime-trials 480]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from core.curriculum import Belief, PlanContext
from plugins.snmpc import SNMPCCurriculum
from sessions.config import resolve
from sessions.events import DecisionMade, TrialFinished
from sessions.simulate import build_simulated


def random_session(trials: int, seed: int):
    """History, true W_hat after each trial and the mapping of one random-curriculum session."""
    config = resolve({"session.seed": seed, "protocol.blocks": 1, "protocol.trials_per_block": trials})
    truth = []
    session = build_simulated(config, None, subscribers=((TrialFinished, lambda e: truth.append(e.true_w_hat)),))
    session.runner.run()
    return session.runner.history, np.array(truth), session.runner.mapping


def decision_times(horizon: int, history, truth, mapping, points: int, repeats: int = 1):
    """Wall-clock and thread CPU ms of ``choose`` at ``points`` trials of the session (belief
    around truth). The CPU time of the calling thread is what one core spends, whatever else
    runs on the machine; the wall time includes waiting for a core when it is shared."""
    plugin = SNMPCCurriculum({"horizon": horizon})
    rng = np.random.default_rng(0)
    ks = np.linspace(1, len(history) - 1, points).astype(int)
    plugin.choose(PlanContext(1, history[0].target, tuple(history[:1]), 0,  # compile / warm up
                              Belief(truth[:1], np.ones(1)), mapping.W, mapping.D))
    wall, cpu = [], []
    for k in ks:
        cloud = truth[k - 1] + 0.01 * rng.standard_normal((2000, 2, 4))
        ctx = PlanContext(trial_index=k + 1, current=history[k].target, history=tuple(history[:k]),
                          seed=int(k), belief=Belief(cloud, np.full(2000, 1 / 2000)), W=mapping.W,
                          D=mapping.D, cursor=None)
        for _ in range(repeats):
            t, c = time.perf_counter(), time.thread_time()
            plugin.choose(ctx)
            wall.append((time.perf_counter() - t) * 1e3)
            cpu.append((time.thread_time() - c) * 1e3)
    return np.array(wall), np.array(cpu)


def realtime_waits(trials: int, seed: int):
    """waited_ms, planning_ms and fallback flags of every decision of a real-time SNMPC P = 4
    session."""
    from sessions.estimation import make_estimator

    config = resolve({"session.seed": seed, "session.curriculum": "snmpc", "glove.realtime": True,
                      "protocol.blocks": max(1, trials // 60) if trials % 60 == 0 else 1,
                      "protocol.trials_per_block": 60 if trials % 60 == 0 else trials,
                      "curriculum": {"settings": {"horizon": 4}}})
    waited, planning, fallback = [], [], []

    def listen(event):
        waited.append(event.waited_ms)
        planning.append(event.planning_ms)
        fallback.append(event.decision.fallback)
        if len(waited) % 60 == 0:
            print(f"  {len(waited)} decisions, {np.mean(np.array(waited) < 1.0):.1%} waited < 1 ms",
                  flush=True)

    session = build_simulated(config, None, estimator=make_estimator(config),
                              subscribers=((DecisionMade, listen),))
    session.runner.run()
    return np.array(waited), np.array(planning), np.array(fallback)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=40, help="decisions timed per horizon")
    ap.add_argument("--horizons", default="3,4,6")
    ap.add_argument("--trials", type=int, default=480, help="trials of the session sampled from")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--realtime-trials", type=int, default=0,
                    help="also play a real-time session of this many trials (0: skip)")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    history, truth, mapping = random_session(args.trials, args.seed)
    print(f"default M = {SNMPCCurriculum().samples} samples; decisions at {args.points} trials of "
          f"{args.trials}; one thread")
    for h in (int(v) for v in args.horizons.split(",")):
        wall, cpu = decision_times(h, history, truth, mapping, args.points)
        print(f"P = {h} ({3 ** h} sequences, {sum(3 ** d for d in range(1, h + 1))} simulated trials "
              f"per sample): one-core CPU median {np.median(cpu):7.1f} ms, 90th percentile "
              f"{np.percentile(cpu, 90):7.1f} ms, max {cpu.max():7.1f} ms; wall median "
              f"{np.median(wall):7.1f} ms", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if args.realtime_trials:
        waited, planning, fallback = realtime_waits(args.realtime_trials, args.seed)
        zero = np.mean(waited < 1.0)
        print(f"real-time session, {len(waited)} decisions: {zero:.2%} waited < 1 ms; planning "
              f"median {np.nanmedian(planning):.0f} ms, max {np.nanmax(planning):.0f} ms; "
              f"{int(fallback.sum())} fallback(s); load average {os.getloadavg()[0]:.2f}")
        for k in np.flatnonzero(waited >= 1.0):
            print(f"  trial {k + 1}: waited {waited[k]:.0f} ms (planning {planning[k]:.0f} ms"
                  f"{', fallback' if fallback[k] else ''})")


if __name__ == "__main__":
    main()
