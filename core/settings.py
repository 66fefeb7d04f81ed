"""The one settings schema: a table of :class:`Setting` declarations checks every settings
table of the console (the session TOML, the estimator table, model presets, curriculum plugin
settings, glove settings) and words every mistake in one form that names the full key:

``SOURCE: 'dotted.key' must be an integer in [1, 100], got 0``,
``SOURCE: unknown key 'dotted.key' (known: ...)`` and ``SOURCE: missing key 'dotted.key'``,

where SOURCE says where the table came from (a file path, ``config`` or ``preset``). The key
travels in :attr:`SettingError.key`, so no caller ever parses a message to find it.

Why our own (this module) and not pydantic, msgspec or cattrs: every table here is a flat
mapping of scalars with ranges, choices and short lists, read from TOML (whose types are
already exact), and the messages must be one sentence an experimenter can act on, in this
form, with documented ranges such as ``(0, 120]`` (docs/configuration.md). Those libraries' strength, nested models
and coercion, is not needed here, and their own messages would have to be translated back
into this form error type by error type. This module needs no dependency, so ``core`` (and a
plugin, which may import only ``core``) can use it.
"""
from __future__ import annotations

import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from core.errors import ConfigError

REQUIRED = object()  #: default of a setting that must be given
KINDS = ("int", "number", "bool", "str", "choice", "names", "numbers", "table", "any")


class SettingError(ConfigError):
    """A settings value is missing, unknown, of the wrong type or out of range. ``key``: the
    full dotted key it concerns (``""`` for a problem of a whole table)."""

    def __init__(self, message: str, key: str = ""):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class Setting:
    """One setting: its ``kind`` (one of :data:`KINDS`), ``default`` (:data:`REQUIRED` when it
    must be given), the range ``lo``..``hi`` of numbers (``open_lo``: ``lo`` itself excluded;
    ``hi`` None: no upper bound), ``choices`` of a "choice", ``count`` of a "numbers" list (a
    fixed-length list of finite numbers) or the least length of "names" (distinct non-empty
    strings), ``nonempty`` for strings, ``rule`` (value -> why it is wrong, or None) for what
    the kind cannot say ("any": the rule alone decides), and ``help`` (units, meaning) for the documentation and the GUI."""

    kind: str
    default: object = REQUIRED
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    choices: tuple = ()
    count: int = 0
    nonempty: bool = False
    rule: typing.Callable | None = field(default=None, compare=False)
    help: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown setting kind {self.kind!r} (one of {', '.join(KINDS)})")

    def range_text(self) -> str:
        """The range as the docs write it: ``[1, 100]``, ``(0, 120]`` or ``>= 0``."""
        if self.lo is None:
            return f"<= {self.hi:g}" if self.hi is not None else ""
        if self.hi is None:
            return f"{'>' if self.open_lo else '>='} {self.lo:g}"
        if self.kind == "int":
            return f"[{self.lo}, {self.hi}]"
        return f"{'(' if self.open_lo else '['}{self.lo:g}, {self.hi:g}]"

    def describe(self) -> str:
        """What a value must be: "an integer in [1, 100]", "true or false", ..."""
        if self.kind in ("int", "number"):
            what = "an integer" if self.kind == "int" else "a finite number"
            bound = self.range_text()
            if not bound:
                return what
            return f"{what} in {bound}" if bound[0] in "[(" else f"{what} {bound}"
        return {"bool": "true or false",
                "str": "a non-empty string" if self.nonempty else "a string",
                "choice": "one of " + ", ".join(map(str, self.choices)),
                "names": f"a list of at least {self.count} distinct names",
                "numbers": f"a list of {self.count} numbers",
                "table": "a table", "any": "a value"}[self.kind]

    def problem(self, value) -> str | None:
        """Why ``value`` does not fit (the words after the key), or None."""
        fits = _fits(self, value)
        if not fits:
            return f"must be {self.describe()}, got {value!r}"
        if self.kind == "names" and len(set(value)) != len(value):
            return "names an entry twice"
        return self.rule(value) if self.rule is not None else None

    def convert(self, value):
        """The checked value as the program uses it (a float for a "number")."""
        if self.kind == "number":
            return float(value)
        if self.kind == "numbers":
            return tuple(float(v) for v in value)
        return value


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _fits(s: Setting, value) -> bool:
    if s.kind in ("int", "number"):
        if s.kind == "int" and not (isinstance(value, int) and not isinstance(value, bool)):
            return False
        if not _is_number(value):
            return False
        above = s.lo is None or (value > s.lo if s.open_lo else value >= s.lo)
        return above and (s.hi is None or value <= s.hi)
    if s.kind == "bool":
        return isinstance(value, bool)
    if s.kind == "str":
        return isinstance(value, str) and (bool(value) or not s.nonempty)
    if s.kind == "choice":
        return isinstance(value, str) and value in s.choices
    if s.kind == "names":
        return (isinstance(value, list) and len(value) >= s.count
                and all(isinstance(v, str) and v for v in value))
    if s.kind == "numbers":
        return isinstance(value, (list, tuple)) and len(value) == s.count and all(map(_is_number, value))
    if s.kind == "table":
        return isinstance(value, dict)
    return True  # any: its rule decides


def setting_error(key: str, problem: str, source: str = "config") -> SettingError:
    """The one form of a settings mistake: ``SOURCE: 'key' PROBLEM``."""
    return SettingError(f"{source}: '{key}' {problem}", key)


def check_value(key: str, value, setting: Setting, source: str = "config"):
    """``value`` converted (:meth:`Setting.convert`), or SettingError naming ``key``."""
    problem = setting.problem(value)
    if problem:
        raise setting_error(key, problem, source)
    return setting.convert(value)


def validate_table(table, schema: dict[str, Setting], prefix: str = "", source: str = "config",
                   defaults: bool = True) -> dict:
    """Check the mapping ``table`` (keys relative to ``prefix``, e.g. "curriculum.settings.")
    against ``schema``: unknown keys, missing required ones and every value; returns the
    converted values, with the defaults of keys not given when ``defaults``."""
    where = prefix.rstrip(".")
    if not isinstance(table, dict):
        raise setting_error(where, f"must be a table, got {table!r}", source)
    unknown = sorted(set(table) - set(schema))
    if unknown:
        known = ", ".join(prefix + k for k in schema) or f"none: {where} takes no keys"
        raise SettingError(f"{source}: unknown key '{prefix}{unknown[0]}' (known: {known})",
                           prefix + unknown[0])
    out = {}
    for key, setting in schema.items():
        if key in table:
            out[key] = check_value(prefix + key, table[key], setting, source)
        elif setting.default is REQUIRED:
            raise SettingError(f"{source}: missing key '{prefix}{key}'", prefix + key)
        elif defaults:
            out[key] = setting.default
    return out


def from_hint(hint, default=REQUIRED) -> Setting | None:
    """The setting of a constructor argument annotated ``hint`` (str, Path, bool, int, float,
    tuple[float, ...], or an optional one of these), or None when a config file cannot give
    such a value (an object such as a frame parser)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [from_hint(h, default) for h in typing.get_args(hint) if h is not type(None)]
        same = all(o is not None and o == options[0] for o in options)
        return options[0] if options and same else None  # str | Path: a string
    if origin is tuple:
        args = typing.get_args(hint)
        return Setting("numbers", default, count=len(args)) if all(a is float for a in args) else None
    kinds = {bool: "bool", int: "int", float: "number", str: "str", Path: "str"}
    return Setting(kinds[hint], default) if hint in kinds else None
