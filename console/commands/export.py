"""``export FILE --nwb OUT``: a session (or the public .mat participant) as an NWB file (extra ``nwb``)."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("export", help="write a session as NWB for DANDI and other tools (extra nwb)",
                       description="Write a session file, complete or interrupted, or the public "
                                   "Kamboj et al. .mat data as an NWB file (docs/nwb.md).")
    p.add_argument("file", help="session file (.h5) or the public .mat data")
    p.add_argument("--nwb", required=True, metavar="OUT", help="NWB file to write (.nwb)")
    p.add_argument("--age", default="P18Y/",
                   help="the participant's age, ISO 8601 (P27Y = 27 years); default P18Y/ (18 or "
                        "older), since session files record no age")
    p.set_defaults(run=run)


def run(args) -> int:
    from sessions.nwb_export import export_nwb

    out = export_nwb(args.file, args.nwb, args.age)
    print(f"wrote {out}")
    return 0
