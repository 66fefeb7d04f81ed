"""Discovery of curriculum plugins through the entry-point group ``curriculum_console.curricula``."""
from __future__ import annotations

from importlib.metadata import entry_points

from core.curriculum import Curriculum
from core.errors import PluginError

GROUP = "curriculum_console.curricula"


def available() -> dict:
    """Registered plugin names mapped to their entry points."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def load(name: str) -> type[Curriculum]:
    """The plugin class registered as ``name``; PluginError lists the known names otherwise."""
    eps = available()
    if name not in eps:
        known = ", ".join(sorted(eps)) or "none (is the package installed?)"
        raise PluginError(f"unknown curriculum '{name}'; known curricula: {known}")
    try:
        cls = eps[name].load()
    except Exception as exc:  # a broken third-party plugin must not take the console down
        raise PluginError(f"curriculum '{name}' failed to load ({type(exc).__name__}: {exc}); "
                          "reinstall or remove the plugin package") from None
    if not (isinstance(cls, type) and issubclass(cls, Curriculum)):
        raise PluginError(f"curriculum '{name}' ({eps[name].value}) is not a Curriculum subclass")
    return cls
