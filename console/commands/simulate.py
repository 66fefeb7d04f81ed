"""``simulate``: one full session headless with the simulated participant."""
from __future__ import annotations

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
        blocks = args.blocks or None
        if args.trials < 1:
            raise ConfigError("--trials must be at least 1")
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


def run(args) -> int:
    from sessions.estimation import make_estimator
    from sessions.resume import config_of
    from sessions.simulate import build_simulated

    out = Path(args.out)
    if out.exists() and not args.force:
        raise ConfigError(f"{out} exists; choose another --out or pass --force to overwrite it")
    if not out.parent.exists():
        raise ConfigError(f"folder {out.parent} does not exist; create it or choose another --out")

    def progress(kind, payload):
        if kind == "trial" and not args.quiet:
            summary, sc = payload
            if (summary.index + 1) % 60 == 0:
                print(f"  trial {summary.index + 1}: duration {summary.duration:.2f} s, "
                      f"RE {summary.re:.3f}, SoT {summary.sot:.3f}", flush=True)

    t0 = time.perf_counter()
    from sessions.warmup import warm_up

    if not args.quiet:
        print("compiling numerical kernels (cached after the first run)...", flush=True)
    warm = warm_up(config_of(args.resume) if args.resume else _resolved(args))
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
        session = resume_session(args.resume, out, estimator=make_estimator(config),
                                   listeners=(progress,))
    else:
        config = _resolved(args)
        session = build_simulated(config, out, estimator=make_estimator(config), listeners=(progress,))
    status = session.runner.run()
    wall = time.perf_counter() - t0
    n = len(session.runner.history)
    _, fme = session.participant.truth()
    print(f"{status}: {n} trials in {wall:.1f} s wall time, true FME {fme:.3f}; wrote {out}",
          file=sys.stdout)
    return 0 if status == "completed" else 1
