"""LSL round trip of a real-time session: samples sent and received per stream, push latency.

A simulated participant on the wall clock (100 Hz) plays a session of 60 training trials (plus
the calibration and familiarization) while one inlet per stream on this machine receives
everything; at the end it prints, per stream, the samples sent and received, and the latency
from a glove frame's time stamp (mapped to the LSL clock) to the end of its push (median, p99),
and the delivery latency seen by the inlet (arrival minus stamp).

LSL stays on this machine: the publisher puts the machine-scope configuration in force before
pylsl is loaded (hardware/lsl_config.py).

    python benchmarks/bench_lsl.py [--trials 60] [--curriculum random]
"""
from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from sessions import config as cfg
from sessions.lsl_publisher import LslPublisher, attach
from sessions.session_file import read_session
from sessions.simulate import build_simulated


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--curriculum", default="random")
    args = ap.parse_args()
    pub = LslPublisher(20, name="bench", source_id=f"bench-{time.time_ns()}", participant="B001")
    inlets = {}
    for key, info in pub.infos.items():
        found = pub.lsl.resolve_byprop("source_id", info.source_id(), timeout=10)
        inlets[key] = pub.lsl.StreamInlet(found[0], max_buflen=600, processing_flags=0, recover=False)
        inlets[key].open_stream(timeout=10)
    received = {k: 0 for k in inlets}
    delivery = []
    done = threading.Event()

    def receive():
        while True:
            finished = done.is_set()
            for key, inlet in inlets.items():
                _, stamps = inlet.pull_chunk(timeout=0.0, max_samples=4096)
                if key == "glove" and stamps:
                    now = pub.lsl.local_clock()
                    delivery.extend(now - s for s in stamps)
                received[key] += len(stamps)
            if finished and all(received[k] >= pub.sent[k] for k in inlets):
                return
            time.sleep(0.005)

    receiver = threading.Thread(target=receive, daemon=True)
    receiver.start()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.h5"
        config = cfg.resolve({"session.participant": "B001", "session.curriculum": args.curriculum,
                              "protocol.blocks": 1, "protocol.trials_per_block": args.trials,
                              "glove.realtime": True})
        session = build_simulated(config, path)
        attach(session, pub)
        t0 = time.monotonic()
        status = session.runner.run()
        wall = time.monotonic() - t0
        rows = read_session(path).rows("stream")
    done.set()
    receiver.join(timeout=60)
    push = np.array(pub.latencies) * 1e3
    deliv = np.array(delivery) * 1e3
    print(f"session {status}: {args.trials} trials, {wall:.1f} s wall time, {rows} glove frames in the file")
    print(f"{'stream':8s} {'sent':>8s} {'received':>9s}")
    for key in inlets:
        print(f"{key:8s} {pub.sent[key]:8d} {received[key]:9d}")
    print(f"push latency (frame stamp -> push done): median {np.median(push):.3f} ms, "
          f"p99 {np.percentile(push, 99):.3f} ms, max {push.max():.3f} ms")
    print(f"delivery (frame stamp -> inlet pulled it): median {np.median(deliv):.2f} ms, "
          f"p99 {np.percentile(deliv, 99):.2f} ms (includes the 5 ms polling of this script)")
    pub.close()


if __name__ == "__main__":
    main()
