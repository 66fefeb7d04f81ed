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
from core.game import target_index
from hardware.simulated import SimulatedParticipant
from sessions.config import resolve
from sessions.session_file import SessionData, read_session
from sessions.simulate import Session, build_session

COPIED_GROUPS = ("calibration", "trials", "decisions", "truth", "estimates", "events")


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
        return resolve(tomllib.loads(str(d.attrs["config_toml"])), source=f"{d.path} config_toml")
    except (KeyError, tomllib.TOMLDecodeError) as exc:
        raise SessionFileError(f"{d.path} has no readable config_toml attribute ({exc}); "
                               "it cannot be resumed") from None


def completed_history(d: SessionData) -> list[TrialSummary]:
    """The completed (not interrupted) trials of a session file, as the curricula see them."""
    t = d.tables.get("trials", {})
    out = []
    for i in range(d.rows("trials")):
        if t["interrupted"][i]:
            continue
        out.append(TrialSummary(index=int(t["trial"][i]), block=int(t["block"][i]),
                                start=target_index(t["start"][i]), target=target_index(t["target"][i]),
                                duration=float(t["duration"][i]), captured=bool(t["captured"][i]),
                                re=float(t["re"][i]), sot=float(t["sot"][i])))
    return out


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


def _restore_participant(p: SimulatedParticipant, d: SessionData, stream, seed, n_done, t_last):
    p.rng = np.random.default_rng(np.random.SeedSequence([seed, 104729, n_done]))
    truth = d.tables.get("truth")
    if truth is not None and d.rows("truth"):
        p.w_hat = np.array(truth["w_hat"][-1], dtype=float)
    if stream is not None:
        p.q = np.array(stream["q"][-1], dtype=float)
        p.k = int(round(t_last / p.dt)) + 1


def resume_session(old: str | Path, new: str | Path, estimator=None, listeners=(),
                   **runner_options) -> Session:
    """Build a session that continues ``old`` into the new file ``new`` (nothing runs yet)."""
    d = read_session(old)
    if d.attrs.get("status") == "completed":
        raise SessionFileError(f"{old} is a completed session; there is nothing to resume")
    config = config_of(d)
    mapping = _mapping(d)
    history = completed_history(d)
    n_done = len(history)
    session = build_session(config, new, estimator=estimator, listeners=listeners,
                            extra_attrs={"resumed_from": str(Path(old).resolve())}, **runner_options)
    w = session.writer
    stream = _kept_stream(d, n_done)
    if stream is not None:
        w.append("stream", **stream)
    for group in COPIED_GROUPS:
        table = d.tables.get(group)
        if table:
            if group == "decisions":
                table = {k: v[: d.rows("trials")] for k, v in table.items()}
            w.append(group, **table)
    for name, value in d.fixed.items():
        w.write_fixed(name, value)
    t_last = float(stream["t"][-1]) if stream is not None else 0.0
    w.append("events", t=[t_last], kind=["resumed"],
             message=[f"resumed from {Path(old).name} after {n_done} completed trials"])
    w.flush()

    if isinstance(session.source, SimulatedParticipant):
        _restore_participant(session.source, d, stream, int(config["session.seed"]), n_done, t_last)
    session.runner.mapping = mapping
    session.runner.continue_from(history, estimator_state=d)
    return session
