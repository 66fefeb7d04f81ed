"""The Lab Streaming Layer (LSL) configuration, put in force before pylsl is imported.

LSL finds streams by multicast and by unicast to known peers, by default on the whole local
network. This console keeps LSL on the machine unless the user asks otherwise:

- ``scope = "machine"`` (the default of ``[lsl] scope``): :func:`load_pylsl` writes an LSL
  configuration file (``ResolveScope = machine``, IPv6 disabled, ``KnownPeers = {127.0.0.1}``)
  and points the ``LSLAPICFG`` environment variable at it *before* pylsl (and so liblsl) is
  loaded; liblsl reads that file once per process, so every outlet, inlet and resolver of the
  process discovers over the loopback only.
- ``scope = "network"``: the user's explicit opt-in for a lab network; liblsl's own defaults
  (or the user's own ``LSLAPICFG``) apply.

The scope cannot change within a process once pylsl is loaded; asking for another one, or
finding pylsl already imported without the machine configuration, is an :class:`LslError`.
Nothing else in the repository may import pylsl directly: go through :func:`load_pylsl`.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from core.errors import ConfigError, ConsoleError, require

SCOPES = ("machine", "network")
ENV = "LSLAPICFG"

#: The machine-scope configuration (liblsl's lsl_api.cfg format).
MACHINE_CONFIG = """\
; written by curriculum-console: LSL discovery stays on this machine ([lsl] scope = "machine")
[ports]
IPv6 = disable

[multicast]
ResolveScope = machine

[lab]
KnownPeers = {127.0.0.1}
"""

_state = {"scope": None}


class LslError(ConsoleError):
    """LSL cannot be used as configured (scope conflict, liblsl missing, a stream that does not fit)."""


def config_path() -> Path:
    """Where the machine-scope configuration is written: a folder of this user in the temp dir."""
    return Path(tempfile.gettempdir()) / f"curriculum-console-lsl-{os.getuid()}" / "lsl_api.cfg"


def machine_config_in_force() -> bool:
    """True when ``LSLAPICFG`` names a file holding exactly :data:`MACHINE_CONFIG`."""
    path = os.environ.get(ENV)
    try:
        return bool(path) and Path(path).read_text() == MACHINE_CONFIG
    except OSError:
        return False


def write_machine_config() -> Path:
    """Write :data:`MACHINE_CONFIG` (atomically) and point ``LSLAPICFG`` at it; returns its path."""
    path = config_path()
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(MACHINE_CONFIG)
    tmp.replace(path)
    os.environ[ENV] = str(path)
    return path


def load_pylsl(scope: str = "machine"):
    """pylsl, imported with the LSL configuration of ``scope`` in force (see the module doc).

    Raises :class:`core.errors.MissingExtraError` naming the ``lsl`` extra when pylsl is not
    installed, and :class:`LslError` when liblsl cannot be loaded or the scope conflicts.
    """
    if scope not in SCOPES:
        raise ConfigError(f"config: 'lsl.scope' must be one of {', '.join(SCOPES)}, got {scope!r}")
    if _state["scope"] not in (None, scope):
        raise LslError(f"LSL is already in use with scope {_state['scope']!r} in this process; "
                       f"restart the console to use scope {scope!r}")
    if scope == "machine" and _state["scope"] is None:
        if "pylsl" in sys.modules and not machine_config_in_force():
            raise LslError("pylsl was imported before the machine-scope LSL configuration was set, "
                           "so LSL could reach the network; restart the console")
        write_machine_config()
    try:
        pylsl = require("pylsl", "lsl", "LSL streaming")
    except RuntimeError as exc:  # pylsl raises RuntimeError when it finds no liblsl
        raise LslError(f"pylsl is installed but cannot load liblsl ({exc}); reinstall it with "
                       "pip install --force-reinstall pylsl, which bundles liblsl") from None
    _state["scope"] = scope
    return pylsl
