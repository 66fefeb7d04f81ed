"""Latency of the DK1 path: from a packet's last byte written to the pseudo-terminal (the fake
DK1) to the consumer holding its GloveFrame from ``DK1Source.read``.

The fake streams at the glove's rate; a consumer thread reads as the session runner does and
notes ``time.monotonic()`` when each frame is returned; packets are matched to frames by
order (no faults, so all arrive). Fake, driver and consumer share one process and its GIL,
as the console's glove thread and runner do. Also reported: the share up to the driver's
time stamp (serial read) and from there to the consumer (queue hand-over). Prints the
figures in milliseconds.

    python benchmarks/bench_dk1_latency.py [--frames 3000] [--rate 100]
"""
from __future__ import annotations

import argparse
import threading
import time

import numpy as np

from hardware.dk1.driver import DK1Source
from hardware.dk1.fake import FakeDK1


def measure(frames: int, rate: float) -> dict[str, np.ndarray]:
    """Latencies (s) of ``frames`` packets streamed at ``rate`` Hz: total, read, hand-over."""
    with FakeDK1(rate_hz=rate, keep_log=True, limit=frames) as fake:
        source = DK1Source(fake.path, mode="stream")
        source.start()
        got, seen = [], []

        def consume():
            while len(got) < frames:
                frame = source.read(2.0)
                if frame is None:
                    return
                seen.append(time.monotonic())
                got.append(frame)

        consumer = threading.Thread(target=consume)
        consumer.start()
        consumer.join()
        source.stop()
        if len(got) != frames:
            raise SystemExit(f"only {len(got)} of {frames} frames arrived")
        sent = np.array([s.t for s in fake.log])
    stamps = np.array([f.t for f in got])
    seen = np.array(seen)
    return {"total": seen - sent, "read": stamps - sent, "hand-over": seen - stamps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000, help="packets to time")
    parser.add_argument("--rate", type=float, default=100.0, help="packets per second")
    args = parser.parse_args()
    lat = measure(args.frames, args.rate)
    print(f"DK1 latency over {args.frames} frames at {args.rate:g} Hz (ms):")
    for name, values in lat.items():
        ms = 1e3 * values
        print(f"  {name:10s} median {np.median(ms):7.3f}   p99 {np.percentile(ms, 99):7.3f}   "
              f"max {ms.max():7.3f}")


if __name__ == "__main__":
    main()
