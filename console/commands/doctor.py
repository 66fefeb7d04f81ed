"""``doctor``: check what a lab machine needs (display and Qt libraries, serial access for the
DK1, HDF5, the numba cache, the extras) and say what to fix."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("doctor", help="check this machine for the console and say what to fix",
                       description="Check the display and Qt's platform libraries, serial access to "
                                   "the DK1 (group dialout, udev rule), HDF5, the numba cache and "
                                   "the optional extras. Exit status 1 when a required item needs fixing.")
    p.set_defaults(run=run)


def run(args) -> int:
    from console.desktop import doctor_checks

    checks = doctor_checks()
    for check in checks:
        print(check.line())
    broken = [c for c in checks if c.required and not c.ok]
    print(f"{len(broken)} to fix" if broken else "all required items are in order")
    return 1 if broken else 0
