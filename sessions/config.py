"""Session configuration: TOML with defaults from resources/default_config.toml, validated on
load so that every mistake names its key and the value expected."""
from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from importlib import resources as importlib_resources
from pathlib import Path

import tomli_w

from core.errors import ConfigError

DEFAULTS_NAME = "default_config.toml"


def _read_defaults() -> dict:
    text = importlib_resources.files("resources").joinpath(DEFAULTS_NAME).read_text("utf-8")
    return tomllib.loads(text)


def _int(min_value):
    def check(key, v):
        if not isinstance(v, int) or isinstance(v, bool) or v < min_value:
            raise ConfigError(f"config: '{key}' must be an integer >= {min_value}, got {v!r}")
    return check


def _number(min_value, strict=False):
    def check(key, v):
        ok = isinstance(v, (int, float)) and not isinstance(v, bool)
        if not ok or v < min_value or (strict and v == min_value) or v != v:
            op = ">" if strict else ">="
            raise ConfigError(f"config: '{key}' must be a number {op} {min_value}, got {v!r}")
    return check


def _string(choices=None):
    def check(key, v):
        if not isinstance(v, str) or not v:
            raise ConfigError(f"config: '{key}' must be a non-empty string, got {v!r}")
        if choices and v not in choices:
            raise ConfigError(f"config: '{key}' must be one of {', '.join(choices)}, got {v!r}")
    return check


def _bool(key, v):
    if not isinstance(v, bool):
        raise ConfigError(f"config: '{key}' must be true or false, got {v!r}")


def _names(key, v):
    if not isinstance(v, list) or len(v) < 5 or not all(isinstance(s, str) and s for s in v):
        raise ConfigError(f"config: '{key}' must list at least 5 posture names, got {v!r}")
    if len(set(v)) != len(v):
        raise ConfigError(f"config: '{key}' names a posture twice")


def _table(key, v):
    if not isinstance(v, dict):
        raise ConfigError(f"config: '{key}' must be a table")


SCHEMA = {
    "session.participant": _string(),
    "session.seed": _int(0),
    "session.curriculum": _string(),
    "session.model": _string(),
    "protocol.blocks": _int(1),
    "protocol.trials_per_block": _int(1),
    "protocol.familiarization_s": _number(0.0),
    "protocol.block_break_s": _number(0.0),
    "protocol.max_trial_s": _number(0.0, strict=True),
    "protocol.decision_deadline_s": _number(0.0),
    "calibration.postures": _names,
    "calibration.hold_s": _number(0.0, strict=True),
    "calibration.settle_s": _number(0.0),
    "calibration.min_samples": _int(2),
    "calibration.hold_tol_rad": _number(0.0, strict=True),
    "glove.source": _string(("simulated", "dk1", "replay")),
    "glove.realtime": _bool,
    "glove.read_timeout_s": _number(0.0, strict=True),
    "curriculum.settings": _table,
}
#: Tables whose content is free-form (validated by their owner, e.g. the plugin).
OPEN_TABLES = ("curriculum.settings", "estimator", "glove.dk1", "glove.replay")


def flatten(d, prefix=""):
    """Yield (dotted key, value) pairs of a nested mapping; open tables stay whole."""
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not any(key == t for t in OPEN_TABLES):
            yield from flatten(v, key + ".")
        else:
            yield key, v


def _set(d, dotted, value):
    *path, last = dotted.split(".")
    for p in path:
        d = d.setdefault(p, {})
    d[last] = value


@dataclass(frozen=True)
class SessionConfig:
    """A validated, resolved configuration; ``data`` is the nested mapping, ``toml`` its text."""

    data: dict

    def __getitem__(self, dotted: str):
        d = self.data
        for part in dotted.split("."):
            d = d[part]
        return d

    def to_toml(self) -> str:
        """The resolved configuration as TOML text (stored in the session file)."""
        return tomli_w.dumps(self.data)


def resolve(overrides: dict | None = None, source: str = "config") -> SessionConfig:
    """Defaults overlaid with ``overrides`` (nested or dotted keys), then validated."""
    data = _read_defaults()
    for key, value in flatten(overrides or {}):
        if key not in SCHEMA and not any(key.startswith(t + ".") or key == t for t in OPEN_TABLES):
            raise ConfigError(f"{source}: unknown key '{key}' (known: {', '.join(SCHEMA)})")
        _set(data, key, copy.deepcopy(value))
    for key, check in SCHEMA.items():
        try:
            value = SessionConfig(data)[key]
        except KeyError:
            raise ConfigError(f"{source}: missing key '{key}'") from None
        try:
            check(key, value)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("config:", f"{source}:", 1)) from None
    return SessionConfig(data)


def load(path: str | Path, overrides: dict | None = None) -> SessionConfig:
    """Read a session TOML file, overlay ``overrides``, validate."""
    path = Path(path)
    try:
        text = path.read_text("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"config file {path} cannot be read: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None
    for key, value in flatten(overrides or {}):
        _set(data, key, value)
    return resolve(data, source=str(path))
