"""Shared fixtures: the real participant's data and small synthetic mappings."""
from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hardware.lsl_config import write_machine_config

# Every LSL outlet, inlet and resolver of the tests (and of their subprocesses) stays on this
# machine: the machine-scope configuration is in force before anything can import pylsl.
write_machine_config()

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "kamboj2024_subject01.mat"


ROOT = Path(__file__).resolve().parents[1]
GIT_STATUS = pytest.StashKey[str]()


def git_status() -> str | None:
    """``git status --porcelain`` of the checkout (None outside a git checkout)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout


def pytest_sessionstart(session):
    session.config.stash[GIT_STATUS] = git_status()
    # A suite started as a background job of a non-interactive shell inherits SIGINT ignored, and
    # so would every subprocess it starts (an ignored signal survives exec): the tests that stop
    # a command with Ctrl-C would hang. Python's own handler is not inherited; the children get
    # the default action and install their KeyboardInterrupt as usual.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_sessionfinish(session, exitstatus):
    """The whole suite leaves the repository as it found it: no test writes into the checkout."""
    before = session.config.stash.get(GIT_STATUS, None)
    after = git_status()
    if before is not None and after != before:
        changed = sorted(set(after.splitlines()) ^ set(before.splitlines()))
        session.config.get_terminal_writer().line(
            "FAILED: the tests changed the repository (git status): " + "; ".join(changed), red=True)
        session.exitstatus = 1


@pytest.fixture(autouse=True, scope="session")
def _log_folder(tmp_path_factory):
    """The console's log file goes into a temporary folder, never into the real home (and the
    subprocesses the tests start inherit it)."""
    from console.log_file import LOG_DIR_ENV

    os.environ[LOG_DIR_ENV] = str(tmp_path_factory.mktemp("logs"))
    yield


def trials_written(path) -> int:
    """Trials a running writer's session file holds so far; 0 before it exists or can be read
    (the writer creates the file, then switches it to SWMR mode)."""
    from core.errors import SessionFileError
    from sessions.session_file import read_session

    try:
        return read_session(path).rows("trials") if Path(path).exists() else 0
    except SessionFileError:
        return 0


@contextlib.contextmanager
def small_disk(folder: Path, mib: int):
    """A ``mib`` MiB tmpfs mounted at ``folder`` for the block's duration: a disk that really
    fills up. Skips loudly where it cannot be mounted (not root, no mount command)."""
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip(f"LOUD SKIP: a full-disk test mounts a {mib} MiB tmpfs and cannot here "
                    "(not root, or no mount command)")
    folder.mkdir(exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={mib}m", "tmpfs", str(folder)],
                             capture_output=True, text=True)
    if mounted.returncode:
        pytest.skip(f"LOUD SKIP: mounting a tmpfs failed ({mounted.stderr.strip()})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], capture_output=True)


@pytest.fixture(scope="session")
def real_session():
    """The public Kamboj 2024 participant (skips when ../shared/data is absent)."""
    if not DATA.exists():
        pytest.skip(f"real data not found at {DATA} (the shared/ folder beside the checkout)")
    import scipy.io as sio

    return sio.loadmat(DATA, squeeze_me=True, struct_as_record=False)["data_save"]


def orthogonal_phi(n: int, seed: int = 0, norms=(1.5, 2.0, 2.5, 3.0)) -> np.ndarray:
    """A 4 x n Phi with orthogonal rows of the given norms."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, 4)))
    return q.T * np.asarray(norms)[:, None]


@pytest.fixture
def synthetic_mapping():
    """(C, Phi, W) for 20 joints with C = W Phi exactly."""
    phi = orthogonal_phi(20)
    W = np.array([[-0.9, -0.2, 0.03, 0.02], [-0.07, 0.93, 0.05, 0.04]])
    return W @ phi, phi, W
