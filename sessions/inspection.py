"""A readable summary of any session file, complete, interrupted or damaged."""
from __future__ import annotations

import numpy as np

from sessions.session_file import read_session

EXPECTED = ("calibration", "stream", "trials", "estimates", "decisions", "events")
ROOT_ATTRS = ("format_version", "software_version", "created_utc", "participant", "curriculum",
              "glove", "seed", "status")


def summarise(path) -> list[str]:
    """Lines describing the file: attributes, what each group holds, what is missing."""
    d = read_session(path)
    a = d.attrs
    lines = [f"{d.path}: Curriculum Console session, format {a.get('format_version', '?')}, "
             f"status {a.get('status', '?')}"]
    missing_attrs = [k for k in ROOT_ATTRS if k not in a]
    lines.append("  participant {p}, curriculum {c}, glove {g}, seed {s}, created {t}".format(
        p=a.get("participant", "?"), c=a.get("curriculum", "?"), g=a.get("glove", "?"),
        s=a.get("seed", "?"), t=a.get("created_utc", "?")))
    if a.get("status") == "running":
        lines.append("  the session did not finish (killed or crashed); everything up to the last "
                     "completed trial is kept and the session can be resumed")
    unit = d.fixed.get("calibration/unit")
    if unit is not None and np.isfinite(unit):
        n_cal = d.rows("calibration")
        labels = d.tables.get("calibration", {}).get("labels", [])
        lines.append(f"  calibration: {n_cal} samples of {len(set(labels))} postures, unit "
                     f"{float(unit):.4g}, variance explained {float(d.fixed['calibration/explained']):.1%}")
    else:
        lines.append("  calibration: missing (not completed)")
    stream = d.tables.get("stream")
    if stream:
        t = stream["t"]
        lines.append(f"  stream: {len(t)} samples, {t[-1] - t[0]:.1f} s" if len(t) else "  stream: empty")
    trials = d.tables.get("trials", {})
    n = d.rows("trials")
    if n:
        ok = trials["interrupted"] == 0
        blocks = np.unique(trials["block"][ok]) + 1
        lines.append(f"  trials: {int(ok.sum())} completed in blocks {blocks.min()}-{blocks.max()}"
                     f" ({int((~ok).sum())} interrupted), captured {trials['captured'][ok].mean():.0%}, "
                     f"median duration {np.median(trials['duration'][ok]):.2f} s, "
                     f"median RE {np.median(trials['re'][ok]):.3f}, median SoT {np.median(trials['sot'][ok]):.3f}")
    else:
        lines.append("  trials: none")
    for group, label in (("estimates", "estimates"), ("decisions", "decisions"), ("truth", "truth")):
        rows = d.rows(group)
        if rows:
            extra = ""
            if group == "truth":
                extra = f", final true FME {d.tables['truth']['fme'][-1]:.3f}"
            if group == "estimates":
                extra = f", final FME estimate {d.tables['estimates']['fme_mean'][-1]:.3f}"
            if group == "decisions":
                fb = int(d.tables["decisions"]["fallback"].sum())
                extra = f", {fb} fallbacks"
            lines.append(f"  {label}: {rows} rows{extra}")
        elif group != "truth":
            lines.append(f"  {label}: missing")
    ev = d.tables.get("events", {})
    if d.rows("events"):
        kinds, counts = np.unique(ev["kind"].astype(str), return_counts=True)
        lines.append("  events: " + ", ".join(f"{c} {k}" for k, c in zip(kinds, counts)))
    if missing_attrs:
        lines.append(f"  missing root attributes: {', '.join(missing_attrs)}")
    for p in d.problems:
        lines.append(f"  problem: {p}")
    return lines
