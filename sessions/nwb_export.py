"""Export a session as NWB (Neurodata Without Borders, pynwb; extra ``nwb``) for DANDI and other tools.

Two inputs: one of our session files (layout in docs/session-file.md), complete or interrupted,
and the public Kamboj et al. ``.mat`` participant. What goes where (documented in docs/nwb.md):

- ``subject``: the pseudonym only (``subject_id``), species *Homo sapiens*, sex unknown; the
  age is what ``age`` says (ISO 8601, e.g. ``P27Y``), by default ``P18Y/`` ("18 years or
  older"): our files record no age, and NWB requires one, so the default states only that
  participants are adults.
- ``acquisition``: ``joint_angles`` (T x n, rad) and ``cursor`` (T x 2, game units) as
  TimeSeries with the glove frames' time stamps (a start time and a rate when the stamps are
  exactly regular, as on the simulated participant's virtual clock), and ``trial_index`` (T, the training trial of each
  sample, -1 outside trials).
- ``trials``: one row per trial (interrupted attempts included, flagged) with the target and
  start (x, y), block, duration, captured, RE, SoT and score.
- ``events/session_events`` (an NWB 2.9 EventsTable): every event (pause, disconnect, warning
  ...) with its time stamp, kind and message.
- processing ``calibration``: the mapping (C and W per cursor axis), the synergies Phi, the
  mean posture and eigenvalues per joint/component, the recorded posture samples and a summary
  row (unit, variance explained).
- processing ``estimation``: the particle filter's estimates per trial (W_hat mean and SD,
  FME with its 90 % band, ESS) and, for a simulated participant, the true W_hat and FME.
- processing ``curriculum``: the decisions (chosen target, candidates, Q values, probabilities,
  planning and waiting times, fallback).
- file metadata: ``protocol`` names the curriculum and protocol, ``notes`` holds the resolved
  configuration (TOML) and the status, ``source_script`` the software version.

Time: NWB times are seconds since ``session_start_time``. Our files stamp samples on the
glove's clock (the simulated participant's virtual clock, or ``time.monotonic()`` for a real
glove), which has no fixed relation to the wall clock, so the export takes the first stream
sample as time 0 and sets ``session_start_time`` to the file's ``created_utc`` (a few seconds
before that sample at most: the file is created when the session starts). For the ``.mat``
data, trials are laid end to end on one time line exactly as the replay glove plays them
(``hardware.replay.MAT_TRIAL_STEP_S`` between trials, since the file keeps no time between
trials), and ``session_start_time`` is the creation date in the MAT-file header (when the file
was saved, the only date the file holds).
"""
from __future__ import annotations

import datetime as _dt
import re
import uuid
from pathlib import Path

import numpy as np

from core.errors import ConsoleError, require
from core.game import TARGETS

CURSOR_UNIT = "game units (grid squares of the 5 x 5 window, origin bottom left)"
ADULT = "P18Y/"  #: ISO 8601 age range "18 years or older", the default subject age
KEYWORDS = ["motor learning", "curriculum", "hand exoskeleton", "finger joint angles", "synergies"]
_ISO_AGE = re.compile(r"P(\d+Y)?(\d+M)?(\d+W)?(\d+D)?(/(P(\d+Y)?(\d+M)?(\d+W)?(\d+D)?)?)?")
_MAT_DATE = re.compile(rb"Created on: (\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})")


class ExportError(ConsoleError):
    """The input cannot be exported as asked (unknown kind of file, nothing to write)."""


def export_nwb(source: str | Path, out: str | Path, age: str = ADULT) -> Path:
    """Write ``source`` (a session file or the public ``.mat`` data) to the NWB file ``out``;
    ``age``: the participant's age as an ISO 8601 duration or range (``P27Y``, ``P18Y/``)."""
    require("pynwb", "nwb", "export --nwb")
    if not (_ISO_AGE.fullmatch(age) and age not in ("P", "P/")):
        raise ExportError(f"the age {age!r} is not an ISO 8601 duration; give e.g. P27Y (27 years) "
                          f"or {ADULT} (18 or older)")
    source, out = Path(source), Path(out)
    if not source.exists():
        raise ExportError(f"{source} does not exist; give a session file (.h5) or the public .mat data")
    with open(source, "rb") as fh:
        head = fh.read(128)
    if head.startswith(b"MATLAB 5.0"):
        nwb = _from_mat(source, head, age)
    else:
        nwb = _from_session(source, age)
    _write(nwb, out)
    return out


def _write(nwb, out: Path) -> None:
    from pynwb import NWBHDF5IO

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{out.stem}.part{out.suffix}")
    try:
        with NWBHDF5IO(str(tmp), "w") as io:
            io.write(nwb)
        tmp.replace(out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ExportError(f"cannot write {out}: {exc}") from None


# --- building blocks shared by both inputs ----------------------------------------------------

def _new_file(identifier: str, start: _dt.datetime, description: str, pseudonym: str, age: str, **meta):
    from pynwb import NWBFile
    from pynwb.file import Subject

    nwb = NWBFile(session_description=description, identifier=identifier,
                  session_start_time=start, timestamps_reference_time=start,
                  experiment_description=(
                      "Target-capture game driven by a personal joint-to-cursor mapping of 20 "
                      "finger joint angles (SenseGlove DK1): calibration on sign-language "
                      "postures, familiarization, then training trials whose targets a "
                      "curriculum chooses (Kamboj et al., automated curriculum design for "
                      "motor learning)."),
                  keywords=KEYWORDS, **meta)
    nwb.subject = Subject(subject_id=pseudonym, species="Homo sapiens", sex="U", age=age,
                          description="pseudonym only; no name or other identifying data"
                          + (" (age not recorded: 18 or older)" if age == ADULT else ""))
    return nwb


def _add_stream(nwb, t: np.ndarray, q: np.ndarray, x: np.ndarray, trial: np.ndarray | None) -> None:
    from pynwb import TimeSeries

    steps = np.unique(np.diff(t).round(9))
    clock = (dict(starting_time=float(t[0]), rate=float(1.0 / steps[0]))
             if len(steps) == 1 and steps[0] > 0 else dict(timestamps=t))
    nwb.add_acquisition(TimeSeries(
        name="joint_angles", data=q, unit="radians", **clock,
        description=f"{q.shape[1]} finger joint angles per glove frame (5 fingers x 4 linkage "
                    "angles, proximal to distal, for a DK1)"))
    nwb.add_acquisition(TimeSeries(
        name="cursor", data=x, unit=CURSOR_UNIT, **_same_clock(nwb, clock),
        description="cursor position (x, y) from the mapping x = C (q - q_mean) + (2.5, 2.5); "
                    "not clamped to the window"))
    if trial is not None:
        nwb.add_acquisition(TimeSeries(
            name="trial_index", data=trial, unit="n.a.", **_same_clock(nwb, clock),
            description="index of the training trial each sample belongs to, -1 outside trials",
            continuity="step"))


def _same_clock(nwb, clock: dict) -> dict:
    """The clock of ``joint_angles`` for another series: a link to its time stamps, or its rate."""
    return dict(timestamps=nwb.acquisition["joint_angles"]) if "timestamps" in clock else clock


def _add_trials(nwb, start: np.ndarray, stop: np.ndarray, columns: dict) -> None:
    """``columns``: name -> (description, values of one row each)."""
    for name, (desc, _) in columns.items():
        nwb.add_trial_column(name=name, description=desc)
    for i in range(len(start)):
        nwb.add_trial(start_time=float(start[i]), stop_time=float(stop[i]),
                      **{k: v[i] for k, (_, v) in columns.items()})


def _table(name: str, description: str, columns: dict):
    """A DynamicTable from ``columns``: name -> (description, array with one row per table row)."""
    from hdmf.common import DynamicTable, VectorData

    cols = [VectorData(name=k, description=d, data=np.asarray(v)) for k, (d, v) in columns.items()]
    return DynamicTable(name=name, description=description, columns=cols)


def _add_calibration(nwb, C, phi, W, q_mean=None, eigenvalues=None, samples=None, labels=None,
                     unit=None, explained=None, how="") -> None:
    mod = nwb.create_processing_module(
        "calibration", "the personal joint-to-cursor mapping from the calibration (docs/calibration.md)" + how)
    mod.add(_table("mapping", "one row per cursor axis (x, y): x = C (q - q_mean) + 2.5 and C = W Phi", {
        "axis": ("cursor axis", np.array(["x", "y"], dtype=object)),
        "C": ("row of the mapping C, game units per rad, one value per joint", C),
        "W": ("row of the synergy weights W (one value per synergy)", W)}))
    mod.add(_table("synergies", "the 4 synergies (rows of Phi), one value per joint", {
        "phi": ("synergy, one value per joint (scaled as in docs/calibration.md)", phi)}))
    if q_mean is not None:
        mod.add(_table("joints", "one row per joint (eigenvalues: one row per principal component, descending)", {
            "q_mean": ("mean calibration posture, rad (the window centre)", q_mean),
            "eigenvalue": ("covariance eigenvalue of the calibration data, rad^2, descending", eigenvalues)}))
        mod.add(_table("summary", "one row: the scale of the game window", {
            "unit": ("raw PCA-projection units per game unit", np.array([unit])),
            "explained": ("fraction of the calibration variance in the 4 synergies", np.array([explained]))}))
    if samples is not None and len(samples):
        mod.add(_table("posture_samples", "the recorded posture samples the mapping was computed from", {
            "posture": ("name of the sign-language posture held", np.asarray(labels, dtype=object)),
            "q": ("joint angles, rad", samples)}))


# --- our session files ------------------------------------------------------------------------

def _from_session(path: Path, age: str):
    from sessions.session_file import read_session

    d = read_session(path)
    a, tables = d.attrs, d.tables
    stream = tables.get("stream", {})
    status = str(a.get("status", "?"))
    times = [v for v in (stream.get("t"), tables.get("trials", {}).get("t_start"),
                         tables.get("events", {}).get("t")) if v is not None and len(v)]
    t0 = float(min(np.min(v) for v in times)) if times else 0.0
    start = _dt.datetime.fromisoformat(str(a.get("created_utc", "1970-01-01T00:00:00+00:00")))
    if start.tzinfo is None:
        start = start.replace(tzinfo=_dt.timezone.utc)
    identifier = str(a.get("session_id") or uuid.uuid5(
        uuid.NAMESPACE_URL, f"curriculum-console:{a.get('created_utc')}:{a.get('participant')}:{a.get('seed')}"))
    interrupted = status == "running"
    desc = (f"{'interrupted ' if interrupted else ''}session of the target-capture game, curriculum "
            f"{a.get('curriculum', '?')}, status {status}"
            + (" (the session did not finish; this file holds what was recorded up to the last "
               "completed trial)" if interrupted else ""))
    notes = (f"Exported from the Curriculum Console session file {path.name} (status {status}). "
             f"Time 0 is the first glove sample, on the glove clock at {t0:.6f} s. Glove: "
             f"{a.get('glove', '?')}; model preset: {a.get('model', '-')}; seed {a.get('seed', '?')}."
             + (" Problems found while reading: " + "; ".join(d.problems) if d.problems else "")
             + "\n\nResolved configuration (TOML):\n" + str(a.get("config_toml", "")))
    nwb = _new_file(identifier, start, desc, str(a.get("participant", "unknown")), age,
                    protocol=f"curriculum {a.get('curriculum', '?')}; protocol and every setting in notes",
                    notes=notes, source_script=f"curriculum-console {a.get('software_version', '?')}",
                    source_script_file_name="curriculum-console")
    if stream and len(stream["t"]):
        _add_stream(nwb, stream["t"] - t0, stream["q"], stream["x"], stream["trial"])
    tr = tables.get("trials")
    if tr and len(tr["t_start"]):
        s = tr["t_start"] - t0
        _add_trials(nwb, s, s + tr["duration"], {
            "trial": ("training trial number from 0 (a repeated interrupted trial keeps its number)", tr["trial"]),
            "block": ("block index from 0", tr["block"]),
            "target_x": ("centre of the target, x (game units)", tr["target"][:, 0]),
            "target_y": ("centre of the target, y (game units)", tr["target"][:, 1]),
            "start_x": ("centre of the previous target, x (game units)", tr["start"][:, 0]),
            "start_y": ("centre of the previous target, y (game units)", tr["start"][:, 1]),
            "duration": ("last minus first sample time (s)", tr["duration"]),
            "captured": ("True when the capture rule ended the trial, False when the time limit did",
                         tr["captured"].astype(bool)),
            "re": ("reach error RE (game units), docs/game.md", tr["re"]),
            "sot": ("straightness of trajectory SoT (dimensionless), docs/game.md", tr["sot"]),
            "score": ("score shown to the participant, 0..100", tr["score"]),
            "interrupted": ("True when a glove disconnect cut the trial off (it was repeated)",
                            tr["interrupted"].astype(bool))})
    ev = tables.get("events")
    if ev and len(ev["t"]):
        from pynwb.event import EventsTable

        events = EventsTable(name="session_events", description="events of the session (pauses, "
                             "breaks, disconnects, warnings, errors), stamped on the glove clock",
                             source_description="the Curriculum Console session runner")
        events.add_column("kind", "pause, resume, break, disconnect, reconnect, interrupted, skip, "
                                  "warning, error, aborted, resumed, estimator")
        events.add_column("message", "what happened, in words")
        for t, kind, msg in zip(ev["t"] - t0, ev["kind"], ev["message"]):
            events.add_event(timestamp=float(t), kind=str(kind), message=str(msg))
        nwb.add_events_table(events)
    fx = d.fixed
    C = fx.get("calibration/C")
    if C is not None and np.all(np.isfinite(C)):
        cal = tables.get("calibration", {})
        _add_calibration(nwb, C, fx["calibration/Phi"], fx["calibration/W"], fx["calibration/q_mean"],
                         fx["calibration/eigenvalues"], cal.get("q"), cal.get("labels"),
                         float(fx["calibration/unit"]), float(fx["calibration/explained"]))
    _add_estimation(nwb, tables.get("estimates"), tables.get("truth"))
    dec = tables.get("decisions")
    if dec and len(dec["trial"]):
        mod = nwb.create_processing_module("curriculum", f"decisions of the {a.get('curriculum', '?')} "
                                           "curriculum, one row per decision")
        targets = ", ".join(f"{i}: ({x:g}, {y:g})" for i, (x, y) in enumerate(TARGETS))
        mod.add(_table("decisions", f"the curriculum's choice of every next target; target indices {targets}", {
            "trial": ("the trial the decision is for", dec["trial"]),
            "chosen": ("index of the chosen target", dec["chosen"]),
            "candidates": ("admissible target indices, padded with -1", dec["candidates"]),
            "q_values": ("the plugin's Q value per candidate (NaN where it has none)", dec["q_values"]),
            "probabilities": ("probability of each candidate", dec["probabilities"]),
            "planning_ms": ("time the plugin took (ms; NaN when it raised or missed the deadline)",
                            dec["planning_ms"]),
            "waited_ms": ("time the game waited for the decision (ms)", dec["waited_ms"]),
            "fallback": ("True when the plugin failed, was late or returned garbage and the "
                         "curriculum's fallback (the heuristic for SNMPC, else random) chose the target",
                         dec["fallback"].astype(bool))}))
    return nwb


def _add_estimation(nwb, est: dict | None, truth: dict | None) -> None:
    if not (est and len(est["trial"])) and not (truth and len(truth["fme"])):
        return
    mod = nwb.create_processing_module("estimation", "the learner's latent skill W_hat (2 x 4, the "
                                       "learner's estimate of the synergy weights W) per trial")
    if est and len(est["trial"]):
        mod.add(_table("estimates", "particle-filter estimate after each trial (docs/estimation.md)", {
            "trial": ("trial index", est["trial"]),
            "w_hat_mean": ("posterior mean of W_hat (2 x 4)", est["w_hat_mean"]),
            "w_hat_std": ("posterior SD of W_hat (2 x 4)", est["w_hat_std"]),
            "fme_mean": ("FME estimate, ||C - W_hat Phi||_2 / ||C||_2", est["fme_mean"]),
            "fme_lo": ("5 % quantile of the FME", est["fme_lo"]),
            "fme_hi": ("95 % quantile of the FME", est["fme_hi"]),
            "ess": ("effective sample size of the particle cloud", est["ess"])}))
    if truth and len(truth["fme"]):
        mod.add(_table("truth", "the simulated participant's true state after each trial", {
            "trial": ("trial index", np.arange(len(truth["fme"]))),
            "w_hat": ("true W_hat (2 x 4)", truth["w_hat"]),
            "fme": ("true FME", truth["fme"])}))


# --- the public .mat participant --------------------------------------------------------------

def _from_mat(path: Path, head: bytes, age: str):
    from hardware.replay import MAT_TRIAL_STEP_S
    from sessions.analysis.data import load_mat

    p = load_mat(path)
    m = _MAT_DATE.search(head)
    start = (_dt.datetime.strptime(m.group(1).decode(), "%a %b %d %H:%M:%S %Y") if m
             else _dt.datetime(1970, 1, 1)).replace(tzinfo=_dt.timezone.utc)
    ts, qs, xs, idx, starts, stops, offset = [], [], [], [], [], [], 0.0
    for tr in p.trials:
        t = tr.t + offset
        ts.append(t)
        qs.append(tr.q)
        xs.append(tr.x)
        idx.append(np.full(len(t), tr.index, dtype=np.int32))
        starts.append(t[0])
        stops.append(t[-1])
        offset = t[-1] + MAT_TRIAL_STEP_S
    nwb = _new_file(str(uuid.uuid5(uuid.NAMESPACE_URL, f"kamboj2024:{path.name}")), start,
                    f"public participant {p.name} of Kamboj et al. 2024 (arXiv 2404.13258): 8 x 60 "
                    "target-capture trials with a random target sequence",
                    p.name, age, protocol="random target sequence, 8 blocks x 60 trials",
                    notes=(f"Converted from {path.name} (MIT licence, see its LICENSE file). The file "
                           "keeps each trial's time from its own start and no time between trials: "
                           f"trials are laid end to end {MAT_TRIAL_STEP_S} s apart. session_start_time "
                           "is the MAT-file header's creation date. RE and SoT are computed from the "
                           "recorded samples (docs/game.md); W = C pinv(Phi). No calibration samples, "
                           "estimates or decisions are in the file."),
                    source_script="curriculum-console export --nwb",
                    source_script_file_name="curriculum-console",
                    related_publications=["https://doi.org/10.48550/arXiv.2404.13258"])
    _add_stream(nwb, np.concatenate(ts), np.concatenate(qs), np.concatenate(xs), np.concatenate(idx))
    tx = np.array([TARGETS[t.target] for t in p.trials])
    sx = np.array([TARGETS[t.start] for t in p.trials])
    _add_trials(nwb, np.array(starts), np.array(stops), {
        "trial": ("trial number from 0", np.array([t.index for t in p.trials])),
        "block": ("block index from 0", np.array([t.block for t in p.trials])),
        "target_x": ("centre of the target, x (game units)", tx[:, 0]),
        "target_y": ("centre of the target, y (game units)", tx[:, 1]),
        "start_x": ("centre of the previous target, x (game units)", sx[:, 0]),
        "start_y": ("centre of the previous target, y (game units)", sx[:, 1]),
        "duration": ("last minus first sample time (s)", np.array(stops) - np.array(starts)),
        "re": ("reach error RE (game units), computed from the samples (docs/game.md)",
               np.array([t.re for t in p.trials])),
        "sot": ("straightness of trajectory SoT (dimensionless), computed from the samples",
                np.array([t.sot for t in p.trials]))})
    _add_calibration(nwb, p.C, p.phi, p.W, how="; here the file's C and Phi, W = C pinv(Phi)")
    return nwb
