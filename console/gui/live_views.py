"""Extra live views of a running session, as plugins: entry-point group
``curriculum_console.live_plots`` (discovered like the curricula, :mod:`plugins.registry`).

A live view is a ``QWidget`` subclass constructed as ``View(bridge, parent)``; it subscribes to
the events it draws with ``bridge.subscribe(EventType, slot)`` (:mod:`sessions.events`), and the
slots run in the GUI thread. The session panel shows every registered view below its own plots,
one per prepared session. Register one in a package's ``pyproject.toml``::

    [project.entry-points."curriculum_console.live_plots"]
    capture-rate = "my_lab.views:CaptureRate"

(a worked example is in docs/gui.md, and tests/console/test_live_view_example.py adds one).
"""
from __future__ import annotations

from PySide6.QtWidgets import QWidget

from core.errors import PluginError
from plugins import registry

GROUP = "curriculum_console.live_plots"


def available() -> dict:
    """Registered live views by name."""
    return registry.discover(GROUP)


def build(bridge, parent=None) -> tuple[list[QWidget], list[str]]:
    """Every registered view, connected to ``bridge``; and one line for each that could not be
    loaded or built (the session goes on without it)."""
    views, problems = [], []
    eps = available()
    for name in sorted(eps):
        try:
            cls = registry.load_from(eps, name, QWidget, "live view")
            view = cls(bridge, parent)
        except PluginError as exc:
            problems.append(str(exc))
            continue
        except Exception as exc:  # noqa: BLE001 - a broken view must not stop the session
            problems.append(f"live view '{name}' failed to start ({type(exc).__name__}: {exc})")
            continue
        view.setObjectName(f"live-view-{name}")
        views.append(view)
    return views, problems
