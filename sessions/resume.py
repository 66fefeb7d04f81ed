"""Resuming a session that was interrupted (killed, crashed, aborted, glove lost).

The interrupted file is never modified: everything it holds up to its last completed trial is
copied into a new file, which then continues with the next trial, with the same glove source
and settings (from the file's config_toml), skipping calibration and familiarization. For the
simulated participant the hidden state is restored from the file too (W_hat from /truth, the
hand from the last glove sample, the clock from the last stamp); its random stream is re-seeded
from (seed, trials done), so a resumed simulation is statistically, not bit-for-bit, the same
as an uninterrupted one. The estimator continues from its checkpoint (``restore``).
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from core.calibration import Mapping
from core.curriculum import TrialSummary
from core.errors import SessionFileError
from hardware.simulated import SimulatedParticipant
from sessions.config import resolve
from sessions.completed_trials import completed_trials
from sessions.file_lock import in_use_text
from sessions.session_file import SessionData, read_session
from sessions.runner import ResumePoint
from sessions.simulate import Session, build_session, make_glove

COPIED_GROUPS = ("calibration", "trials", "decisions", "truth", "estimates", "events")
#: Groups a resume rebuilds the session from: a damaged chunk in one of them refuses the resume
#: (a last flush cut off by a kill does not: the rows before it are whole, and the resume
#: continues after the last trial whose rows all reached the file).
RESUMED_FROM = ("calibration", "stream", "trials", "decisions", "truth")


def _mapping(d: SessionData) -> Mapping:
    fx = d.fixed
    if not np.all(np.isfinite(fx.get("calibration/Phi", np.nan))):
        raise SessionFileError(f"{d.path} was interrupted before calibration finished; "
                               "nothing to resume, start a new session")
    return Mapping(phi=fx["calibration/Phi"], W=fx["calibration/W"], C=fx["calibration/C"],
                   q_mean=fx["calibration/q_mean"], unit=float(fx["calibration/unit"]),
                   eigenvalues=fx["calibration/eigenvalues"], explained=float(fx["calibration/explained"]))


def config_of(session: SessionData | str | Path):
    """The resolved configuration a session file was recorded with (its config_toml)."""
    d = session if isinstance(session, SessionData) else read_session(session)
    try:
        return resolve(tomllib.loads(str(d.attrs["config_toml"])), source=f"{d.path} config_toml", stored=True)
    except (KeyError, tomllib.TOMLDecodeError) as exc:
        raise SessionFileError(f"{d.path} has no readable config_toml attribute ({exc}); "
                               "it cannot be resumed") from None


def completed_history(d: SessionData) -> list[TrialSummary]:
    """The completed (not interrupted) trials of a session file, as the curricula see them."""
    return [trial.summary() for trial in completed_trials(d, samples=False)[0]]


def _kept_stream(d: SessionData, n_done: int):
    """Stream rows up to the end of the last completed trial (rows of a trial whose trial row
    never reached the file are dropped)."""
    s = d.tables.get("stream")
    if not s or not len(s["t"]):
        return None
    trial = s["trial"]
    if n_done and (trial == n_done - 1).any():
        last = int(np.flatnonzero(trial == n_done - 1)[-1]) + 1
    else:
        last = int(np.flatnonzero(trial == -1)[-1]) + 1 if (trial == -1).any() else 0
    keep = np.arange(last)
    keep = keep[trial[:last] < n_done]
    return {k: v[keep] for k, v in s.items()}


def resume_session(old: str | Path, new: str | Path, estimator=None, subscribers=(),
                   **runner_options) -> Session:
    """Build a session that continues ``old`` into the new file ``new`` (nothing runs yet)."""
    writer = in_use_text(old)
    if writer is not None:
        raise SessionFileError(f"{old} is being written now by {writer}; resume it only after "
                               "that session has ended (or was stopped)")
    d = read_session(old)
    if d.attrs.get("status") == "completed":
        raise SessionFileError(f"{old} is a completed session; there is nothing to resume")
    lost = [p for p in d.problems if p.split("/")[0] in RESUMED_FROM and p not in d.tail_cuts]
    if lost:  # the continuation would be built on rows that are not there
        raise SessionFileError(f"{old} has damaged parts a resume needs ({'; '.join(lost)}); "
                               "`curriculum-console inspect` shows what is left of it")
    config = config_of(d)
    history = completed_history(d)
    n_done = len(history)
    stream = _kept_stream(d, n_done)
    t_last = float(stream["t"][-1]) if stream is not None else 0.0
    source = make_glove(config)
    # one /truth row per completed trial: a row whose trial row never reached the file is dropped
    truth = {k: v[:n_done] for k, v in d.tables["truth"].items()} if d.rows("truth") else None
    if isinstance(source, SimulatedParticipant):  # its hidden state from the file
        if n_done and (truth is None or len(truth["w_hat"]) < n_done):
            raise SessionFileError(f"{old} holds the simulated participant's state after only "
                                   f"{d.rows('truth')} of its {n_done} completed trials (/truth); "
                                   "it cannot be resumed, start a new session")
        source.restore(np.random.SeedSequence([int(config["session.seed"]), 104729, n_done]),
                       truth["w_hat"][-1] if truth is not None else None,
                       stream["q"][-1] if stream is not None else None, t_last)
    session = build_session(config, new, estimator=estimator, subscribers=subscribers, source=source,
                            resume=ResumePoint(_mapping(d), tuple(history), estimator_state=d),
                            extra_attrs={"resumed_from": str(Path(old).resolve()),
                                         **({"session_id": str(d.attrs["session_id"])}
                                            if d.attrs.get("session_id") else {})},
                            **runner_options)
    w = session.writer
    if stream is not None:
        w.append("stream", **stream)
    for group in COPIED_GROUPS:
        table = truth if group == "truth" else d.tables.get(group)
        if table:
            if group == "decisions":
                table = {k: v[: d.rows("trials")] for k, v in table.items()}
            w.append(group, **table)
    for name, value in d.fixed.items():
        w.write_fixed(name, value)
    w.append("events", t=[t_last], kind=["resumed"],
             message=[f"resumed from {Path(old).name} after {n_done} completed trials"])
    w.flush()
    return session
