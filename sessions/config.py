"""Session configuration: TOML with defaults from resources/default_config.toml, validated on
load so that every mistake names its key and the value expected."""
from __future__ import annotations

import copy
import dataclasses
import re
import tomllib
import typing
from dataclasses import dataclass
from importlib import resources as importlib_resources
from pathlib import Path

import tomli_w

from core.errors import ConfigError
from core.filter.coadapt import PARAM_NAMES, CoadaptSettings
from core.filter.particle import PRIORS, FilterSettings
from core.settings import REQUIRED, Setting, SettingError, check_value, from_hint, validate_table

DEFAULTS_NAME = "default_config.toml"


def _read_defaults() -> dict:
    text = importlib_resources.files("resources").joinpath(DEFAULTS_NAME).read_text("utf-8")
    return tomllib.loads(text)


#: Every numeric setting's finite range: key -> (int or float, low, high, low excluded).
#: Documented beside each key in resources/default_config.toml (a test keeps the two equal).
BOUNDS = {
    "session.seed": (int, 0, 2**32 - 1, False),
    "protocol.blocks": (int, 1, 100, False),
    "protocol.trials_per_block": (int, 1, 1000, False),
    "protocol.familiarization_s": (float, 0.0, 600.0, False),
    "protocol.block_break_s": (float, 0.0, 3600.0, False),
    "protocol.max_trial_s": (float, 0.0, 120.0, True),
    "protocol.decision_deadline_s": (float, 0.0, 3600.0, False),
    "calibration.hold_s": (float, 0.0, 60.0, True),
    "calibration.settle_s": (float, 0.0, 60.0, False),
    "calibration.min_samples": (int, 2, 100000, False),
    "calibration.hold_tol_rad": (float, 0.0, 3.2, True),
    "glove.read_timeout_s": (float, 0.0, 60.0, True),
    "estimator.particles": (int, 2, 100000, False),
    "estimator.sigma_rad": (float, 0.0, 1.0, True),
    "estimator.prior_scale_max": (float, 0.0, 10.0, True),
    "estimator.prior_std": (float, 0.0, 10.0, False),
    "estimator.trial_drift": (float, 0.0, 1.0, False),
    "estimator.resample_below": (float, 0.0, 1.0, False),
    "estimator.roughening": (float, 0.0, 10.0, False),
    "estimator.roughening_floor": (float, 0.0, 1.0, False),
    "estimator.reseed_std": (float, 0.0, 10.0, False),
    "estimator.max_gap_steps": (int, 1, 10000, False),
    "estimator.coadapt_discount": (float, 1.0 / 3.0, 1.0, True),
    "estimator.coadapt_spread_floor": (float, 0.0, 1.0, False),
    "estimator.coadapt_gauge_floor": (float, 0.0, 1.0, False),
    "estimator.outlier_prob": (float, 0.0, 0.5, False),
    "estimator.outlier_rad": (float, 0.0, 10.0, True),
    "estimator.coadapt_start_trials": (int, 0, 100, False),
    "estimator.coadapt_start_moves": (int, 1, 100, False),
    "estimator.coadapt_trial_drift": (float, 0.0, 1.0, False),
    "estimator.coadapt_island_size": (int, 0, 100000, False),
    "estimator.coadapt_lost_island_nats": (float, 0.0, 1e6, False),
    "estimator.coadapt_lost_island_trials": (int, 1, 1000, False),
}


def bounded(key: str, default=REQUIRED) -> Setting:
    """The :class:`core.settings.Setting` of the numeric setting ``key`` of :data:`BOUNDS`."""
    kind, lo, hi, open_lo = BOUNDS[key]
    return Setting("int" if kind is int else "number", default, lo=lo, hi=hi, open_lo=open_lo)


def range_text(key: str) -> str:
    """The range of a numeric setting as written in the docs: ``[1, 100]`` or ``(0, 120]``."""
    return bounded(key).range_text()


#: A pseudonym: letters, digits, - and _, at least one digit (e.g. P007), at most 32 characters.
PSEUDONYM = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


def pseudonym_problem(text: str) -> str | None:
    """Why ``text`` is not acceptable as a participant pseudonym, or None.

    A pseudonym is a code of letters, digits, ``-`` and ``_`` with at least one digit (for
    example P007); a word without digits, or anything with a space, is taken for a real name,
    which must never be stored in a session file. The GUI, the command line, configuration
    files and resume all apply this rule.
    """
    text = text.strip()
    if not text:
        return "Enter the participant's pseudonym (a code such as P007)."
    if " " in text or not any(c.isdigit() for c in text):
        return (f"'{text}' looks like a real name. Enter a pseudonym with a number, such as P007; "
                "a participant's name must never be stored in a session file.")
    if not PSEUDONYM.match(text):
        return (f"'{text}' is not a valid pseudonym: use at most 32 letters, digits, - or _ "
                "(for example P007).")
    return None


def _pseudonym_rule(value) -> str | None:
    problem = pseudonym_problem(value)
    return f"is not a pseudonym: {problem}" if problem else None


#: The co-adapted filter's default prior population: the six published fits of Kamboj et al. 2024.
POPULATION = tuple(f"kamboj2024-s0{i}" for i in range(1, 7))
#: ``[estimator]`` keys of the co-adaptation (``coadapt = true``) -> CoadaptSettings field.
COADAPT_FIELDS = {"coadapt_params": "learn", "coadapt_discount": "discount",
                  "coadapt_spread_floor": "spread_floor", "coadapt_gauge_floor": "gauge_floor",
                  "outlier_prob": "outlier_prob", "outlier_rad": "outlier_rad",
                  "coadapt_start_trials": "start_trials", "coadapt_start_moves": "start_moves",
                  "coadapt_trial_drift": "trial_drift", "coadapt_island_size": "island_size",
                  "coadapt_kp_gauge": "kp_gauge", "coadapt_lost_island_nats": "lost_island_nats",
                  "coadapt_lost_island_trials": "lost_island_trials"}


def _estimator_schema() -> tuple[dict, dict]:
    """The ``[estimator]`` table's settings and its key -> FilterSettings field names: one key
    per field of :class:`core.filter.FilterSettings` (``particles`` for ``n_particles``),
    defaulted by the field, ranged by :data:`BOUNDS` where a number, typed by the field's
    annotation otherwise; plus ``enabled`` and ``model``."""
    schema = {"enabled": Setting("bool", True), "model": Setting("str", "session", nonempty=True)}
    names = {}
    hints = typing.get_type_hints(FilterSettings)
    for f in dataclasses.fields(FilterSettings):
        key = "particles" if f.name == "n_particles" else f.name
        if f"estimator.{key}" in BOUNDS:
            schema[key] = bounded(f"estimator.{key}", f.default)
        elif f.name == "prior":
            schema[key] = Setting("choice", f.default, choices=PRIORS)
        else:
            schema[key] = from_hint(hints[f.name], f.default)
            if schema[key] is None:
                raise TypeError(f"FilterSettings.{f.name}: give it a range in BOUNDS or a plain type")
        names[key] = f.name
    defaults = CoadaptSettings()
    schema["coadapt"] = Setting("bool", False)
    schema["coadapt_population"] = Setting("names", list(POPULATION), count=2)
    schema["coadapt_params"] = Setting("names", list(defaults.learn), count=1, rule=_learnable)
    for key, attr in COADAPT_FIELDS.items():
        default = getattr(defaults, attr)
        if isinstance(default, bool):
            schema[key] = Setting("bool", default)
        elif key != "coadapt_params":
            schema[key] = bounded(f"estimator.{key}", default)
    return schema, names


def _learnable(names) -> str | None:
    unknown = [n for n in names if n not in PARAM_NAMES]
    return f"names {unknown[0]!r}, not one of {', '.join(PARAM_NAMES)}" if unknown else None


#: The ``[estimator]`` table (read by :func:`sessions.estimation.settings_from_table`) and the
#: FilterSettings field each of its filter keys sets.
ESTIMATOR, ESTIMATOR_FIELDS = _estimator_schema()

#: Every fixed key of the session configuration (dotted) -> its setting.
SCHEMA = {
    "session.participant": Setting("str", rule=_pseudonym_rule),
    "session.curriculum": Setting("str", nonempty=True),
    "session.model": Setting("str", nonempty=True),
    "calibration.postures": Setting("names", count=5),
    "glove.source": Setting("str", nonempty=True, rule=lambda v: _glove_rule(v)),
    "glove.realtime": Setting("bool"),
    "curriculum.settings": Setting("table"),
    **{key: bounded(key) for key in BOUNDS if not key.startswith("estimator.")},
    "lsl.enabled": Setting("bool"),
    "lsl.scope": Setting("choice", choices=("machine", "network")),
}
#: Tables whose keys are not fixed here: their owner validates them with its own schema
#: (:data:`ESTIMATOR` here, a plugin's settings) and ``presets`` (model preset texts a session
#: file stored); every registered glove source's ``glove.<name>`` table too, checked against
#: that source's declared settings (:func:`open_tables`).
OPEN_TABLES = ("curriculum.settings", "estimator", "presets")


def _gloves() -> dict:
    from sessions import gloves  # the glove registry (entry points), validated by its sources

    return gloves.available()


def _glove_rule(name: str) -> str | None:
    """Why ``glove.source`` = ``name`` is wrong (no registered glove source has that name)."""
    known = sorted(_gloves())
    return None if name in known else f"must be one of {', '.join(known)}, got {name!r}"


def open_tables() -> tuple[str, ...]:
    return (*OPEN_TABLES, *(f"glove.{name}" for name in _gloves()))


def flatten(d, prefix="", tables=None):
    """Yield (dotted key, value) pairs of a nested mapping; open tables (``tables``, by
    default :func:`open_tables`, looked up once) stay whole."""
    tables = open_tables() if tables is None else tables
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in tables:
            yield from flatten(v, key + ".", tables)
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

    def stored_preset(self, name: str) -> str | None:
        """The TOML text of preset ``name`` as a session file stored it (``[presets]``, set by
        :func:`sessions.simulate.build_session`), or None: then it is looked up by name."""
        text = self.data.get("presets", {}).get(name)
        return text if isinstance(text, str) else None

    def to_toml(self) -> str:
        """The resolved configuration as TOML text (stored in the session file)."""
        return tomli_w.dumps(self.data)


#: Keys that no longer exist -> what replaced them. A configuration file naming one is an error
#: that says so; a session file's stored configuration (``stored=True``, resume) drops them.
RETIRED = {"estimator.outlier_dof": "replaced on 2026-12-24 by estimator.outlier_prob and "
                                    "estimator.outlier_rad (the likelihood is now a Gaussian with an "
                                    "outlier component, docs/estimation.md)"}


def _without_retired(overrides: dict, source: str, stored: bool) -> dict:
    """``overrides`` without the :data:`RETIRED` keys (dotted, or in their table), which are
    an error unless ``stored``."""
    out = dict(overrides)
    for key, why in RETIRED.items():
        table, _, leaf = key.rpartition(".")
        nested = out.get(table)
        if key not in out and not (isinstance(nested, dict) and leaf in nested):
            continue
        if not stored:
            raise SettingError(f"{source}: '{key}' was {why}; remove it", key)
        out.pop(key, None)
        if isinstance(nested, dict):
            out[table] = {k: v for k, v in nested.items() if k != leaf}
    return out


def resolve(overrides: dict | None = None, source: str = "config", stored: bool = False) -> SessionConfig:
    """Defaults overlaid with ``overrides`` (nested or dotted keys), then validated.
    ``stored``: the overrides are a session file's resolved configuration, whose
    :data:`RETIRED` keys are dropped instead of refused."""
    data = _read_defaults()
    tables = open_tables()
    for key, value in flatten(_without_retired(overrides or {}, source, stored), tables=tables):
        if key not in SCHEMA and not any(key.startswith(t + ".") or key == t for t in tables):
            raise SettingError(f"{source}: unknown key '{key}' (known: {', '.join(SCHEMA)})", key)
        _set(data, key, copy.deepcopy(value))
    config = SessionConfig(data)
    for key, setting in SCHEMA.items():
        try:
            value = config[key]
        except (KeyError, TypeError):
            raise SettingError(f"{source}: missing key '{key}'", key) from None
        check_value(key, value, setting, source)
    validate_table(data.get("estimator", {}), ESTIMATOR, "estimator.", source, defaults=False)
    return config


def read_text_file(path: str | Path, what: str) -> str:
    """The text of a UTF-8 file, or one ConfigError line saying why it cannot be read (missing,
    a folder, binary, another encoding or a byte-order mark). ``what``: "config file", ..."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} {path} is a folder, not a file") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path} cannot be read: {exc.strerror}") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError(f"{what} {path} is UTF-16 text; save it as UTF-8 (without BOM)")
    if raw.startswith(b"\xef\xbb\xbf"):
        raise ConfigError(f"{what} {path} starts with a byte-order mark (BOM); save it as UTF-8 "
                          "without BOM")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path} is not UTF-8 text (byte {exc.start} cannot be decoded); "
                          "save it as UTF-8") from None
    if "\0" in text:
        raise ConfigError(f"{what} {path} is a binary file, not TOML text")
    return text


def read_toml(path: str | Path) -> dict:
    """The nested mapping of a session TOML file as written (no defaults, not validated);
    ConfigError when it is missing, unreadable, not UTF-8 text (:func:`read_text_file`) or not
    TOML."""
    path = Path(path)
    text = read_text_file(path, "config file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None


def load(path: str | Path, overrides: dict | None = None) -> SessionConfig:
    """Read a session TOML file, overlay ``overrides``, validate."""
    data = read_toml(path)
    for key, value in flatten(overrides or {}):
        _set(data, key, value)
    return resolve(data, source=str(path))
