"""A fresh desktop: the GUI under a real X server (Xvfb) with Qt's xcb libraries missing and
present, the one-line advice before Qt starts, and ``doctor``'s output for both.

The libraries are made present without installing them system-wide: the Debian packages
(``apt-get install --download-only libxcb-icccm4 libxcb-keysyms1``, as .ci/run does) are
unpacked into a temporary folder that ``LD_LIBRARY_PATH`` points at, which Qt's loader and our
check (``ldd``) both honour.
"""
from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from console.desktop import XCB_PACKAGES, missing_xcb_libraries, preflight, DesktopError

ROOT = Path(__file__).resolve().parents[2]
APT_CACHE = Path("/var/cache/apt/archives")

needs_xvfb = pytest.mark.skipif(shutil.which("Xvfb") is None or shutil.which("xwininfo") is None,
                                reason="Xvfb / xwininfo missing: apt-get install xvfb x11-utils (.ci/run does)")


def plain_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("QT_QPA_PLATFORM", "WAYLAND_DISPLAY",
                                                            "LD_LIBRARY_PATH")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def missing():
    """Sonames the xcb plugin lacks on this machine; the missing case needs some."""
    found = missing_xcb_libraries(plain_env())
    if not found:
        pytest.skip("Qt's xcb libraries are all installed system-wide here, so the 'missing' case "
                    "cannot be produced (.ci/run only downloads libxcb-icccm4 and libxcb-keysyms1)")
    return found


@pytest.fixture(scope="module")
def private_libs(tmp_path_factory):
    """LD_LIBRARY_PATH with the missing libraries, unpacked from their Debian packages in
    apt's cache ("" when none is missing)."""
    folder = tmp_path_factory.mktemp("xcb-libs")
    for soname in missing_xcb_libraries(plain_env()):
        package = XCB_PACKAGES.get(soname)
        debs = sorted(glob.glob(str(APT_CACHE / f"{package}_*.deb"))) if package else []
        if not debs:
            pytest.skip(f"{soname} is missing and its package {package} is not in {APT_CACHE}: "
                        f"apt-get install --download-only {package} (.ci/run does)")
        subprocess.run(["dpkg-deb", "-x", debs[-1], str(folder)], check=True)
    libdirs = sorted({str(Path(p).parent) for p in glob.glob(str(folder / "**" / "*.so*"), recursive=True)})
    return ":".join(libdirs)


@pytest.fixture(scope="module")
def display():
    """A real X server on a free display number; stopped afterwards."""
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
                            pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    number = b""
    while not number.endswith(b"\n"):  # Xvfb writes "N\n" when it accepts connections
        chunk = os.read(read, 16)
        assert chunk, "Xvfb ended before it reported its display"
        number += chunk
    name = f":{number.decode().strip()}"
    deadline = time.monotonic() + 30
    while subprocess.run(["xwininfo", "-root"], env=plain_env(DISPLAY=name),
                         capture_output=True).returncode != 0:
        assert proc.poll() is None and time.monotonic() < deadline, "Xvfb did not come up"
        time.sleep(0.1)
    yield name
    os.close(read)  # only now: Xvfb stops when it cannot write to the pipe
    proc.terminate()
    proc.wait(timeout=10)


def window_titles(env) -> str:
    return subprocess.run(["xwininfo", "-root", "-tree"], env=env, capture_output=True, text=True).stdout


def console(*args, env):
    return subprocess.Popen([sys.executable, "-m", "console.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@needs_xvfb
def test_missing_libraries_give_one_line_before_qt_starts(display, missing):
    env = plain_env(DISPLAY=display)
    proc = console(env=env)
    out, err = proc.communicate(timeout=120)
    names = " ".join(sorted({XCB_PACKAGES[s] for s in missing}))
    assert proc.returncode == 2
    assert err == (f"curriculum-console: error: the Qt platform plugin xcb cannot load {', '.join(missing)}; "
                   f"install them: sudo apt-get install {names}\n")
    assert "Could not load the Qt platform plugin" not in err  # Qt never started
    doctor = console("doctor", env=env)
    out, err = doctor.communicate(timeout=120)
    print(out)
    assert doctor.returncode == 1
    assert f"FIX  Qt xcb platform libraries: missing {', '.join(missing)} -> sudo apt-get install {names}" in out
    assert f"ok   display: DISPLAY={display}" in out


@needs_xvfb
def test_with_the_libraries_the_window_opens(display, private_libs):
    env = plain_env(DISPLAY=display, LD_LIBRARY_PATH=private_libs)
    assert missing_xcb_libraries(env) == []
    doctor = console("doctor", env=env)
    out, _ = doctor.communicate(timeout=120)
    print(out)
    assert "ok   Qt xcb platform libraries: all found" in out
    proc = console(env=env)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if '"Curriculum Console"' in window_titles(env):
                break
            time.sleep(0.5)
        assert proc.poll() is None, proc.communicate()[1]
        assert '"Curriculum Console"' in window_titles(env)  # the main window is on the X screen
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_no_display_is_one_line():
    with pytest.raises(DesktopError, match="no display: DISPLAY and WAYLAND_DISPLAY are unset"):
        preflight({"PATH": os.environ.get("PATH", "")})
    preflight({"QT_QPA_PLATFORM": "offscreen"})  # headless Qt needs no X libraries
