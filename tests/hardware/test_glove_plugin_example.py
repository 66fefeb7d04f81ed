"""A new glove source is one file plus its entry point: this file defines one (a hand that
sways between two postures, 20 joints at a rate of its own, on a virtual clock) and registers
it in ``curriculum_console.gloves`` (here by patching the discovery, as an installed package's
pyproject.toml would). Nothing else is edited: the configuration accepts ``glove.source =
"sway"`` and its ``[glove.sway]`` table, validated from the source's own declaration, and a
session runs on it with trial limits in seconds of its clock."""
from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pytest

from core.errors import ConfigError
from hardware.source import GloveFrame, GloveSource
from sessions import gloves
from sessions.config import resolve
from sessions.resources import load_postures
from sessions.session_file import read_session
from sessions.simulate import build_session
from tests.sessions.test_glove_sessions import asl_mapping


class SwayGlove(GloveSource):
    """Joint angles moving between the postures A and B with period ``period_s``, at
    ``rate_hz`` frames per second of its own clock (as fast as they are read)."""

    name = "sway"
    label = "A swaying hand (test)"
    virtual_clock = True
    settings_help = {"rate_hz": "frames per second", "period_s": "seconds from A to B and back"}

    def __init__(self, rate_hz: float = 50.0, period_s: float = 1.0):
        if not rate_hz > 0:
            raise ConfigError(f"glove.sway.rate_hz: must be positive, got {rate_hz}")
        self.rate_hz = rate_hz
        self.period_s = period_s
        lib = load_postures()
        self.a, self.b = lib["A"], lib["B"]
        self.k = 0

    @classmethod
    def list_devices(cls) -> list[str]:
        return ["sway-0"]

    def read(self, timeout):
        t = self.k / self.rate_hz
        self.k += 1
        w = 0.5 - 0.5 * np.cos(2 * np.pi * t / self.period_s)
        return GloveFrame(t, (1 - w) * self.a + w * self.b)


@pytest.fixture
def sway_registered(monkeypatch):
    eps = {**gloves.available(), "sway": EntryPoint("sway", f"{__name__}:SwayGlove", gloves.GROUP)}
    monkeypatch.setattr(gloves, "available", lambda: eps)


def test_the_new_source_declares_its_settings_and_devices(sway_registered):
    cls = gloves.load("sway")
    assert cls is SwayGlove and cls.list_devices() == ["sway-0"]
    settings = {s.name: s for s in cls.settings()}
    assert list(settings) == ["rate_hz", "period_s"]
    assert settings["rate_hz"].default == 50.0 and settings["rate_hz"].help == "frames per second"
    assert settings["period_s"].describe_type() == "a finite number"


def test_its_table_is_validated_from_the_declaration(sway_registered):
    with pytest.raises(ConfigError, match="'glove.sway.period_s' must be a finite number, got 'long'") as e:
        gloves.make_glove(resolve({"glove.source": "sway", "glove": {"sway": {"period_s": "long"}}}))
    assert e.value.key == "glove.sway.period_s"
    with pytest.raises(ConfigError, match=r"unknown key 'glove.sway.speed' \(known: glove.sway.rate_hz, glove.sway.period_s\)"):
        gloves.make_glove(resolve({"glove.source": "sway", "glove": {"sway": {"speed": 2}}}))
    glove = gloves.make_glove(resolve({"glove.source": "sway", "glove": {"sway": {"rate_hz": 40}}}))
    assert isinstance(glove, SwayGlove) and glove.rate_hz == 40


def test_an_unregistered_source_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match="'glove.source' must be one of .*sgconnect.*, got 'sway'"):
        resolve({"glove.source": "sway"})


def test_a_session_runs_on_it_with_trial_limits_in_seconds_of_its_clock(sway_registered, tmp_path):
    config = resolve({"glove.source": "sway", "glove": {"sway": {"rate_hz": 40.0, "period_s": 0.4}},
                      "estimator.enabled": False, "protocol.blocks": 1, "protocol.trials_per_block": 4,
                      "protocol.familiarization_s": 0.25, "protocol.max_trial_s": 0.5})
    session = build_session(config, tmp_path / "sway.h5", mapping=asl_mapping())
    assert session.runner.run() == "completed"
    d = read_session(tmp_path / "sway.h5")
    stream, trials = d.tables["stream"], d.tables["trials"]
    np.testing.assert_allclose(np.diff(stream["t"]), 1 / 40)  # every frame of its clock, none lost
    assert d.rows("trials") == 4 and not trials["captured"].any()  # never still for 0.15 s (6 frames)
    # 0.5 s of its clock at 40 Hz: 21 frames, not the 51 samples of 0.5 s at 100 Hz
    np.testing.assert_allclose(trials["duration"], 0.5)
    for k in range(4):
        assert (stream["trial"] == k).sum() == 21
    assert d.attrs["glove"] == "sway"
