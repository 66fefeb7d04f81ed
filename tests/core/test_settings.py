"""The one settings schema (core.settings): its checks and its one form of message."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from core.filter import FilterSettings
from core.settings import REQUIRED, Setting, SettingError, from_hint, validate_table

SCHEMA = {"blocks": Setting("int", 8, 1, 100), "max_s": Setting("number", 30.0, 0.0, 120.0, open_lo=True),
          "mode": Setting("choice", "auto", choices=("auto", "poll")), "live": Setting("bool", False),
          "port": Setting("str", REQUIRED), "backoff": Setting("numbers", (0.25, 4.0), count=2),
          "names": Setting("names", ["A", "B"], count=2)}


def test_a_good_table_is_converted_and_defaulted():
    got = validate_table({"port": "/dev/x", "max_s": 5, "backoff": [1, 2]}, SCHEMA, "glove.dk1.")
    assert got == {"blocks": 8, "max_s": 5.0, "mode": "auto", "live": False, "port": "/dev/x",
                   "backoff": (1.0, 2.0), "names": ["A", "B"]}
    assert isinstance(got["max_s"], float)
    assert validate_table({"port": "p"}, SCHEMA, defaults=False) == {"port": "p"}


@pytest.mark.parametrize("table, message, key", [
    ({"port": "p", "blocks": 0}, "run.toml: 'glove.dk1.blocks' must be an integer in [1, 100], got 0", "glove.dk1.blocks"),
    ({"port": "p", "blocks": True}, "run.toml: 'glove.dk1.blocks' must be an integer in [1, 100], got True", "glove.dk1.blocks"),
    ({"port": "p", "blocks": 2.0}, "run.toml: 'glove.dk1.blocks' must be an integer in [1, 100], got 2.0", "glove.dk1.blocks"),
    ({"port": "p", "max_s": 0.0}, "run.toml: 'glove.dk1.max_s' must be a finite number in (0, 120], got 0.0", "glove.dk1.max_s"),
    ({"port": "p", "max_s": float("inf")}, "run.toml: 'glove.dk1.max_s' must be a finite number in (0, 120], got inf", "glove.dk1.max_s"),
    ({"port": "p", "mode": "fast"}, "run.toml: 'glove.dk1.mode' must be one of auto, poll, got 'fast'", "glove.dk1.mode"),
    ({"port": "p", "live": 1}, "run.toml: 'glove.dk1.live' must be true or false, got 1", "glove.dk1.live"),
    ({"port": 5}, "run.toml: 'glove.dk1.port' must be a string, got 5", "glove.dk1.port"),
    ({"port": "p", "backoff": [1]}, "run.toml: 'glove.dk1.backoff' must be a list of 2 numbers, got [1]", "glove.dk1.backoff"),
    ({"port": "p", "names": ["A", "A"]}, "run.toml: 'glove.dk1.names' names an entry twice", "glove.dk1.names"),
    ({}, "run.toml: missing key 'glove.dk1.port'", "glove.dk1.port"),
    ({"port": "p", "speed": 2}, "run.toml: unknown key 'glove.dk1.speed' (known: glove.dk1.blocks, "
     "glove.dk1.max_s, glove.dk1.mode, glove.dk1.live, glove.dk1.port, glove.dk1.backoff, glove.dk1.names)",
     "glove.dk1.speed"),
])
def test_every_mistake_is_one_line_naming_the_key(table, message, key):
    with pytest.raises(SettingError) as info:
        validate_table(table, SCHEMA, "glove.dk1.", "run.toml")
    assert str(info.value) == message and info.value.key == key


def test_a_rule_says_what_the_kind_cannot():
    even = {"n": Setting("int", 2, rule=lambda v: None if v % 2 == 0 else "must be even")}
    with pytest.raises(SettingError, match=r"^config: 'x\.n' must be even$"):
        validate_table({"n": 3}, even, "x.")
    with pytest.raises(SettingError, match=r"unknown key 'x\.n' \(known: none: x takes no keys\)"):
        validate_table({"n": 3}, {}, "x.")


def test_constructor_annotations_become_settings():
    assert from_hint(float, 1.0) == Setting("number", 1.0)
    assert from_hint(str | None, None) == Setting("str", None)
    assert from_hint(str | Path | None, None) == Setting("str", None)
    assert from_hint(tuple[float, float]) == Setting("numbers", count=2)
    assert from_hint(int | str) is None and from_hint(object) is None


def test_the_estimator_table_has_one_key_per_filter_setting():
    from sessions.config import ESTIMATOR, ESTIMATOR_FIELDS

    assert set(ESTIMATOR_FIELDS.values()) == {f.name for f in dataclasses.fields(FilterSettings)}
    for key, name in ESTIMATOR_FIELDS.items():
        assert ESTIMATOR[key].default == getattr(FilterSettings(), name)
