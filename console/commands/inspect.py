"""``inspect FILE``: summarise a session file, a damaged one too."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("inspect", help="summarise a session file and say what is missing")
    p.add_argument("file", help="session file (.h5)")
    p.set_defaults(run=run)


def run(args) -> int:
    from sessions.inspection import summarise

    print("\n".join(summarise(args.file)))
    return 0
