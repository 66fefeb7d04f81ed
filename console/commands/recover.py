"""``recover FILE``: clear a crashed session file's HDF5 write flags so every reader opens it."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("recover", help="make a crashed session file open in any HDF5 reader "
                       "(clears its write flags, checks its checksums, marks it interrupted)")
    p.add_argument("file", help="session file (.h5) of a killed or crashed session")
    p.add_argument("--no-backup", action="store_true",
                   help="do not keep a copy of the file as it was (FILE.before-recover.h5)")
    p.set_defaults(run=run)


def run(args) -> int:
    from sessions.recovery import recover

    print("\n".join(recover(args.file, backup=not args.no_backup)))
    return 0
