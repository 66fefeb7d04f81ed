"""Glove sources as plugins: the entry-point group ``curriculum_console.gloves``, discovered
like the curricula (:mod:`plugins.registry`).

Each source is a :class:`hardware.source.GloveSource` subclass registered under the name that
``glove.source`` takes; its ``[glove.<name>]`` table is declared by the source itself
(:meth:`GloveSource.settings`: names, types, defaults, help) and validated from that
declaration; :meth:`GloveSource.list_devices` says what it could open now. A lab adds a source
with one module and one entry point in its package's ``pyproject.toml``::

    [project.entry-points."curriculum_console.gloves"]
    my-glove = "my_lab.glove:MyGlove"
"""
from __future__ import annotations

from core.errors import ConfigError
from hardware.source import GloveSource
from plugins import registry
from sessions.resources import load_postures, load_preset

GROUP = "curriculum_console.gloves"


def available() -> dict:
    """Registered glove sources by name (their entry points)."""
    return registry.discover(GROUP)


def load(name: str) -> type[GloveSource]:
    """The glove source class registered as ``name``; a ConfigError naming ``glove.source``
    and the known sources when there is none."""
    eps = available()
    if name not in eps:
        raise ConfigError(f"config: 'glove.source' must be one of {', '.join(sorted(eps))}, got {name!r}")
    return registry.load_from(eps, name, GloveSource, "glove source")


class SessionResources:
    """What a glove source may need of the session's resources: model presets (the config's
    stored copies first) and the posture library."""

    def __init__(self, config):
        self.config = config

    def preset(self, name: str):
        return load_preset(name, self.config.stored_preset(name))

    def postures(self) -> dict:
        return load_postures()


def make_glove(config) -> GloveSource:
    """The configured glove source (nothing is opened yet; the runner starts it), built from
    its ``[glove.<name>]`` table."""
    name = config["glove.source"]
    cls = load(name)
    table = config.data.get("glove", {}).get(name, {})
    return cls.from_session(table, f"glove.{name}", config, SessionResources(config))
