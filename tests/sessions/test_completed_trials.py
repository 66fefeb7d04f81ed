"""The one reader of completed trials with their samples (sessions.completed_trials), checked
on a hand-made file and on a session whose numbering jumps over a skipped block."""
from __future__ import annotations

import numpy as np

from core.game import TARGETS
from sessions.completed_trials import completed_trials
from sessions.session_file import SessionData


def trials_table(rows):
    """/trials columns from (trial, block, start, target, t_start, interrupted) rows."""
    out = {c: [] for c in ("trial", "block", "start", "target", "t_start", "duration", "captured",
                           "re", "sot", "score", "interrupted")}
    for trial, block, start, target, t_start, interrupted in rows:
        for c, v in (("trial", trial), ("block", block), ("start", TARGETS[start]),
                     ("target", TARGETS[target]), ("t_start", t_start), ("duration", 0.5),
                     ("captured", 1), ("re", 0.1 * trial), ("sot", 0.01 * trial), ("score", 7),
                     ("interrupted", interrupted)):
            out[c].append(v)
    return {c: np.array(v, dtype=float) for c, v in out.items()}


def hand_made():
    # trial 0 at t 0..0.3; trial 1 interrupted at 1.0..1.1, then completed at 2.0..2.2; the
    # block's other trials skipped, so trial 5 follows at 3.0..3.1; samples outside trials are -1
    t = np.array([-0.5, 0.0, 0.1, 0.2, 0.3, 1.0, 1.1, 2.0, 2.1, 2.2, 2.5, 3.0, 3.1])
    trial = np.array([-1, 0, 0, 0, 0, 1, 1, 1, 1, 1, -1, 5, 5])
    x = np.column_stack([t, -t])
    q = np.repeat(t[:, None], 3, axis=1)
    trials = trials_table([(0, 0, 2, 0, 0.0, 0), (1, 0, 0, 1, 1.0, 1), (1, 0, 0, 1, 2.0, 0),
                           (5, 1, 1, 3, 3.0, 0)])
    return SessionData("hand-made.h5", {}, {"trials": trials,
                                            "stream": {"t": t, "trial": trial, "x": x, "q": q}})


def test_completed_trials_take_their_own_attempt_and_the_sessions_numbering():
    got, notes = completed_trials(hand_made())
    assert notes == []
    assert [(c.k, c.order, c.row, c.block) for c in got] == [(0, 0, 0, 0), (1, 1, 2, 0), (5, 2, 3, 1)]
    np.testing.assert_array_equal(got[0].t, [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(got[1].t, [2.0, 2.1, 2.2])  # not the interrupted attempt
    np.testing.assert_array_equal(got[2].t, [3.0, 3.1])
    np.testing.assert_array_equal(got[1].x, [[2.0, -2.0], [2.1, -2.1], [2.2, -2.2]])
    assert got[2].q.shape == (2, 3) and (got[2].start, got[2].target) == (1, 3)
    assert got[2].summary().index == 5 and got[2].summary().sot == 0.05


def test_a_damaged_row_is_skipped_and_named_and_a_damaged_stream_leaves_the_rows():
    data = hand_made()
    data.tables["trials"]["re"][2] = np.nan  # a row the reader filled with NaN
    got, notes = completed_trials(data)
    assert [c.k for c in got] == [0, 5] and notes == ["/trials rows 3 are damaged and not shown"]
    del data.tables["stream"]["x"]
    got, notes = completed_trials(data)
    assert [len(c.t) for c in got] == [0, 0]
    assert "the trajectories cannot be read (/stream is damaged)" in notes
    del data.tables["trials"]["score"]
    assert completed_trials(data) == ([], ["no trial can be shown: /trials score cannot be read"])
    assert completed_trials(data, samples=False)[0] == []


def test_analysis_reads_a_skipped_blocks_trials_with_their_own_samples(tmp_path):
    from sessions.analysis.data import load_session
    from tests.sessions.test_runner import skipped_block_session

    d = skipped_block_session(tmp_path / "s.h5")
    stream = d.tables["stream"]
    p = load_session(tmp_path / "s.h5")
    numbers = [int(k) for k in d.tables["trials"]["trial"]]
    assert numbers == [0, 1, 5, 6, 7, 8, 9] and len(p.trials) == 7
    for trial, k in zip(p.trials, numbers):
        mine = stream["trial"] == k
        assert len(trial.t) == mine.sum() > 0  # trial 5's samples, not those of "trial 2"
        np.testing.assert_array_equal(trial.x, stream["x"][mine])
