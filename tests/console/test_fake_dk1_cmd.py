"""``curriculum-console fake-dk1``: prints the device path, serves a DK1 until Ctrl-C."""
from __future__ import annotations

import signal
import subprocess
import sys

from hardware.dk1.driver import DK1Source

CLI = [sys.executable, "-m", "console.cli", "fake-dk1"]


def test_serves_a_glove_at_the_printed_path_until_ctrl_c(tmp_path):
    link = tmp_path / "glove"
    proc = subprocess.Popen([*CLI, "--rate", "200", "--link", str(link), "--mangle-rate",
                             "0.2", "--status-every", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path == str(link)
        source = DK1Source(path, mode="stream")
        source.start()
        frames = [source.read(2.0) for _ in range(100)]
        status = source.status()
        source.stop()
        assert all(f is not None for f in frames)
        assert status.parse_errors > 0  # the mangle flag took effect
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0
    assert "stopped" in err and "mangled=" in err
    assert not link.exists()


def test_a_bad_flag_is_one_line_and_status_2():
    proc = subprocess.run([*CLI, "--truncate-rate", "1.5"], capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "curriculum-console: error: fake-dk1 --truncate-rate: 1.5 is not a probability "
        "between 0 and 1"]


def test_link_mistakes_are_one_line_and_leave_existing_links_alone(tmp_path):
    proc = subprocess.run([*CLI, "--link", str(tmp_path / "no" / "glove")], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        f"curriculum-console: error: fake-dk1 --link: folder {tmp_path / 'no'} does not exist; "
        "create it or choose another path"]
    target = tmp_path / "real-device"
    target.write_text("")
    link = tmp_path / "glove"
    link.symlink_to(target)
    proc = subprocess.run([*CLI, "--link", str(link)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "is a link to" in proc.stderr and "Traceback" not in proc.stderr
    assert link.is_symlink() and link.resolve() == target  # still there, still pointing there
