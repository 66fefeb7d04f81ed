"""Resume: an estimate for every trial, the stored preset, an explicit choice for hardware."""
import subprocess
import sys

import numpy as np
import pytest

from core.errors import SessionFileError
from sessions.config import resolve
from sessions.estimation import make_estimator
from sessions.file_lock import WriterLock
from sessions.resources import load_preset
from sessions.resume import config_of, resume_session
from sessions.session_file import read_session
from sessions.events import TrialFinished
from sessions.simulate import build_session, build_simulated

SMALL = {"protocol.blocks": 1, "protocol.trials_per_block": 12, "protocol.familiarization_s": 0.5,
         "calibration.hold_s": 0.8, "calibration.settle_s": 0.5, "estimator.particles": 100}


def aborted_after(config, path, trials, build=build_simulated):
    """Run ``config`` into ``path`` and abort it once ``trials`` trials are done."""
    holder = {}

    def listen(event):
        if event.summary.index == trials - 1:
            holder["s"].runner.abort()
    holder["s"] = build(config, path, estimator=make_estimator(config), subscribers=((TrialFinished, listen),))
    assert holder["s"].runner.run() == "aborted"
    return read_session(path)


def test_a_relative_custom_preset_is_stored_and_used_from_anywhere(tmp_path, monkeypatch):
    lab = tmp_path / "lab"
    lab.mkdir()
    src = load_preset("kamboj2024-s02")
    custom = lab / "mine.toml"
    from importlib import resources as importlib_resources

    custom.write_text(importlib_resources.files("resources").joinpath("models/kamboj2024-s02.toml")
                      .read_text("utf-8").replace("gamma = 0.00302845", "gamma = 0.25"))
    monkeypatch.chdir(lab)
    config = resolve({**SMALL, "session.model": "mine.toml"})
    old = tmp_path / "old.h5"
    before = aborted_after(config, old, 4)
    stored = config_of(before).stored_preset("mine.toml")
    assert "gamma = 0.25" in stored  # the preset as it was used, not just its name
    custom.unlink()  # the preset file is gone, and we resume from another folder
    monkeypatch.chdir(tmp_path)
    resumed_config = config_of(old)
    est = make_estimator(resumed_config)
    assert est.params.gamma == 0.25 and src.params.gamma != 0.25
    session = resume_session(old, tmp_path / "new.h5", estimator=est)
    assert session.source.preset.params.gamma == 0.25
    assert session.runner.run() == "completed"
    d = read_session(tmp_path / "new.h5")
    assert d.rows("trials") == 12
    np.testing.assert_array_equal(d.tables["estimates"]["trial"], np.arange(12))


def test_resume_refuses_a_file_still_being_written(tmp_path):
    config = resolve(SMALL)
    old = tmp_path / "old.h5"
    aborted_after(config, old, 3)
    lock = WriterLock.acquire(old)
    try:
        with pytest.raises(SessionFileError, match="being written now by pid"):
            resume_session(old, tmp_path / "new.h5", estimator=make_estimator(config))
    finally:
        lock.release()
    assert not (tmp_path / "new.h5").exists()


def test_resuming_a_glove_session_needs_an_explicit_choice(tmp_path):
    recording = tmp_path / "recording.h5"
    sim = resolve({**SMALL, "protocol.trials_per_block": 30})
    assert build_simulated(sim, recording, estimator=make_estimator(sim)).runner.run() == "completed"
    replay = resolve({**SMALL, "glove.source": "replay", "glove": {"replay": {"path": str(recording)}}})
    old = tmp_path / "old.h5"
    aborted_after(replay, old, 4, build=build_session)
    cli = [sys.executable, "-m", "console.cli", "simulate", "--resume", str(old), "--quiet"]
    proc = subprocess.run([*cli, "--out", str(tmp_path / "new.h5")], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2 and "--with-hardware" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "new.h5").exists()
    proc = subprocess.run([*cli, "--out", str(tmp_path / "new.h5"), "--with-hardware"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("completed: 12 trials") and "Traceback" not in proc.stderr
    d = read_session(tmp_path / "new.h5")
    assert d.rows("trials") == 12 and d.attrs["glove"].startswith("replay of recording.h5")
    np.testing.assert_array_equal(d.tables["estimates"]["trial"], np.arange(12))


def test_a_last_flush_cut_off_by_a_kill_is_resumed_and_damage_is_refused(tmp_path):
    """A kill that cut the last flush of /truth short (its rows never written; seen in CI as
    kill -9 landed inside a flush) leaves every earlier row whole: the resume continues after
    the 4 completed trials from the participant's state after trial 3. A flipped chunk in
    /stream (rows lost in the middle) is still refused, naming the part."""
    import h5py

    config = resolve(SMALL)
    old = tmp_path / "old.h5"
    before = aborted_after(config, old, 4)
    with h5py.File(old, "r+") as f:  # the cut flush: /truth grown by a row that was never written
        for column in ("w_hat", "fme"):
            f["truth"][column].resize(before.rows("truth") + 1, axis=0)
    cut = read_session(old)
    assert cut.problems and cut.problems == cut.tail_cuts and cut.rows("truth") == 4
    session = resume_session(old, tmp_path / "new.h5", estimator=make_estimator(config))
    np.testing.assert_array_equal(session.source.w_hat, before.tables["truth"]["w_hat"][3])
    assert session.runner.run() == "completed"
    d = read_session(tmp_path / "new.h5")
    assert d.rows("trials") == 12 and d.rows("truth") == 12 and d.problems == []
    np.testing.assert_array_equal(d.tables["truth"]["w_hat"][:4], before.tables["truth"]["w_hat"])

    with h5py.File(old, "r") as f:
        offset = f["stream/q"].id.get_chunk_info(0).byte_offset
    raw = bytearray(old.read_bytes())
    raw[offset + 100] ^= 0x55
    old.write_bytes(bytes(raw))
    with pytest.raises(SessionFileError, match=r"damaged parts a resume needs \(stream/q: rows 0-"):
        resume_session(old, tmp_path / "again.h5", estimator=make_estimator(config))
