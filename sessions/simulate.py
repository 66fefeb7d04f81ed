"""Assembling a session from its configuration: glove source, curriculum, file, runner.

``build_session`` wires any registered glove (``glove.source``: the simulated participant, a
DK1, a replay, an LSL stream, the vendor's library; :mod:`sessions.gloves`); ``build_simulated`` insists on the simulated participant, whose true state the
headless tools read; ``run_without_file`` runs one for studies and benchmarks.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from core.curriculum import Curriculum
from core.errors import ConfigError, ConsoleError, PluginError
from hardware.source import GloveSource
from plugins import registry
from sessions.config import POPULATION, SessionConfig
from sessions.gloves import make_glove
from sessions.resources import preset_text
from sessions.events import DecisionMade, PhaseChanged, TrialFinished
from sessions.runner import SessionRunner
from sessions.session_file import SessionWriter, check_free_space, row_bytes

log = logging.getLogger(__name__)

TYPICAL_TRIAL_S = 6.0  #: trial length assumed when estimating a file's size (early trials' mean)


def estimated_bytes(config: SessionConfig, n_joints: int, rate_hz: float = 100.0) -> int:
    """About how large a session's file grows (bytes): its glove samples at ``rate_hz``
    through calibration, familiarization, breaks and trials of TYPICAL_TRIAL_S, plus the
    trial rows."""
    trials = int(config["protocol.blocks"]) * int(config["protocol.trials_per_block"])
    seconds = (len(config["calibration.postures"]) * (config["calibration.settle_s"] + config["calibration.hold_s"])
               + config["protocol.familiarization_s"]
               + (int(config["protocol.blocks"]) - 1) * config["protocol.block_break_s"]
               + trials * min(TYPICAL_TRIAL_S, config["protocol.max_trial_s"]))
    per_trial = sum(row_bytes(n_joints, g) for g in ("trials", "estimates", "decisions", "truth"))
    return int(seconds * rate_hz * row_bytes(n_joints, "stream") + trials * per_trial)


def software_version() -> str:
    try:
        return version("curriculum-console")
    except PackageNotFoundError:
        return "0+unknown"


def make_curriculum(config: SessionConfig) -> Curriculum:
    """Load the configured plugin and build it with its settings table. Whatever its
    constructor raises becomes one PluginError naming the plugin (the traceback goes to the
    log): a third-party plugin's bug must not reach the experimenter as a traceback."""
    name = config["session.curriculum"]
    cls = registry.load(name)
    try:
        return cls(config["curriculum.settings"])
    except ConsoleError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of foreign code, reported as one line
        log.error("curriculum %r raised in its constructor", name, exc_info=True)
        raise PluginError(f"curriculum '{name}' could not be built with its settings "
                          f"({type(exc).__name__}: {exc}); check [curriculum.settings] or the "
                          "plugin package") from exc


def with_presets(config: SessionConfig) -> SessionConfig:
    """``config`` with a ``[presets]`` table holding the TOML text of every model preset the
    session uses (the participant's, the estimator's), so that the session file's config_toml
    is complete: a resume uses these texts, wherever it runs and whatever became of the files."""
    names = []
    if config["glove.source"] == "simulated":
        names.append(config["session.model"])
    table = config.data.get("estimator", {})
    if table.get("enabled", True):
        model = table.get("model", "session")
        names.append(config["session.model"] if model == "session" else model)
        if table.get("coadapt", False):  # the presets whose spread is the parameter prior
            names.extend(table.get("coadapt_population", POPULATION))
    presets = {name: config.stored_preset(name) or preset_text(name)[0] for name in dict.fromkeys(names)}
    return SessionConfig({**config.data, "presets": presets})


@dataclass
class Session:
    """A runner wired to its glove and file (a simulated session's ``source`` exposes the
    participant's true state, ``truth()``)."""

    runner: SessionRunner
    source: GloveSource
    writer: SessionWriter | None


def build_session(config: SessionConfig, out: str | Path | None, estimator=None,
                  subscribers=(), extra_attrs: dict | None = None, source: GloveSource | None = None,
                  **runner_options) -> Session:
    """Build everything for one session (nothing runs yet).

    Raises ConfigError / PluginError for a bad model, curriculum, glove or settings before any
    file is created, so a user mistake leaves nothing half-written behind. ``source`` replaces
    the configured glove (e.g. a simulated participant restored for a resume);
    ``subscribers`` are (event type, callback) pairs (:meth:`SessionRunner.subscribe`);
    ``runner_options`` go to :class:`SessionRunner` (e.g. ``pause_at_breaks``, ``mapping``,
    ``resume``).
    """
    curriculum = make_curriculum(config)
    source = make_glove(config) if source is None else source
    publisher = None
    if config["lsl.enabled"]:  # before the file: a missing extra leaves nothing behind
        from sessions.lsl_publisher import from_config

        publisher = from_config(config, source.n_joints)
    writer = None
    if out is not None:
        config = with_presets(config)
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
        extra = estimator.reserved_datasets(source.n_joints) if estimator is not None else {}
        columns = estimator.reserved_columns() if estimator is not None else {}
        check_free_space(out, estimated_bytes(config, source.n_joints, source.rate_hz))
        writer = SessionWriter(out, attrs, source.n_joints, extra_fixed=extra, extra_appendable=columns)
    glove = source
    if publisher is not None:  # the runner reads the glove through it and tells it its news
        glove = publisher.wrap(source)
        subscribers = (*subscribers, *publisher.subscriptions())
    runner = SessionRunner(config, glove, curriculum, writer=writer, estimator=estimator,
                           subscribers=subscribers, **runner_options)
    return Session(runner, source, writer)


def build_simulated(config: SessionConfig, out: str | Path | None, estimator=None,
                    subscribers=(), extra_attrs: dict | None = None, **options) -> Session:
    """:func:`build_session` for the simulated participant (``glove.source = "simulated"``)."""
    if config["glove.source"] != "simulated":
        raise ConfigError("config: 'glove.source' must be \"simulated\" for a simulated session")
    return build_session(config, out, estimator, subscribers, extra_attrs, **options)


def run_without_file(config: SessionConfig, estimator=None) -> dict:
    """Run a simulated session without writing a file; per-trial arrays of the true FME,
    duration (s), SoT, RE and ``fallback`` (1 where the curriculum's fallback chose), for
    studies and benchmarks, and ``fme0``: the true FME when training starts (after
    familiarization)."""
    rows = {"fme": [], "duration": [], "sot": [], "re": [], "fallback": []}
    holder = {}

    def on_phase(event):
        if event.phase == "training" and "fme0" not in rows:
            rows["fme0"] = holder["participant"].truth()[1]

    def on_trial(event):
        rows["fme"].append(event.true_fme)
        rows["duration"].append(event.summary.duration)
        rows["sot"].append(event.summary.sot)
        rows["re"].append(event.summary.re)

    def on_decision(event):
        rows["fallback"].append(int(event.decision.fallback))

    session = build_simulated(config, None, estimator=estimator,
                              subscribers=((PhaseChanged, on_phase), (TrialFinished, on_trial),
                                           (DecisionMade, on_decision)))
    holder["participant"] = session.source
    session.runner.run()
    return {k: np.array(v) for k, v in rows.items()}
