"""The libsgconnect backend: clean refusal without the library, the ctypes path against a
stand-in library compiled here (same C signatures), and the real one where installed."""
from __future__ import annotations

import ctypes.util
import shutil
import subprocess

import numpy as np
import pytest

from hardware.dk1 import sgconnect
from hardware.dk1.parser import TextFrameParser
from hardware.dk1.sgconnect import SGConnectLibrary, SGConnectSource, find_sgconnect
from hardware.errors import GloveNotFound, SGConnectUnavailable
from hardware.source import GloveDisconnected

Q = np.linspace(-1.0, 1.0, 20)

# A stand-in with the C interface of SGConnect.h: the sensor string is the bracketed packet
# of Q, and it stops (returns -1) once a file named in the environment exists.
STAND_IN = r"""
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
static int inits = 0;
int Init(void) { return ++inits; }
int Dispose(void) { return 1; }
bool ScanningActive(void) { return inits > 0; }
int ActiveDevices(void) { return 1; }
int GetSensorString(const char* address, char* output) {
    FILE* f = fopen(getenv("SG_STANDIN_UNPLUGGED"), "r");
    if (f) { fclose(f); output[0] = 0; return -1; }
    if (strcmp(address, "DK1-A") != 0) { output[0] = 0; return -1; }
    strcpy(output, "[PACKET]");
    return (int)strlen(output);
}
"""


@pytest.fixture
def stand_in(tmp_path, monkeypatch):
    if shutil.which("cc") is None:
        pytest.skip("no C compiler to build the stand-in library")
    packet = TextFrameParser.encode(Q, np.array([1.0, 0, 0, 0])).decode()
    source = tmp_path / "sg.c"
    source.write_text(STAND_IN.replace("PACKET", packet))
    lib = tmp_path / "libSGConnect.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(lib), str(source)], check=True)
    unplugged = tmp_path / "unplugged"
    monkeypatch.setenv("SG_STANDIN_UNPLUGGED", str(unplugged))
    return str(lib), unplugged


def test_without_the_library_the_source_refuses_cleanly(monkeypatch):
    monkeypatch.setattr(sgconnect, "find_sgconnect", lambda: None)
    with pytest.raises(SGConnectUnavailable, match="not installed.*serial driver"):
        SGConnectSource("DK1-A")


def test_a_library_without_the_sgconnect_functions_is_refused():
    with pytest.raises(SGConnectUnavailable, match="has no function Init"):
        SGConnectLibrary(ctypes.util.find_library("c"))


def test_polls_parses_and_notices_the_glove_going(stand_in):
    path, unplugged = stand_in
    source = SGConnectSource("DK1-A", library_path=path, watchdog_s=0.2,
                             reconnect_timeout_s=1.0)
    source.start()
    try:
        frames = [source.read(1.0) for _ in range(20)]
        np.testing.assert_allclose(np.array([f.q for f in frames]), np.tile(Q, (20, 1)),
                                   atol=1e-6)
        t = np.array([f.t for f in frames])
        assert np.all(np.diff(t) > 0)
        # one per 10 ms poll on average (a late poll is followed by a prompt one under load)
        assert (t[-1] - t[0]) / (len(t) - 1) > 0.005
        assert source.status().connected
        unplugged.touch()
        with pytest.raises(GloveDisconnected, match="no data from DK1-A"):
            while source.read(1.0) is not None:
                pass
        assert source.status().disconnects == 1
        with pytest.raises(GloveDisconnected, match="after 1 s"):
            source.reconnect()
        unplugged.unlink()
        source.reconnect()
        assert source.read(1.0) is not None
    finally:
        source.stop()


def test_an_unknown_address_is_not_found(stand_in):
    path, _ = stand_in
    source = SGConnectSource("nope", library_path=path, watchdog_s=0.1)
    with pytest.raises(GloveNotFound, match="no sensor data for device 'nope'"):
        source.start()


@pytest.mark.skipif(find_sgconnect() is None, reason="libsgconnect is not installed here")
def test_the_installed_library_loads():
    assert isinstance(SGConnectLibrary().scanning_active(), bool)


def test_the_vendor_backend_is_selectable_as_a_glove_source(monkeypatch):
    from hardware.errors import SGConnectUnavailable
    from sessions import gloves
    from sessions.config import resolve

    assert gloves.load("sgconnect") is SGConnectSource
    assert [s.name for s in SGConnectSource.settings()][:2] == ["device_address", "library_path"]
    monkeypatch.setattr(sgconnect, "find_sgconnect", lambda: None)
    config = resolve({"glove.source": "sgconnect", "glove": {"sgconnect": {"device_address": "DK1-R"}}})
    with pytest.raises(SGConnectUnavailable, match="libsgconnect is not installed"):
        gloves.make_glove(config)
