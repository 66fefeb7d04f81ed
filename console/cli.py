"""The command line: ``curriculum-console`` opens the GUI, subcommands run headless jobs.

Each subcommand lives in a module of :mod:`console.commands` with ``add_parser(subparsers)``
and ``run(args) -> int``. User mistakes (our ConsoleError subclasses) print one line on stderr
and exit with status 2; nothing but a bug prints a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from console.log_file import setup_logging
from core.errors import ConsoleError

log = logging.getLogger("console.cli")

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ["simulate", "study", "leverage", "inspect", "recover", "filters", "fake_dk1", "analyze", "fit",
            "export", "report", "doctor"]


def _load_commands():
    mods = []
    for name in COMMANDS:
        try:
            mods.append(importlib.import_module(f"console.commands.{name}"))
        except ModuleNotFoundError as exc:
            if exc.name != f"console.commands.{name}":
                raise
    return mods


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="curriculum-console",
        description="Run motor-learning sessions with a SenseGlove DK1. Without a command the GUI opens.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _load_commands():
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging()
    log.info("curriculum-console %s", " ".join(sys.argv[1:] if argv is None else argv))
    from sessions.kernel_cache import clear_stale_kernels

    if clear_stale_kernels():  # before any kernel runs: sources changed since they were compiled
        log.info("numba kernels recompile: their sources changed")
    try:
        if args.command is None:
            from console.desktop import preflight

            preflight()  # before Qt: a missing system library is one line naming its package
            from console.gui.app import run_gui
            return run_gui()
        return int(args.run(args) or 0)
    except ConsoleError as exc:
        log.warning("error: %s", exc)
        print(f"curriculum-console: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        log.info("interrupted")
        print("curriculum-console: interrupted", file=sys.stderr)
        return 130
    except Exception:
        log.exception("unexpected error (a bug)")
        raise


if __name__ == "__main__":
    sys.exit(main())
