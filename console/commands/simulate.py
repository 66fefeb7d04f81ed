"""``simulate``: one full session headless with the simulated participant."""
from __future__ import annotations

import contextlib
import signal
import sys
import time
from pathlib import Path

from core.errors import ConfigError


def add_parser(sub):
    p = sub.add_parser("simulate", help="run one simulated session headless and write a session file")
    p.add_argument("--curriculum", help="curriculum plugin name (default from the config: random)")
    p.add_argument("--trials", type=int, help="total training trials (default blocks x 60)")
    p.add_argument("--blocks", type=int, help="number of blocks (default 8)")
    p.add_argument("--seed", type=int, help="seed of the whole session (default 1)")
    p.add_argument("--model", help="model preset of the participant, name or .toml path (default: default)")
    p.add_argument("--config", help="session TOML overriding resources/default_config.toml")
    p.add_argument("--out", required=True, help="session file to write (.h5)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--resume", metavar="FILE",
                   help="continue the interrupted session FILE into --out (FILE is not changed)")
    p.add_argument("--with-hardware", action="store_true",
                   help="with --resume of a session recorded with a DK1 (or a replay): continue it "
                        "with that glove, which is connected to (without this, such a resume is refused)")
    p.add_argument("--quiet", action="store_true", help="print only the final summary line")
    p.set_defaults(run=run)


def overrides_from_args(args) -> dict:
    """Command-line options as dotted config overrides."""
    o = {}
    if args.curriculum:
        o["session.curriculum"] = args.curriculum
    if args.seed is not None:
        o["session.seed"] = args.seed
    if args.model:
        o["session.model"] = args.model
    if args.blocks is not None:
        o["protocol.blocks"] = args.blocks
    if args.trials is not None:
        blocks = args.blocks
        if args.trials < 1:
            raise ConfigError("--trials must be at least 1")
        if blocks is not None and blocks < 1:
            return o  # the range check of protocol.blocks names the mistake
        if blocks is None:
            blocks = max(1, round(args.trials / 60))
            o["protocol.blocks"] = blocks
        if args.trials % blocks:
            raise ConfigError(f"--trials {args.trials} does not split into {blocks} equal blocks; "
                              "give --blocks that divides it")
        o["protocol.trials_per_block"] = args.trials // blocks
    return o


def _resolved(args):
    from sessions import config as cfg

    overrides = overrides_from_args(args)
    return cfg.load(args.config, overrides) if args.config else cfg.resolve(overrides)


@contextlib.contextmanager
def abort_on_signals(holder: dict):
    """While the block runs, SIGINT (Ctrl-C) and SIGTERM abort the session in ``holder["runner"]``
    (status "aborted", an aborted event, everything recorded kept) instead of raising inside a
    write; ``holder["signal"]`` names the signal. Before the runner exists they raise
    KeyboardInterrupt as usual (nothing has been recorded then)."""
    def handler(signum, frame):
        name = signal.Signals(signum).name
        holder["signal"] = name
        runner = holder.get("runner")
        if runner is None:
            raise KeyboardInterrupt
        runner.abort(f"interrupted by {'Ctrl-C (SIGINT)' if name == 'SIGINT' else name}",
                     wait_for_estimates=False)
    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield holder
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def check_hardware_resume(config, args) -> None:
    """Resuming a session recorded with a real glove (or a replay) connects to it: only when
    the experimenter asks for it with --with-hardware."""
    kind = config["glove.source"]
    if kind != "simulated" and not args.with_hardware:
        raise ConfigError(f"{args.resume} was recorded with glove source '{kind}'; resuming it "
                          "connects to that glove: pass --with-hardware to do so, or resume it in the GUI")


def run(args) -> int:
    from sessions.estimation import make_estimator
    from sessions.events import LogEntry, TrialFinished
    from sessions.resume import config_of
    from sessions.simulate import build_simulated

    out = Path(args.out)
    if out.exists() and not args.force:
        raise ConfigError(f"{out} exists; choose another --out or pass --force to overwrite it")
    if not out.parent.exists():
        raise ConfigError(f"folder {out.parent} does not exist; create it or choose another --out")

    def catch_up(event):
        if event.kind == "catch-up":
            print(f"  {event.message}...", flush=True)

    def trial(event):
        summary = event.summary
        if (summary.index + 1) % 60 == 0:
            print(f"  trial {summary.index + 1}: duration {summary.duration:.2f} s, "
                  f"RE {summary.re:.3f}, SoT {summary.sot:.3f}", flush=True)

    progress = () if args.quiet else ((LogEntry, catch_up), (TrialFinished, trial))

    if args.resume:
        check_hardware_resume(config_of(args.resume), args)
    t0 = time.perf_counter()
    from sessions.warmup import warm_up

    if not args.quiet:
        print("compiling numerical kernels (cached after the first run)...", flush=True)
    warm = warm_up(config_of(args.resume) if args.resume else _resolved(args), parallel_catch_up=True)
    if not args.quiet:
        print(f"  ready in {warm:.1f} s", flush=True)
    if args.resume:
        from sessions.resume import resume_session

        if Path(args.resume).resolve() == out.resolve():
            raise ConfigError("--resume FILE and --out must differ: the interrupted file is kept as it is")
        if overrides_from_args(args) or args.config:
            raise ConfigError("--resume continues with the interrupted session's own settings; "
                              "drop the other options")
        config = config_of(args.resume)
    else:
        config = _resolved(args)
    with abort_on_signals({}) as holder:
        if args.resume:
            session = resume_session(args.resume, out, estimator=make_estimator(config),
                                     subscribers=progress, all_cores_at_catch_up=True)
        else:
            session = build_simulated(config, out, estimator=make_estimator(config),
                                      subscribers=progress, all_cores_at_catch_up=True)
        holder["runner"] = session.runner
        if "signal" in holder:  # arrived while the session was being built
            session.runner.abort(f"interrupted by {holder['signal']}", wait_for_estimates=False)
        status = session.runner.run()
    wall = time.perf_counter() - t0
    n = len(session.runner.history)
    known = session.source.has_truth and session.runner.mapping is not None
    fme = f", true FME {session.source.truth()[1]:.3f}" if known else ""
    print(f"{status}: {n} trials in {wall:.1f} s wall time{fme}; wrote {out}", file=sys.stdout)
    if status == "interrupted" and session.runner.stop_reason:
        print(f"curriculum-console: error: {session.runner.stop_reason}", file=sys.stderr)
    if "signal" in holder:
        print(f"curriculum-console: interrupted by {holder['signal']}; {out} keeps every completed "
              "trial (status aborted); continue it with simulate --resume", file=sys.stderr)
        return 130
    return 0 if status == "completed" else 1
