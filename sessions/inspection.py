"""A readable summary of any session file, complete, interrupted or damaged."""
from __future__ import annotations

import numpy as np

from core.errors import SessionFileError
from sessions.file_lock import in_use_text
from sessions.superblock import write_flags
from sessions.session_file import read_session

EXPECTED = ("calibration", "stream", "trials", "estimates", "decisions", "events")
ROOT_ATTRS = ("format_version", "software_version", "created_utc", "participant", "curriculum",
              "glove", "seed", "status")


def _status_lines(path, status) -> list[str]:
    """What the status and the writer lock say: being written, crashed, recovered."""
    writer = in_use_text(path)
    if writer is not None:
        return [f"  being written now by {writer}; what is shown is up to its last flush"]
    lines = []
    if status == "failed":
        lines.append("  the session failed to start (its error event says why); nothing to resume, "
                     "start a new session")
    if status in ("running", "interrupted"):
        lines.append("  the session did not finish (killed, crashed or stopped); everything up to "
                     "the last completed trial is kept and the session can be resumed "
                     "(simulate --resume FILE --out NEW.h5, or the GUI)")
    try:
        flags = write_flags(path)
    except SessionFileError:
        flags = 0  # read_session has opened it, so the flags are not what stops readers
    if flags:
        lines.append(f"  HDF5 write flags still set: readers other than ours refuse the file; "
                     f"run `curriculum-console recover {path}` to clear them (a backup is kept)")
    return lines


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
    lines += _status_lines(d.path, a.get("status"))
    for part in (_calibration_line, _stream_line, _trials_line, _group_lines, _events_line):
        try:
            lines += part(d)
        except (KeyError, ValueError, IndexError, TypeError) as exc:
            lines.append(f"  problem: {part.__doc__} cannot be summarised ({type(exc).__name__}: "
                         f"{exc}); the rest of the file is shown")
    if missing_attrs:
        lines.append(f"  missing root attributes: {', '.join(missing_attrs)}")
    for p in d.problems:
        lines.append(f"  problem: {p}")
    return lines


def _calibration_line(d) -> list[str]:
    """the calibration"""
    unit = d.fixed.get("calibration/unit")
    if unit is None or not np.isfinite(unit):
        return ["  calibration: missing (not completed)"]
    labels = d.tables.get("calibration", {}).get("labels", [])
    return [f"  calibration: {d.rows('calibration')} samples of {len(set(labels))} postures, unit "
            f"{float(unit):.4g}, variance explained {float(d.fixed['calibration/explained']):.1%}"]


def _stream_line(d) -> list[str]:
    """the stream"""
    stream = d.tables.get("stream")
    if not stream:
        return []
    t = stream["t"]
    return [f"  stream: {len(t)} samples, {t[-1] - t[0]:.1f} s" if len(t) else "  stream: empty"]


def _trials_line(d) -> list[str]:
    """the trials"""
    trials = d.tables.get("trials", {})
    if not d.rows("trials"):
        return ["  trials: none"]
    ok = trials["interrupted"] == 0
    blocks = np.unique(trials["block"][ok]) + 1
    return [f"  trials: {int(ok.sum())} completed in blocks {blocks.min()}-{blocks.max()}"
            f" ({int((~ok).sum())} interrupted), captured {trials['captured'][ok].mean():.0%}, "
            f"median duration {np.median(trials['duration'][ok]):.2f} s, "
            f"median RE {np.median(trials['re'][ok]):.3f}, median SoT {np.median(trials['sot'][ok]):.3f}"]


def _group_lines(d) -> list[str]:
    """the estimates, decisions or truth"""
    lines = []
    for group in ("estimates", "decisions", "truth"):
        rows = d.rows(group)
        if rows:
            extra = ""
            if group == "truth":
                extra = f", final true FME {d.tables['truth']['fme'][-1]:.3f}"
            if group == "estimates":
                extra = f", final FME estimate {d.tables['estimates']['fme_mean'][-1]:.3f}"
            if group == "decisions":
                extra = f", {int(d.tables['decisions']['fallback'].sum())} fallbacks"
            lines.append(f"  {group}: {rows} rows{extra}")
        elif group == "estimates" and _filter_off(d):
            lines.append("  estimates: none (recorded with [estimator] enabled = false)")
        elif group != "truth":
            lines.append(f"  {group}: missing")
    return lines


def _filter_off(d) -> bool:
    """Whether the session's stored configuration switched the estimator off."""
    import tomllib

    try:
        return tomllib.loads(d.attrs.get("config_toml", "")).get("estimator", {}).get("enabled", True) is False
    except tomllib.TOMLDecodeError:
        return False


def _events_line(d) -> list[str]:
    """the events"""
    if not d.rows("events"):
        return []
    kinds, counts = np.unique(d.tables["events"]["kind"].astype(str), return_counts=True)
    return ["  events: " + ", ".join(f"{c} {k}" for k, c in zip(kinds, counts))]
