"""What a lab machine needs for the console, checked without importing Qt.

Qt's xcb platform plugin (X11) loads a dozen system libraries; the PySide6 wheel does not ship
them, and a fresh Debian desktop lacks some (``libxcb-cursor0``, ``libxcb-icccm4``,
``libxcb-keysyms1``, ...). Without them Qt dies with "Could not load the Qt platform plugin
xcb" and a page of advice. :func:`preflight` runs before Qt starts: it asks the dynamic linker
(``ldd`` on the plugin, so ``LD_LIBRARY_PATH`` counts) which libraries are missing and turns
them into one line naming the Debian packages to install. :func:`doctor_lines` checks the rest
of a lab machine for ``curriculum-console doctor``.
"""
from __future__ import annotations

import grp
import importlib.util
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from core.errors import ConsoleError

#: Debian packages of the libraries Qt 6's xcb platform plugin needs beyond a minimal system,
#: by the library's soname. README.md names the same packages.
XCB_PACKAGES = {
    "libxcb-cursor.so.0": "libxcb-cursor0", "libxcb-icccm.so.4": "libxcb-icccm4",
    "libxcb-keysyms.so.1": "libxcb-keysyms1", "libxcb-image.so.0": "libxcb-image0",
    "libxcb-render-util.so.0": "libxcb-render-util0", "libxcb-shape.so.0": "libxcb-shape0",
    "libxcb-randr.so.0": "libxcb-randr0", "libxcb-xfixes.so.0": "libxcb-xfixes0",
    "libxcb-xkb.so.1": "libxcb-xkb1", "libxcb-sync.so.1": "libxcb-sync1",
    "libxcb-shm.so.0": "libxcb-shm0", "libxcb-render.so.0": "libxcb-render0",
    "libxcb-util.so.1": "libxcb-util1", "libxcb.so.1": "libxcb1",
    "libxkbcommon-x11.so.0": "libxkbcommon-x11-0", "libxkbcommon.so.0": "libxkbcommon0",
    "libX11-xcb.so.1": "libx11-xcb1", "libX11.so.6": "libx11-6", "libEGL.so.1": "libegl1",
    "libGL.so.1": "libgl1", "libfontconfig.so.1": "libfontconfig1", "libdbus-1.so.3": "libdbus-1-3",
    "libglib-2.0.so.0": "libglib2.0-0", "libfreetype.so.6": "libfreetype6",
}
DK1_USB_ID = ("04d8", "ef44")
UDEV_RULE = "99-senseglove-dk1.rules"  #: shipped in resources/udev/
UDEV_DIRS = (Path("/etc/udev/rules.d"), Path("/lib/udev/rules.d"), Path("/usr/lib/udev/rules.d"))
#: The optional extras and a module each needs (checked without importing it).
EXTRAS = {"stats": ("statsmodels", "pandas"), "fit": ("pymoo",), "cluster": ("distributed",),
          "nwb": ("pynwb", "nwbinspector"), "lsl": ("pylsl", "pyxdf")}
_NOT_FOUND = re.compile(r"^\s*(\S+)\s+=>\s+not found", re.M)


class DesktopError(ConsoleError):
    """The GUI cannot start on this machine as it is; the message says what to install or set."""


def qt_plugin_dir() -> Path | None:
    """PySide6's ``Qt/plugins/platforms`` folder, found without importing PySide6."""
    spec = importlib.util.find_spec("PySide6")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0]) / "Qt" / "plugins" / "platforms"


def missing_xcb_libraries(env: dict | None = None) -> list[str]:
    """Sonames the xcb plugin needs that the dynamic linker cannot find (``ldd``, with
    ``env``'s ``LD_LIBRARY_PATH``); empty when all are there or the check cannot run."""
    folder = qt_plugin_dir()
    plugin = folder / "libqxcb.so" if folder else None
    if plugin is None or not plugin.exists():
        return []
    try:
        out = subprocess.run(["ldd", str(plugin)], capture_output=True, text=True, timeout=30,
                             env=env if env is not None else os.environ).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return sorted(set(_NOT_FOUND.findall(out)))


def install_line(sonames: list[str]) -> str:
    """The Debian packages holding ``sonames``, as an apt-get command line."""
    packages = sorted({XCB_PACKAGES.get(s, s) for s in sonames})
    return "sudo apt-get install " + " ".join(packages)


def uses_xcb(env: dict) -> bool:
    """Whether Qt will pick the xcb (X11) platform plugin in ``env``."""
    platform = env.get("QT_QPA_PLATFORM", "")
    if platform:
        return platform.split(":")[0].split(";")[0] == "xcb"
    return bool(env.get("DISPLAY")) and not env.get("WAYLAND_DISPLAY")


def preflight(env: dict | None = None) -> None:
    """Raise :class:`DesktopError` (one line: what to install or set) when the GUI cannot start."""
    env = dict(os.environ if env is None else env)
    if not env.get("QT_QPA_PLATFORM") and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        raise DesktopError("no display: DISPLAY and WAYLAND_DISPLAY are unset; start the console "
                           "from the desktop session (or set DISPLAY), or use the headless commands")
    if uses_xcb(env):
        missing = missing_xcb_libraries(env)
        if missing:
            raise DesktopError(f"the Qt platform plugin xcb cannot load {', '.join(missing)}; "
                               f"install them: {install_line(missing)}")


@dataclass(frozen=True)
class Check:
    """One line of ``doctor``: ``ok`` False means ``fix`` says what to do; ``required`` False
    for what only some commands need (the optional extras)."""

    what: str
    ok: bool
    detail: str
    fix: str = ""
    required: bool = True

    def line(self) -> str:
        mark = "ok " if self.ok else ("FIX" if self.required else "opt")
        return f"{mark}  {self.what}: {self.detail}" + ("" if self.ok else f" -> {self.fix}")


def _display(env) -> list[Check]:
    shown = env.get("DISPLAY") or env.get("WAYLAND_DISPLAY") or ""
    platform = env.get("QT_QPA_PLATFORM", "")
    checks = [Check("display", bool(shown or platform),
                    f"DISPLAY={env.get('DISPLAY', '')!s} WAYLAND_DISPLAY={env.get('WAYLAND_DISPLAY', '')!s}"
                    + (f" QT_QPA_PLATFORM={platform}" if platform else ""),
                    "run the console from the desktop session, or set DISPLAY")]
    missing = missing_xcb_libraries(env)
    checks.append(Check("Qt xcb platform libraries", not missing,
                        "all found" if not missing else "missing " + ", ".join(missing),
                        install_line(missing)))
    return checks


def _serial() -> list[Check]:
    try:
        gid = grp.getgrnam("dialout").gr_gid
        member = os.getuid() == 0 or gid in os.getgroups()
        detail = "root" if os.getuid() == 0 else ("member" if member else "not a member")
    except KeyError:
        member, detail = False, "the group dialout does not exist"
    checks = [Check("serial access (group dialout)", member, detail,
                    "sudo usermod -aG dialout $USER, then log out and in again")]
    rules = []
    for folder in UDEV_DIRS:
        try:
            for rule in sorted(folder.glob("*.rules")):
                text = rule.read_text(errors="replace").lower()
                if all(part in text for part in DK1_USB_ID):
                    rules.append(str(rule))
        except OSError:
            continue
    shipped = Path(__file__).resolve().parents[1] / "resources" / "udev" / UDEV_RULE
    checks.append(Check(f"udev rule for the DK1 (USB {':'.join(DK1_USB_ID)})", bool(rules),
                        ", ".join(rules) if rules else "none installed",
                        f"sudo cp {shipped} /etc/udev/rules.d/ && sudo udevadm control --reload-rules"))
    return checks


def _hdf5() -> list[Check]:
    try:
        import h5py
    except ImportError:
        return [Check("HDF5", False, "h5py is not installed", "pip install -e .")]
    lib = h5py.version.hdf5_version
    major, minor = (int(p) for p in lib.split(".")[:2])
    return [Check("HDF5", (major, minor) >= (1, 10), f"h5py {h5py.__version__} with HDF5 {lib}",
                  "pip install --upgrade h5py (HDF5 1.10 or later)")]


def _numba_cache() -> list[Check]:
    folder = Path(os.environ.get("NUMBA_CACHE_DIR") or Path(__file__).resolve().parents[1] / "core" / "__pycache__")
    probe = folder if folder.exists() else folder.parent
    writable = os.access(probe, os.W_OK)
    entries = len(list(folder.rglob("*.nbi"))) if folder.exists() else 0
    return [Check("numba cache", writable, f"{folder} ({entries} compiled kernels cached"
                  + ("" if writable else ", not writable") + ")",
                  "make it writable or set NUMBA_CACHE_DIR to a writable folder; otherwise every "
                  "start compiles the kernels again")]


def _extras() -> list[Check]:
    checks = []
    for extra, modules in EXTRAS.items():
        absent = [m for m in modules if importlib.util.find_spec(m) is None]
        checks.append(Check(f"extra {extra}", not absent,
                            "installed" if not absent else f"not installed ({', '.join(absent)} missing)",
                            f"pip install curriculum-console[{extra}]", required=False))
    return checks


def doctor_checks(env: dict | None = None) -> list[Check]:
    """Every check of ``doctor``, in the order printed."""
    env = dict(os.environ if env is None else env)
    return _display(env) + _serial() + _hdf5() + _numba_cache() + _extras()
