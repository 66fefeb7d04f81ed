"""Participants' trials from our session files and from the public Kamboj et al. ``.mat`` data.

Both kinds of input become a :class:`Participant`: the mapping (C, Phi, W) and one
:class:`Trial` per completed training trial with its samples (time in s from the trial's first
sample, cursor in game units, joint angles in rad), its start and target (indices into
:data:`core.game.TARGETS`), block, SoT and RE. ``analyze`` and ``fit`` read only this.

Choices:

- Session files: the completed trials with their samples as
  :func:`sessions.completed_trials.completed_trials` reads them (a row of ``/trials`` whose
  ``interrupted`` flag is 0; its ``/stream`` rows from the row's ``t_start`` on). SoT and RE
  are the recorded values; reading stops at the first trial without samples. FME per trial is the particle filter's estimate
  (``/estimates/fme_mean``) when every trial has one, otherwise the simulated participant's
  true FME (``/truth/fme``), otherwise none.
- ``.mat`` data: block b, trial j of ``data_all``; W = C Phi^+ (C is not exactly W Phi in that
  file); SoT and RE are computed with :mod:`core.game` on the recorded samples. The group is
  ``random`` (the 2024 study's targets are a random sequence), the name is the file stem.
- Repeated time stamps are kept as recorded; consumers that interpolate use
  :func:`unique_times`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import SessionFileError
from core.game import TARGETS, reach_error, straightness, target_index
from hardware.errors import MatDataError
from hardware.public_mat import read_public_mat
from sessions.analysis.extras import AnalysisError
from sessions.completed_trials import completed_trials

MAT_GROUP = "random"  #: group of the public .mat participant (a random target sequence)


@dataclass
class Trial:
    """One completed training trial. ``index``: 0-based position in the session; ``block``:
    0-based; ``start``/``target``: indices into TARGETS; ``t`` (T,) s from the first sample,
    ``x`` (T, 2) game units, ``q`` (T, n) rad; ``sot`` dimensionless, ``re`` game units."""

    index: int
    block: int
    start: int
    target: int
    t: np.ndarray
    x: np.ndarray
    q: np.ndarray
    sot: float
    re: float

    @property
    def pair(self) -> str:
        """The target pair as "start->target" (indices into TARGETS)."""
        return f"{self.start}->{self.target}"


@dataclass
class Participant:
    """One session of one participant: its mapping, trials and FME per trial.

    ``C`` (2, n) game units per rad, ``phi`` (4, n), ``W`` (2, 4); ``fme`` (trials,) or None,
    ``fme_kind`` "estimated" (particle filter), "true" (simulated participant) or "".
    """

    name: str
    group: str
    source: Path
    C: np.ndarray
    phi: np.ndarray
    W: np.ndarray
    trials: list[Trial] = field(default_factory=list)
    fme: np.ndarray | None = None
    fme_kind: str = ""
    session_id: str = ""  #: the file's session_id (or its identity attributes in older files)

    @property
    def n_joints(self) -> int:
        return self.C.shape[1]


def unique_times(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop samples whose time stamp repeats the previous one (keeping the last of each run),
    so that ``t`` is strictly increasing for interpolation. ``values`` is (T, ...)."""
    t = np.asarray(t, dtype=float)
    keep = np.ones(len(t), dtype=bool)
    keep[:-1] = np.diff(t) > 0
    return t[keep], np.asarray(values)[keep]


def load_mat(path: str | Path) -> Participant:
    """The public Kamboj et al. participant (:func:`hardware.public_mat.read_public_mat`)."""
    try:
        data = read_public_mat(path)
    except MatDataError as exc:
        raise AnalysisError(str(exc)) from None
    trials = []
    for tr in data.trials:
        t = tr.t - tr.t[0]
        start, target = target_index(tr.start), target_index(tr.target)
        trials.append(Trial(len(trials), tr.block, start, target, t, tr.x, tr.q,
                            straightness(tr.x, TARGETS[start], TARGETS[target]),
                            reach_error(t, tr.x, TARGETS[target])))
    return Participant(data.path.stem, MAT_GROUP, data.path, data.C, data.phi, data.W(), trials)


FME_SOURCES = ("auto", "estimated", "true")


def load_session(path: str | Path, fme: str = "auto") -> Participant:
    """A Curriculum Console session file (layout in docs/session-file.md).

    ``fme``: which FME per trial to keep: "auto" (the particle filter's estimate when every
    trial has one, else the simulated participant's truth), "estimated" or "true" only.
    """
    from sessions.session_file import read_session

    path = Path(path)
    data = read_session(path)
    cal, tr, st = data.fixed, data.tables.get("trials", {}), data.tables.get("stream", {})
    C, phi, W = (np.asarray(cal.get(f"calibration/{k}", np.nan), dtype=float) for k in ("C", "Phi", "W"))
    if C.ndim != 2 or not np.all(np.isfinite(C)) or not np.all(np.isfinite(phi)):
        raise AnalysisError(f"{path} has no calibration (its mapping is NaN): the session ended "
                            "before calibration finished; leave it out of the analysis")
    if not tr or not st:
        raise AnalysisError(f"{path} holds no trials; leave it out of the analysis")
    trials = []
    for trial in completed_trials(data)[0]:
        if len(trial.t) == 0:
            break  # a crash cut the stream short; later rows cannot be complete either
        trials.append(Trial(trial.order, trial.block, trial.start, trial.target, trial.t - trial.t[0],
                            trial.x, trial.q, trial.sot, trial.re))
    if not trials:
        raise AnalysisError(f"{path} holds no completed trials; leave it out of the analysis")
    fme_values, kind = None, ""
    est = data.tables.get("estimates", {})
    truth = data.tables.get("truth", {})
    if fme in ("auto", "estimated") and est and len(est["fme_mean"]) >= len(trials):
        order_e = np.argsort(np.asarray(est["trial"]), kind="stable")
        fme_values, kind = np.asarray(est["fme_mean"], dtype=float)[order_e][:len(trials)], "estimated"
    elif fme in ("auto", "true") and truth and len(truth["fme"]) >= len(trials):
        fme_values, kind = np.asarray(truth["fme"], dtype=float)[:len(trials)], "true"
    name = str(data.attrs.get("participant", "") or path.stem)
    group = str(data.attrs.get("curriculum", "") or "unknown")
    a = data.attrs
    session_id = str(a.get("session_id") or "|".join(str(a.get(k, "")) for k in (
        "created_utc", "participant", "seed", "curriculum")))
    return Participant(name, group, path, C, phi, W, trials, fme_values, kind, session_id)


def load(path: str | Path, fme: str = "auto") -> Participant:
    """A session file (.h5/.hdf5) or the public .mat data, by its suffix (``fme``: see
    :func:`load_session`)."""
    path = Path(path)
    if not path.exists():
        raise AnalysisError(f"{path} does not exist; give session files (.h5) or the public .mat data")
    if path.suffix.lower() == ".mat":
        return load_mat(path)
    try:
        return load_session(path, fme)
    except SessionFileError:
        raise
    except (KeyError, ValueError, IndexError) as exc:
        raise AnalysisError(f"{path}: the session file lacks what the analysis needs ({exc})") from None


def drop_duplicate_sessions(parts: list[Participant], notes: list | None = None) -> list[Participant]:
    """One participant per session: files with the same ``session_id`` (a copy of a file, or an
    interrupted file and its resumed continuation) are merged into the one with the most
    trials; each merge is reported in ``notes``."""
    best: dict[str, Participant] = {}
    for p in parts:
        if not p.session_id:
            best[f"{id(p)}"] = p
            continue
        kept = best.setdefault(p.session_id, p)
        if kept is not p:
            winner, loser = (p, kept) if len(p.trials) > len(kept.trials) else (kept, p)
            best[p.session_id] = winner
            if notes is not None:
                notes.append(f"duplicate session: {loser.source} is the same session as "
                             f"{winner.source} (session_id {p.session_id}); counted once, from "
                             f"{winner.source.name} ({len(winner.trials)} trials)")
    keep = {id(p) for p in best.values()}
    return [p for p in parts if id(p) in keep]


def load_many(paths, fme: str = "auto", notes: list | None = None) -> list[Participant]:
    """Load every input, one participant per session (duplicates are merged and reported in
    ``notes``, see :func:`drop_duplicate_sessions`); participants sharing a pseudonym
    (simulated sessions all start as P001) are told apart by their file name, "P001/run3"."""
    if fme not in FME_SOURCES:
        raise AnalysisError(f"the FME source must be one of {', '.join(FME_SOURCES)}, got {fme!r}")
    parts = drop_duplicate_sessions([load(p, fme) for p in paths], notes)
    if not parts:
        raise AnalysisError("no input files given")
    names = [p.name for p in parts]
    for p in parts:
        if names.count(p.name) > 1:
            p.name = f"{p.name}/{p.source.stem}"
    names = [p.name for p in parts]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise AnalysisError(f"the same session is given twice ({', '.join(sorted(dup))}); give each file once")
    return parts


def block_count(participants) -> int:
    """Largest number of blocks any participant played."""
    return max((max(t.block for t in p.trials) + 1 for p in participants), default=0)
