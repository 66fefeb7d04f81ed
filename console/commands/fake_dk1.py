"""``fake-dk1``: a fake SenseGlove DK1 on a pseudo-terminal, until Ctrl-C.

Prints the device path on the first line of stdout (so scripts can read it), then serves the
probe, streaming and polling commands; fault flags make it misbehave like real hardware.
"""
from __future__ import annotations

import sys
import time


def add_parser(sub):
    p = sub.add_parser("fake-dk1", help="run a fake DK1 glove on a pseudo-terminal (prints its "
                                        "device path; Ctrl-C stops it)")
    p.add_argument("--rate", type=float, default=100.0, help="packets per second (default 100)")
    p.add_argument("--replay", metavar="FILE",
                   help="stream the joint angles of a recording (.mat, session .h5, .dk1raw) "
                        "instead of a waving hand")
    p.add_argument("--link", metavar="PATH",
                   help="where to create the device link (default: a temporary directory)")
    p.add_argument("--poll-only", action="store_true",
                   help="behave like a firmware that ignores {S} and answers only {Q}")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault draws")
    faults = p.add_argument_group("faults")
    faults.add_argument("--garbage-rate", type=float, default=0.0, metavar="P",
                        help="probability per packet of stray bytes before it")
    faults.add_argument("--truncate-rate", type=float, default=0.0, metavar="P",
                        help="probability per packet that it is cut short")
    faults.add_argument("--mangle-rate", type=float, default=0.0, metavar="P",
                        help="probability per packet that bytes inside it are corrupted")
    faults.add_argument("--stall-every", type=float, metavar="S",
                        help="stop sending for --stall-s seconds every S seconds")
    faults.add_argument("--stall-s", type=float, default=3.0, metavar="S",
                        help="length of a stall (default 3 s: longer than the 2 s watchdog)")
    faults.add_argument("--disconnect-every", type=float, metavar="S",
                        help="unplug (close the pseudo-terminal) every S seconds")
    faults.add_argument("--down-s", type=float, default=2.0, metavar="S",
                        help="how long an unplug lasts (default 2 s)")
    p.add_argument("--status-every", type=float, default=10.0, metavar="S",
                   help="print what was sent every S seconds on stderr (0: never)")
    p.set_defaults(run=run)


def run(args) -> int:
    """Serve until Ctrl-C; returns 0. Bad flags raise ConfigError (one line from the CLI)."""
    from hardware.dk1.fake import FakeDK1, FakeFaults, frames_from, hand_wave

    faults = FakeFaults(garbage_rate=args.garbage_rate, truncate_rate=args.truncate_rate,
                        mangle_rate=args.mangle_rate, stall_every_s=args.stall_every,
                        stall_s=args.stall_s, disconnect_every_s=args.disconnect_every,
                        down_s=args.down_s)
    if args.replay:
        from hardware.replay import ReplaySource

        generator = frames_from(ReplaySource(args.replay, loop=True))
    else:
        generator = hand_wave
    fake = FakeDK1(generator, rate_hz=args.rate, faults=faults, seed=args.seed,
                   link_path=args.link, streaming=not args.poll_only)
    path = fake.start()
    try:  # from here on Ctrl-C stops the fake cleanly, also while the first lines are printed
        print(path, flush=True)
        print(f"fake DK1 {fake.device_id} on {path} ({fake.pty_name}); Ctrl-C stops it",
              file=sys.stderr, flush=True)
        next_status = time.monotonic() + args.status_every
        while fake.failure is None:
            time.sleep(0.2)
            if args.status_every > 0 and time.monotonic() >= next_status:
                print(f"fake-dk1: {fake.counts}", file=sys.stderr, flush=True)
                next_status += args.status_every
    except KeyboardInterrupt:
        pass
    finally:
        fake.stop()  # raises GloveError if the fake's thread failed
    print(f"fake-dk1: stopped; {fake.counts}", file=sys.stderr)
    return 0
