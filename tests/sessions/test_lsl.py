"""LSL outlets of a running session, received with inlets on this machine (machine scope only)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from console.cli import main
from hardware.lsl_config import MACHINE_CONFIG, config_path
from sessions import config as cfg
from sessions.lsl_publisher import LslPublisher, attach, joint_labels
from sessions.session_file import read_session
from sessions.simulate import build_simulated

pytest.importorskip("pylsl", reason="the lsl extra is not installed: pip install -e .[lsl]")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run_python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter without any LSL configuration in its environment."""
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)


def test_the_machine_configuration_is_in_force_before_the_first_outlet():
    proc = run_python(f"""
import os, sys
assert "LSLAPICFG" not in os.environ
from sessions.lsl_publisher import LslPublisher
assert "pylsl" not in sys.modules  # importing the publisher loads no liblsl yet
pub = LslPublisher(20, name="cfgcheck", source_id="cfgcheck-{uuid.uuid4().hex}")
print("LSLAPICFG", os.environ["LSLAPICFG"])
found = pub.lsl.resolve_byprop("source_id", pub.infos["glove"].source_id(), timeout=5)
print("XML", found[0].as_xml().replace(chr(10), " "))
""")
    assert proc.returncode == 0, proc.stderr
    path = str(config_path())
    assert f"LSLAPICFG {path}" in proc.stdout
    assert open(path).read() == MACHINE_CONFIG
    assert "ResolveScope = machine" in MACHINE_CONFIG and "IPv6 = disable" in MACHINE_CONFIG
    assert "KnownPeers = {127.0.0.1}" in MACHINE_CONFIG
    # liblsl says which file it loaded: ours, when the first outlet opened
    assert f"Configuration loaded from {path}" in proc.stderr
    # and the stream it announces has no IPv6 ports: IPv6 is off as configured
    assert "<v6data_port>0</v6data_port>" in proc.stdout and "<v6service_port>0</v6service_port>" in proc.stdout


def test_pylsl_imported_before_the_configuration_is_refused():
    proc = run_python("""
import pylsl
from core.errors import ConsoleError
from sessions.lsl_publisher import LslPublisher
try:
    LslPublisher(20)
except ConsoleError as exc:
    print("REFUSED", exc)
""")
    assert proc.returncode == 0, proc.stderr
    assert "REFUSED pylsl was imported before the machine-scope LSL configuration was set" in proc.stdout


def open_inlets(pub: LslPublisher) -> dict:
    inlets = {}
    for key, info in pub.infos.items():
        found = pub.lsl.resolve_byprop("source_id", info.source_id(), timeout=10)
        assert len(found) == 1, f"{key} stream not found on this machine"
        inlet = pub.lsl.StreamInlet(found[0], max_buflen=600, processing_flags=0, recover=False)
        inlet.open_stream(timeout=10)
        inlets[key] = inlet
    return inlets


def receive(inlets: dict, pub: LslPublisher, timeout_s: float = 30.0) -> dict:
    """Pull every stream until it has as many samples as were sent (or the time is up)."""
    got = {k: ([], []) for k in inlets}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(len(got[k][1]) < pub.sent[k] for k in inlets):
        for k, inlet in inlets.items():
            samples, stamps = inlet.pull_chunk(timeout=0.0, max_samples=10_000)
            got[k][0].extend(samples)
            got[k][1].extend(stamps)
        time.sleep(0.02)
    return got


def test_every_stream_arrives_as_the_session_file_has_it(tmp_path):
    path = tmp_path / "lsl.h5"
    config = cfg.resolve({"session.participant": "P011", "protocol.blocks": 2,
                          "protocol.trials_per_block": 3, "protocol.familiarization_s": 0.5,
                          "calibration.hold_s": 0.6})
    tag = uuid.uuid4().hex[:8]
    pub = LslPublisher(20, name=f"test-{tag}", source_id=f"test-{tag}", participant="P011")
    info = pub.infos["glove"]
    assert (info.channel_count(), info.nominal_srate(), info.type()) == (20, 100.0, "MoCap")
    ch = info.desc().child("channels").child("channel")
    labels = []
    while not ch.empty():
        assert ch.child_value("unit") == "radians"
        labels.append(ch.child_value("label"))
        ch = ch.next_sibling()
    assert labels == joint_labels(20) and labels[0] == "thumb_1" and labels[-1] == "pinky_4"
    inlets = open_inlets(pub)
    session = build_simulated(config, path)
    attach(session, pub)
    assert session.runner.run() == "completed"
    got = receive(inlets, pub)
    d = read_session(path)
    st, tr, ev = d.tables["stream"], d.tables["trials"], d.tables["events"]
    order = np.argsort(st["t"], kind="stable")
    q, stamps = np.array(got["glove"][0]), np.array(got["glove"][1])
    assert len(stamps) == pub.sent["glove"] == d.rows("stream")
    np.testing.assert_array_equal(q, st["q"][order])
    np.testing.assert_allclose(stamps, st["t"][order] + pub.offset, rtol=0, atol=1e-9)
    finite = np.all(np.isfinite(st["x"][order]), axis=1)
    x = np.array(got["cursor"][0])
    assert len(x) == pub.sent["cursor"] == finite.sum()
    # the cursor is computed twice (outlet, runner) in float64 and each result rounded to float32:
    # equal to within one float32 step (5e-7 at x = 5)
    np.testing.assert_allclose(x, st["x"][order][finite], rtol=0, atol=5e-7)
    markers = [(json.loads(m[0]), s) for m, s in zip(*got["markers"])]
    assert len(markers) == pub.sent["markers"]
    starts = [(m, s) for m, s in markers if m["event"] == "trial_start"]
    ends = [(m, s) for m, s in markers if m["event"] in ("capture", "timeout")]
    assert len(starts) == len(ends) == d.rows("trials") == 6
    np.testing.assert_allclose([s for _, s in starts], tr["t_start"] + pub.offset, atol=1e-9)
    np.testing.assert_allclose([m["target"] for m, _ in starts], tr["target"])
    np.testing.assert_allclose([s for _, s in ends], tr["t_start"] + tr["duration"] + pub.offset, atol=1e-9)
    assert [m["trial"] for m, _ in ends] == list(tr["trial"])
    assert [m["event"] == "capture" for m, _ in ends] == list(tr["captured"].astype(bool))
    np.testing.assert_array_equal([m["re"] for m, _ in ends], tr["re"])
    events = [(m["event"], m["message"], s) for m, s in markers if "message" in m]
    assert len(markers) == len(starts) + len(ends) + len(events) + 1
    assert [(k, m) for k, m, _ in events] == list(zip(ev["kind"], ev["message"]))
    assert ("break", "break before block 2") in [(k, m) for k, m, _ in events]
    np.testing.assert_allclose([s for *_, s in events], ev["t"] + pub.offset, atol=1e-9)
    assert markers[-1][0] == {"event": "session_end"}
    pub.close()
    assert pub.outlets == {}


def test_a_missing_extra_is_one_line(tmp_path, capsys, monkeypatch):
    cfg_file = tmp_path / "lsl.toml"
    cfg_file.write_text("[lsl]\nenabled = true\n")
    monkeypatch.setitem(sys.modules, "pylsl", None)  # as if pylsl were not installed
    out = tmp_path / "s.h5"
    assert main(["simulate", "--trials", "2", "--blocks", "1", "--config", str(cfg_file), "--out",
                 str(out), "--quiet"]) == 2
    assert capsys.readouterr().err == ("curriculum-console: error: LSL streaming needs the lsl extra: "
                                       "pip install curriculum-console[lsl]\n")
    assert not out.exists()  # nothing half-written


def test_a_bad_scope_names_the_key(tmp_path, capsys):
    cfg_file = tmp_path / "lsl.toml"
    cfg_file.write_text('[lsl]\nenabled = true\nscope = "internet"\n')
    assert main(["simulate", "--trials", "2", "--blocks", "1", "--config", str(cfg_file), "--out",
                 str(tmp_path / "s.h5"), "--quiet"]) == 2
    assert "'lsl.scope' must be one of machine, network" in capsys.readouterr().err
