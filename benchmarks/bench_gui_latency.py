"""GUI event-loop latency while a real-time simulated session runs (issue #6).

The real console (``MainWindow``) runs a session with the simulated participant paced at
100 Hz, SNMPC planning (P = 4, its default 16 Monte Carlo samples) and the particle filter
(its default N = 1000), calibrated through the wizard like an experimenter would, only faster.
Meanwhile a 1 ms precise QTimer ticks on the GUI thread; the latency of one tick is how much
later than 1 ms after the previous one it fires (the time an input event would wait). The
figures are reported per phase: calibration (wizard with live glove display) and training
(game at 60 Hz, plots per trial, planner and filter working in their threads).

Repaint gaps (issue 14): every paint event of the game view (the experimenter's copy, which the
same 60 Hz poll drives as the participant's window) is time-stamped; the longest gap between
two repaints in training is the figure (target <= 33 ms: never two frames lost). The panel's
polls are time-stamped too: a poll that finds the game's state unchanged (the runner had no new
sample, as at a trial's end) repaints nothing, so the longest gap between polls, and how many
long repaint gaps had such a poll in them, tell a GUI that was late from a game that stood
still. ``--json``
writes the figures to a file (used by ``python -m benchmarks``).

    QT_QPA_PLATFORM=offscreen python benchmarks/bench_gui_latency.py [--seconds 60] [--json OUT]

Targets: event-loop lateness 99th percentile under 50 ms in training; repaint gap <= 33 ms.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CONFIG = """\
[session]
participant = "B001"
curriculum = "snmpc"

[protocol]
blocks = 1
trials_per_block = 1000
familiarization_s = 2.0
max_trial_s = 6.0

[calibration]
hold_s = 0.5
settle_s = 0.45

[glove]
realtime = true
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of training measured")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)

    from PySide6.QtCore import QEvent, QObject, Qt, QTimer

    from console.gui.app import make_app
    from console.gui.main_window import MainWindow
    from console.gui.wizard import PosturePage

    app = make_app()
    folder = Path(tempfile.mkdtemp(prefix="bench-gui-"))
    (folder / "bench.toml").write_text(CONFIG)
    window = MainWindow(warm_up=True)
    window.show()
    samples: dict[str, list[float]] = {"calibration": [], "training": []}
    state = {"last": None, "phase": "start-up", "train_t0": None, "trials": 0}

    def tick():
        now = time.perf_counter()
        if state["last"] is not None and state["phase"] in samples:
            samples[state["phase"]].append(max(0.0, (now - state["last"]) * 1e3 - 1.0))
        state["last"] = now

    probe = QTimer()
    probe.setTimerType(Qt.PreciseTimer)
    probe.setInterval(1)
    probe.timeout.connect(tick)
    probe.start()

    paints: list[float] = []

    class PaintClock(QObject):
        """Time-stamps the game view's paint events during training."""

        def eventFilter(self, obj, event):  # noqa: N802 - Qt API
            if event.type() == QEvent.Paint and state["phase"] == "training":
                paints.append(time.perf_counter())
            return False

    clock = PaintClock()
    window.panel.game.installEventFilter(clock)
    polls: list[float] = []  # the panel's 60 Hz polls in training: a poll repaints only what changed
    window.panel.timer.timeout.connect(
        lambda: polls.append(time.perf_counter()) if state["phase"] == "training" else None)

    def drive():
        """The experimenter: set up, click through the wizard, start, stop after the time."""
        form, wizard, panel = window.setup, window.wizard, window.panel
        if state["phase"] == "start-up" and form.start.isEnabled():
            form.config_path.setText(str(folder / "bench.toml"))
            form.apply_config_file()
            form.output.setText(str(folder / "bench.h5"))
            form.request_start()
            state["phase"] = "calibration"
        elif state["phase"] == "calibration" and wizard is not None:
            page = wizard.currentPage()
            if isinstance(page, PosturePage):
                if page.samples is None and not page.recording:
                    page.record.click()
                elif page.isComplete():
                    wizard.next()
            elif wizard.mapping_page.mapping is not None:
                wizard.accept()
                panel.start_button.click()
                state["phase"] = "familiarization"
        elif state["phase"] == "familiarization" and panel.prepared.runner.snapshot().phase == "training":
            state["phase"] = "training"
            state["train_t0"] = time.perf_counter()
        elif state["phase"] == "training" and time.perf_counter() - state["train_t0"] >= args.seconds:
            state["phase"] = "stopping"
            panel.abort()
        elif state["phase"] == "stopping" and panel.final_status is not None:
            app.quit()

    driver = QTimer()
    driver.setInterval(50)
    driver.timeout.connect(drive)
    driver.start()
    t0 = time.perf_counter()
    app.exec()
    wall = time.perf_counter() - t0

    runner = window.panel.prepared.runner
    print(f"GUI event-loop latency (lateness of a 1 ms QTimer), real-time simulated session, "
          f"SNMPC P = 4, particle filter; {wall:.0f} s wall, {len(runner.history)} trials")
    for phase, values in samples.items():
        v = np.array(values)
        if not len(v):
            continue
        print(f"  {phase:<12} n = {len(v):6d}  p50 = {np.percentile(v, 50):6.2f} ms  "
              f"p99 = {np.percentile(v, 99):6.2f} ms  max = {v.max():7.2f} ms")
    planning = [d for d in _planning_ms(folder / "bench.h5")]
    if planning:
        print(f"  SNMPC planning per decision: median {np.median(planning):.0f} ms, "
              f"max {np.max(planning):.0f} ms over {len(planning)} decisions")
    gaps = np.diff(paints) * 1e3 if len(paints) > 1 else np.array([np.nan])
    print(f"  game view repaints in training: {len(paints)}, gap p50 = {np.median(gaps):.1f} ms, "
          f"p99 = {np.percentile(gaps, 99):.1f} ms, longest = {np.max(gaps):.1f} ms "
          f"(target <= 33 ms: {'met' if np.max(gaps) <= 33.0 else 'NOT met'})")
    poll_gaps = np.diff(polls) * 1e3 if len(polls) > 1 else np.array([np.nan])
    polls_a = np.array(polls)
    long_gaps = np.flatnonzero(gaps > 33.0)
    long_unchanged = int(sum(np.any((polls_a > paints[i] + 0.002) & (polls_a < paints[i + 1] - 0.002))
                             for i in long_gaps))
    print(f"  panel polls in training: longest gap {np.max(poll_gaps):.1f} ms; of the "
          f"{len(long_gaps)} repaint gaps over 33 ms, {long_unchanged} had a poll in between "
          "that found the game's state unchanged (nothing to repaint: the runner had no new sample)")
    train = np.array(samples["training"])
    ok = len(train) and np.percentile(train, 99) < 50.0
    print("  target (training p99 < 50 ms):", "met" if ok else "NOT met")
    if args.json:
        args.json.write_text(json.dumps({
            "trials": len(runner.history), "repaints": len(paints),
            "repaint_gap_max_ms": float(np.max(gaps)), "repaint_gap_p99_ms": float(np.percentile(gaps, 99)),
            "poll_gap_max_ms": float(np.max(poll_gaps)), "long_gaps_unchanged": long_unchanged,
            "loop_lateness_p99_ms": float(np.percentile(train, 99)) if len(train) else None,
            "planning_ms_median": float(np.median(planning)) if planning else None}))
    return 0 if ok else 1


def _planning_ms(path):
    from sessions.session_file import read_session

    ms = read_session(path).tables.get("decisions", {}).get("planning_ms", [])
    return [float(m) for m in ms if np.isfinite(m)]


if __name__ == "__main__":
    sys.exit(main())
