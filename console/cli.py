"""The command line: ``curriculum-console`` opens the GUI, subcommands run headless jobs.

Each subcommand lives in a module of :mod:`console.commands` with ``add_parser(subparsers)``
and ``run(args) -> int``. User mistakes (our ConsoleError subclasses) print one line on stderr
and exit with status 2; nothing but a bug prints a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from core.errors import ConsoleError

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ["simulate", "study", "inspect", "filters", "fake_dk1", "analyze", "fit"]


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
    try:
        if args.command is None:
            from console.gui.app import run_gui
            return run_gui()
        return int(args.run(args) or 0)
    except ConsoleError as exc:
        print(f"curriculum-console: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("curriculum-console: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
