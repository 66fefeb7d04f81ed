"""Discovery of extensions through entry points: curricula in ``curriculum_console.curricula``
(this module's :func:`available` and :func:`load`), and any other group (glove sources, live
plots) through :func:`discover` and :func:`load_from`, found and checked the same way."""
from __future__ import annotations

import functools
from importlib.metadata import EntryPoint, entry_points

from core.curriculum import Curriculum
from core.errors import PluginError

GROUP = "curriculum_console.curricula"


def discover(group: str) -> dict[str, EntryPoint]:
    """The entry points registered in ``group``, by name (a copy the caller may change).

    Looked up once per process and group: every lookup reads the metadata of every installed
    distribution (about 10 ms), and a session's start asks for the curricula and the glove
    sources several times. A plugin package installed while the console runs is found after a
    restart."""
    return dict(_registered(group))


@functools.cache
def _registered(group: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=group)}


def load_from(eps: dict[str, EntryPoint], name: str, base: type, what: str) -> type:
    """The class registered as ``name`` among ``eps``, a subclass of ``base``; a PluginError
    naming ``what`` ("curriculum", "glove source", ...) and the known names otherwise."""
    if name not in eps:
        known = ", ".join(sorted(eps)) or "none (is the package installed?)"
        raise PluginError(f"unknown {what} '{name}'; known: {known}")
    try:
        cls = eps[name].load()
    except Exception as exc:  # a broken third-party plugin must not take the console down
        raise PluginError(f"{what} '{name}' failed to load ({type(exc).__name__}: {exc}); "
                          "reinstall or remove the plugin package") from None
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise PluginError(f"{what} '{name}' ({eps[name].value}) is not a {base.__name__} subclass")
    return cls


def available() -> dict:
    """Registered curriculum names mapped to their entry points."""
    return discover(GROUP)


def load(name: str) -> type[Curriculum]:
    """The curriculum class registered as ``name``; PluginError lists the known names otherwise."""
    eps = available()
    if name not in eps:  # the curricula's own wording, which the docs and the CLI quote
        known = ", ".join(sorted(eps)) or "none (is the package installed?)"
        raise PluginError(f"unknown curriculum '{name}'; known curricula: {known}")
    return load_from(eps, name, Curriculum, "curriculum")
