"""``report FILE --out DIR``: one HTML page with its PNG figures that a reviewer reads in a browser."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("report", help="write a session report (HTML page and PNG figures)",
                       description="Write DIR/report.html and its figures for a session file, also "
                                   "an interrupted one: protocol and configuration, calibration quality, "
                                   "the FME estimate with its band, RE and SoT, decisions and events.")
    p.add_argument("file", help="session file (.h5)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report.html and its PNGs")
    p.set_defaults(run=run)


def run(args) -> int:
    from sessions.session_report import write_report

    print(f"wrote {write_report(args.file, args.out)}")
    return 0
