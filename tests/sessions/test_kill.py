"""kill -9 at random moments: the file opens, holds every completed trial, and resumes."""
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from core.game import reach_error
from sessions.session_file import read_session

ARGS = ["--trials", "120", "--blocks", "2", "--seed", "3", "--quiet", "--force"]


def simulate(*extra):
    return subprocess.Popen([sys.executable, "-m", "console.cli", "simulate", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def check_consistent(d):
    """Every trial row has its samples in the stream, reproducing its RE."""
    trials, stream = d.tables.get("trials", {}), d.tables.get("stream", {})
    for k in range(d.rows("trials")):
        rows = stream["trial"] == k
        assert rows.any(), f"trial {k} has no samples"
        t, x = stream["t"][rows], stream["x"][rows]
        assert trials["re"][k] == pytest.approx(reach_error(t - t[0], x, trials["target"][k]))
        assert trials["duration"][k] == pytest.approx(t[-1] - t[0])


@pytest.mark.slow
def test_kill_at_random_moments_then_resume(tmp_path):
    warm = simulate("--out", str(tmp_path / "warm.h5"), *ARGS)  # compile cache warm: kills land later
    assert warm.wait(timeout=300) == 0, warm.stderr.read().decode()
    full = read_session(tmp_path / "warm.h5")
    rng = random.Random(20261212)
    seen_trials = []
    for i in range(4):
        path = tmp_path / f"killed{i}.h5"
        proc = simulate("--out", str(path), *ARGS)
        deadline = time.monotonic() + 120
        while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # start-up (imports, kernel warm-up) records nothing yet
        time.sleep(rng.uniform(0.0, 2.5))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        d = read_session(path)
        assert d.attrs["status"] == "running"
        n = d.rows("trials")
        seen_trials.append(n)
        check_consistent(d)
        # the trials it holds are exactly those of the uninterrupted run with the same seed
        np.testing.assert_array_equal(d.tables["trials"]["re"], full.tables["trials"]["re"][:n])
        assert d.rows("truth") in (n, n + 1) and d.rows("stream") > 0
    print("trials held after each kill:", seen_trials)
    assert max(seen_trials) > 0

    killed = max(range(len(seen_trials)), key=lambda i: seen_trials[i])
    old = tmp_path / f"killed{killed}.h5"
    before = read_session(old)
    proc = simulate("--resume", str(old), "--out", str(tmp_path / "resumed.h5"), "--quiet")
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()
    resumed = read_session(tmp_path / "resumed.h5")
    n = before.rows("trials")
    assert resumed.attrs["status"] == "completed" and resumed.rows("trials") == 120
    np.testing.assert_array_equal(resumed.tables["trials"]["re"][:n], before.tables["trials"]["re"])
    check_consistent(resumed)
    assert "resumed" in set(resumed.tables["events"]["kind"])
    assert read_session(old).rows("trials") == n  # the interrupted file was left alone
