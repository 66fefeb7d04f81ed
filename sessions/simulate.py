"""Assembling a session from its configuration: glove source, curriculum, file, runner.

``build_session`` wires any glove (``glove.source``: the simulated participant, a DK1, or a
replay); ``build_simulated`` insists on the simulated participant, whose true state the
headless tools read; ``run_without_file`` runs one for studies and benchmarks.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from core.curriculum import Curriculum
from core.errors import ConfigError
from hardware.source import GloveSource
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


def make_glove(config: SessionConfig) -> GloveSource:
    """The configured glove source (nothing is opened yet; the runner starts it).

    ``simulated``: the participant of preset ``session.model`` forming the configured
    postures; ``dk1``: the serial driver with the ``[glove.dk1]`` table; ``replay``: a
    recording with the ``[glove.replay]`` table (``path`` at least).
    """
    kind = config["glove.source"]
    glove = config.data.get("glove", {})
    if kind == "simulated":
        from hardware.simulated import SimulatedParticipant

        preset = load_preset(config["session.model"])
        postures = load_postures()
        missing = [p for p in config["calibration.postures"] if p not in postures]
        if missing:
            raise ConfigError(f"config: 'calibration.postures' names {', '.join(missing)}, not in the "
                              f"posture library (known: {', '.join(postures)})")
        return SimulatedParticipant(preset, postures, seed=int(config["session.seed"]),
                                    realtime=bool(config["glove.realtime"]))
    if kind == "dk1":
        from hardware.dk1.driver import DK1Source

        return DK1Source.from_config(glove.get("dk1", {}), "glove.dk1")
    from hardware.replay import ReplaySource

    return ReplaySource.from_config(glove.get("replay", {}), "glove.replay",
                                    realtime=bool(config["glove.realtime"]))


@dataclass
class Session:
    """A runner wired to its glove and file. ``participant`` is the glove of a simulated
    session (it exposes the truth)."""

    runner: SessionRunner
    source: GloveSource
    writer: SessionWriter | None

    @property
    def participant(self):
        return self.source


def build_session(config: SessionConfig, out: str | Path | None, estimator=None,
                  listeners=(), extra_attrs: dict | None = None, **runner_options) -> Session:
    """Build everything for one session (nothing runs yet).

    Raises ConfigError / PluginError for a bad model, curriculum, glove or settings before any
    file is created, so a user mistake leaves nothing half-written behind. ``runner_options``
    go to :class:`SessionRunner` (e.g. ``pause_at_breaks``).
    """
    curriculum = make_curriculum(config)
    source = make_glove(config)
    writer = None
    if out is not None:
        attrs = {
            "software_version": software_version(),
            "participant": config["session.participant"],
            "curriculum": config["session.curriculum"],
            "glove": source.describe(),
            "seed": int(config["session.seed"]),
            "model": config["session.model"] if config["glove.source"] == "simulated" else "",
            "config_toml": config.to_toml(),
            **(extra_attrs or {}),
        }
        extra = getattr(estimator, "reserved_datasets", lambda n: {})(source.n_joints)
        writer = SessionWriter(out, attrs, source.n_joints, extra_fixed=extra)
    runner = SessionRunner(config, source, curriculum, writer=writer, estimator=estimator,
                           listeners=listeners, **runner_options)
    return Session(runner, source, writer)


def build_simulated(config: SessionConfig, out: str | Path | None, estimator=None,
                    listeners=(), extra_attrs: dict | None = None, **runner_options) -> Session:
    """:func:`build_session` for the simulated participant (``glove.source = "simulated"``)."""
    if config["glove.source"] != "simulated":
        raise ConfigError("config: 'glove.source' must be \"simulated\" for a simulated session")
    return build_session(config, out, estimator, listeners, extra_attrs, **runner_options)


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
