"""Assembling and running a headless session with the simulated participant."""
from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from core.curriculum import Curriculum
from core.errors import ConfigError
from hardware.simulated import SimulatedParticipant
from plugins import registry
from sessions.config import SessionConfig
from sessions.resources import load_postures, load_preset
from sessions.runner import SessionRunner
from sessions.session_file import SessionWriter


def software_version() -> str:
    try:
        return version("curriculum-console")
    except PackageNotFoundError:
        return "0+unknown"


def make_curriculum(config: SessionConfig) -> Curriculum:
    """Load the configured plugin and build it with its settings table."""
    cls = registry.load(config["session.curriculum"])
    return cls(config["curriculum.settings"])


@dataclass
class SimulatedSession:
    """A runner wired to a simulated participant; ``participant`` exposes the truth."""

    runner: SessionRunner
    participant: SimulatedParticipant
    writer: SessionWriter | None


def build_simulated(config: SessionConfig, out: str | Path | None, estimator=None,
                    listeners=(), extra_attrs: dict | None = None) -> SimulatedSession:
    """Build everything for one simulated session (nothing runs yet).

    Raises ConfigError / PluginError for a bad model, curriculum or settings before any file
    is created, so a user mistake leaves nothing half-written behind.
    """
    if config["glove.source"] != "simulated":
        raise ConfigError("config: 'glove.source' must be \"simulated\" for a simulated session")
    preset = load_preset(config["session.model"])
    curriculum = make_curriculum(config)
    postures = load_postures()
    missing = [p for p in config["calibration.postures"] if p not in postures]
    if missing:
        raise ConfigError(f"config: 'calibration.postures' names {', '.join(missing)}, not in the "
                          f"posture library (known: {', '.join(postures)})")
    participant = SimulatedParticipant(preset, postures, seed=int(config["session.seed"]),
                                       realtime=bool(config["glove.realtime"]))
    writer = None
    if out is not None:
        attrs = {
            "software_version": software_version(),
            "participant": config["session.participant"],
            "curriculum": config["session.curriculum"],
            "glove": participant.describe(),
            "seed": int(config["session.seed"]),
            "model": preset.name,
            "config_toml": config.to_toml(),
            **(extra_attrs or {}),
        }
        extra = getattr(estimator, "reserved_datasets", lambda n: {})(participant.n_joints)
        writer = SessionWriter(out, attrs, participant.n_joints, extra_fixed=extra)
    runner = SessionRunner(config, participant, curriculum, writer=writer, estimator=estimator,
                           listeners=listeners)
    return SimulatedSession(runner, participant, writer)


def run_without_file(config: SessionConfig, estimator=None) -> dict:
    """Run a simulated session without writing a file; per-trial arrays of the true FME,
    duration (s), SoT and RE, for studies and benchmarks."""
    rows = {"fme": [], "duration": [], "sot": [], "re": []}
    holder = {}

    def on_trial(kind, payload):
        if kind == "trial":
            summary, _ = payload
            rows["fme"].append(holder["participant"].truth()[1])
            rows["duration"].append(summary.duration)
            rows["sot"].append(summary.sot)
            rows["re"].append(summary.re)

    session = build_simulated(config, None, estimator=estimator, listeners=(on_trial,))
    holder["participant"] = session.participant
    session.runner.run()
    return {k: np.array(v) for k, v in rows.items()}
