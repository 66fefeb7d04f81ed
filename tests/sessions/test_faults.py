"""Fault injection for real: kill -9 and SIGINT at random moments (SIGINT inside flushes too),
a full disk (a small tmpfs), each checked against an uninterrupted run with the same seed.

The figures these tests print are quoted in docs/reliability.md (run with ``-s`` to see them).
"""
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from core.errors import SessionFileError
from core.game import reach_error
from sessions.session_file import read_session
from tests.conftest import small_disk, trials_written

ARGS = ["--trials", "120", "--blocks", "2", "--seed", "3", "--quiet", "--force"]
N_KILLS = 10
N_INTERRUPTS = 10


def simulate(*extra):
    return subprocess.Popen([sys.executable, "-m", "console.cli", "simulate", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def check_consistent(d):
    """Every trial row has its samples in the stream, reproducing its RE; no row twice."""
    trials, stream = d.tables.get("trials", {}), d.tables.get("stream", {})
    n = d.rows("trials")
    np.testing.assert_array_equal(trials["trial"][:n], np.arange(n))  # no trial twice or missing
    assert np.all(np.diff(stream["t"]) > 0), "a stream row was written twice"
    for group in ("decisions", "estimates"):
        if d.rows(group):
            k = d.tables[group]["trial"]
            assert len(np.unique(k)) == len(k), f"/{group} holds a trial twice"
    for k in range(n):
        rows = stream["trial"] == k
        assert rows.any(), f"trial {k} has no samples"
        t, x = stream["t"][rows], stream["x"][rows]
        assert trials["re"][k] == pytest.approx(reach_error(t - t[0], x, trials["target"][k]))
        assert trials["duration"][k] == pytest.approx(t[-1] - t[0])


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """The uninterrupted run every interrupted one is compared with (also warms the caches)."""
    path = tmp_path_factory.mktemp("full") / "full.h5"
    proc = simulate("--out", str(path), *ARGS)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    return read_session(path)


def start_and_wait(path, rng, first=0, last=100):
    """Start a run and return it at a random moment of the session: once its file holds a
    random number of trials in [first, last] (0: once the file exists, i.e. in calibration),
    plus a random part of a trial. Moments drawn from the session's own progress, not from a
    clock, fall inside it however fast or loaded the machine is."""
    k = rng.randint(first, last)
    proc = simulate("--out", str(path), *ARGS)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if path.exists() and (k == 0 or trials_written(path) >= k):
            break
        time.sleep(0.005)
    time.sleep(rng.uniform(0.0, 0.03))  # a random moment within the trial (about 3 s of glove time)
    return proc


@pytest.mark.slow
def test_kill_at_random_moments_then_resume(tmp_path, full_run):
    rng = random.Random(20261212)
    held = []
    for i in range(N_KILLS):
        path = tmp_path / f"killed{i}.h5"
        proc = start_and_wait(path, rng)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        d = read_session(path)
        n = d.rows("trials")
        held.append(n)
        if d.attrs["status"] == "completed":  # the run ended before the moment came
            assert n == 120
            continue
        assert d.attrs["status"] == "running"
        check_consistent(d)
        # the trials it holds are exactly those of the uninterrupted run with the same seed
        np.testing.assert_array_equal(d.tables["trials"]["re"], full_run.tables["trials"]["re"][:n])
        assert d.rows("truth") in (n, n + 1) and d.rows("stream") > 0
    print(f"\nkill -9 at {N_KILLS} random moments: all {N_KILLS} files readable and consistent; "
          f"trials held: {held}")
    assert sum(n < 120 for n in held) >= N_KILLS // 2 and max(n for n in held if n < 120) > 0

    killed = max((i for i in range(len(held)) if held[i] < 120), key=lambda i: held[i])
    old = tmp_path / f"killed{killed}.h5"
    before = read_session(old)
    proc = simulate("--resume", str(old), "--out", str(tmp_path / "resumed.h5"), "--quiet")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    resumed = read_session(tmp_path / "resumed.h5")
    n = before.rows("trials")
    assert resumed.attrs["status"] == "completed" and resumed.rows("trials") == 120
    np.testing.assert_array_equal(resumed.tables["trials"]["re"][:n], before.tables["trials"]["re"])
    check_consistent(resumed)
    # an estimate for every trial, also those the killed filter had not reached
    np.testing.assert_array_equal(resumed.tables["estimates"]["trial"], np.arange(120))
    assert "resumed" in set(resumed.tables["events"]["kind"])
    assert read_session(old).rows("trials") == n  # the interrupted file was left alone


@pytest.mark.slow
def test_sigint_at_random_moments_aborts_cleanly(tmp_path, full_run):
    rng = random.Random(11)
    waits, held, aborted = [], [], []
    for i in range(N_INTERRUPTS):
        path = tmp_path / f"int{i}.h5"
        proc = start_and_wait(path, rng, first=1)  # the runner exists: it is aborted, not interrupted
        t = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        waits.append(time.monotonic() - t)
        try:
            d = read_session(path)
        except SessionFileError as exc:  # say what the run printed: the file alone cannot
            pytest.fail(f"{exc}\nexit code {proc.returncode}; stderr:\n{err}")
        n = d.rows("trials")
        held.append(n)
        aborted.append(proc.returncode == 130)
        if proc.returncode in (0, -signal.SIGINT):
            # the run had finished before the signal arrived (-SIGINT: it arrived while the
            # interpreter was exiting, after the file was closed "completed")
            assert d.attrs["status"] == "completed" and n == 120, (proc.returncode, err)
            aborted[-1] = False
            continue
        assert proc.returncode == 130, err
        assert "interrupted by SIGINT" in err
        assert d.attrs["status"] == "aborted"
        ev = d.tables["events"]
        assert list(ev["kind"]).count("aborted") == 1
        assert "Ctrl-C" in ev["message"][list(ev["kind"]).index("aborted")]
        check_consistent(d)
        np.testing.assert_array_equal(d.tables["trials"]["re"], full_run.tables["trials"]["re"][:n])
    print(f"\nSIGINT at {N_INTERRUPTS} random moments: exit within {max(waits):.2f} s "
          f"(median {np.median(waits):.2f} s); trials held: {held}; rows duplicated: 0")
    assert max(waits) < 10  # generous for a loaded machine; the figure is printed above
    # most signals landed in the session: during its trials or the estimator's catch-up after them
    assert sum(aborted) >= N_INTERRUPTS // 2 and any(h < 120 for h in held)


#: Runs a simulated session and sends itself SIGINT from inside a flush, between two datasets.
SIGINT_IN_FLUSH = textwrap.dedent("""
    import os, signal, sys
    import sessions.session_file as session_file
    from console.cli import main
    calls = [0]
    original = session_file._append_rows
    def append_rows(ds, n, data):
        original(ds, n, data)
        if ds.name.startswith("/stream/"):
            calls[0] += 1
            if calls[0] == int(sys.argv[2]):
                os.kill(os.getpid(), signal.SIGINT)
    session_file._append_rows = append_rows
    sys.exit(main(["simulate", "--out", sys.argv[1], "--trials", "60", "--blocks", "1",
                   "--seed", "5", "--quiet", "--force"]))
""")


@pytest.mark.slow
@pytest.mark.parametrize("nth", [2, 45, 150])  # in calibration, familiarization, training
def test_sigint_inside_a_flush_writes_no_row_twice(tmp_path, nth):
    path = tmp_path / "s.h5"
    proc = subprocess.run([sys.executable, "-c", SIGINT_IN_FLUSH, str(path), str(nth)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 130, proc.stderr
    d = read_session(path)
    assert d.attrs["status"] == "aborted" and d.problems == []
    check_consistent(d)
    lengths = {len(v) for v in d.tables["stream"].values()}
    assert len(lengths) == 1  # the flush the signal landed in was completed, not cut


@pytest.mark.slow
def test_a_full_disk_stops_the_session_cleanly(tmp_path):
    with small_disk(tmp_path / "disk", 40) as disk:
        # too little space for a whole session: refused before any file exists
        proc = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--trials", "960",
                               "--blocks", "8", "--out", str(disk / "big.h5"), "--quiet"],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 2 and proc.stderr.startswith("curriculum-console: error: only")
        assert not (disk / "big.h5").exists()
        # the disk fills up while a session runs (another program writes a large file)
        path = disk / "s.h5"
        proc = simulate("--out", str(path), "--trials", "120", "--blocks", "2", "--seed", "3", "--quiet")
        deadline = time.monotonic() + 300
        while trials_written(path) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)  # fill the disk once trials are on it, however loaded the machine
        assert proc.poll() is None, proc.stderr.read()
        free = shutil.disk_usage(disk).free
        (disk / "filler").write_bytes(b"\0" * (free - 18 * 2**20))
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 1
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("curriculum-console: error: the disk of")
        d = read_session(path)
        assert d.attrs["status"] == "interrupted" and d.problems == []
        n = d.rows("trials")
        assert 0 < n < 120
        assert d.rows("truth") == n and d.rows("decisions") == n
        check_consistent(d)
        assert "disk-full" in set(d.tables["events"]["kind"])
        # resumable elsewhere: continue it on the big disk
        out = tmp_path / "resumed.h5"
        proc = simulate("--resume", str(path), "--out", str(out), "--quiet")
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        resumed = read_session(out)
        assert resumed.rows("trials") == 120 and resumed.attrs["status"] == "completed"
        print(f"\nfull disk: stopped after {n} of 120 trials, all kept; resumed to 120 elsewhere")


def _ends_with_a_clear_line(cmd, timeout=30):
    """Run ``cmd``; (seconds, returncode, stderr). Fails on a traceback or more than one line."""
    t = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    took = time.monotonic() - t
    assert "Traceback" not in proc.stderr, proc.stderr
    if proc.returncode:
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert lines[0].startswith("curriculum-console: error:")
    return took, proc.returncode


def _replay_starts_or_fails(path, timeout=30):
    """fake-dk1 --replay: it either refuses the file with one line or starts streaming."""
    t = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "console.cli", "fake-dk1", "--replay", str(path),
                             "--status-every", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        first = proc.stdout.readline()  # the device path once it streams; "" when it exited
        took = time.monotonic() - t
        if first:
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err
    if not first:
        assert proc.returncode == 2 and err.strip().startswith("curriculum-console: error:"), err
    return took


@pytest.mark.slow
def test_truncated_and_bit_flipped_files_end_within_seconds(tmp_path, full_run):
    killed = tmp_path / "killed.h5"
    proc = simulate("--out", str(killed), *ARGS)
    deadline = time.monotonic() + 120
    while (not killed.exists() or killed.stat().st_size < 2e6) and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    rng = random.Random(7)
    cases = []
    for source in (killed, full_run.path):
        raw = source.read_bytes()
        for frac in (0.001, 0.2, 0.6, 0.99):
            cases.append(raw[: int(len(raw) * frac)])
        for _ in range(6):
            damaged = bytearray(raw)
            at = rng.randrange(4096) if rng.random() < 0.5 else rng.randrange(len(raw))
            for j in range(16):  # a burst of flipped bits (metadata or data)
                damaged[(at + 31 * j) % len(raw)] ^= 1 << rng.randrange(8)
            cases.append(bytes(damaged))
    slowest = 0.0
    outcomes = {0: 0, 2: 0}
    for i, content in enumerate(cases):
        path = tmp_path / f"damaged{i}.h5"
        path.write_bytes(content)
        took, rc = _ends_with_a_clear_line([sys.executable, "-m", "console.cli", "inspect", str(path)])
        outcomes[rc] += 1
        slowest = max(slowest, took, _replay_starts_or_fails(path))
    print(f"\n{len(cases)} truncated or bit-flipped files: inspect summarised {outcomes[0]} and "
          f"refused {outcomes[2]} with one line; slowest command {slowest:.1f} s")
    assert slowest < 20  # generous for a loaded machine; the figure is printed above
