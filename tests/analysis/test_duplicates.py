"""The same session given twice (a copy, or an interrupted file and its resumption) counts once."""
import shutil

import h5py

from sessions.analysis.data import load_many
from tests.analysis.conftest import model_participant, write_participant


def test_a_copied_session_is_counted_once_with_a_note(tmp_path):
    a = tmp_path / "a.h5"
    write_participant(a, model_participant(n_trials=6))
    copy = tmp_path / "copy-of-a.h5"
    shutil.copy(a, copy)
    other = tmp_path / "b.h5"
    write_participant(other, model_participant(n_trials=6, seed=9))
    with h5py.File(a, "r") as f, h5py.File(other, "r") as g:
        assert len(f.attrs["session_id"]) == 32 and f.attrs["session_id"] != g.attrs["session_id"]
    notes = []
    parts = load_many([a, copy, other], notes=notes)
    assert [p.source.name for p in parts] == ["a.h5", "b.h5"]
    assert len(notes) == 1 and "copy-of-a.h5 is the same session as" in notes[0]


def test_the_longer_of_two_files_of_one_session_is_kept(tmp_path):
    short, long = tmp_path / "interrupted.h5", tmp_path / "resumed.h5"
    write_participant(short, model_participant(n_trials=4))
    write_participant(long, model_participant(n_trials=8))
    with h5py.File(short, "r") as f:
        sid = f.attrs["session_id"]
    with h5py.File(long, "r+") as f:
        f.attrs["session_id"] = sid  # as resume writes it
    notes = []
    parts = load_many([short, long], notes=notes)
    assert len(parts) == 1 and parts[0].source == long and len(parts[0].trials) == 8
    assert "counted once, from resumed.h5 (8 trials)" in notes[0]
