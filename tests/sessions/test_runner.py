"""The session runner with the simulated participant: protocol, file contents, control, faults."""
import threading

import numpy as np
import pytest

from core.estimator import Estimator
from core.game import TARGETS, reach_error, straightness
from hardware.source import GloveDisconnected
from sessions.config import resolve
from sessions.events import LogEntry, SessionEvent, TrialFinished
from sessions.session_file import read_session
from sessions.simulate import build_simulated

SMALL = {"protocol.blocks": 2, "protocol.trials_per_block": 3, "protocol.familiarization_s": 1.0,
         "calibration.hold_s": 0.8, "calibration.settle_s": 0.5}


def small_config(**extra):
    return resolve({**SMALL, **extra})


def run_small(tmp_path, name="s.h5", **extra):
    session = build_simulated(small_config(**extra), tmp_path / name)
    status = session.runner.run()
    return session, status, read_session(tmp_path / name)


def test_a_short_session_writes_a_complete_consistent_file(tmp_path):
    session, status, d = run_small(tmp_path)
    assert status == "completed" and d.attrs["status"] == "completed"
    trials, stream = d.tables["trials"], d.tables["stream"]
    assert d.rows("trials") == 6 and list(trials["block"]) == [0, 0, 0, 1, 1, 1]
    assert d.rows("calibration") == 16 * 80  # 16 postures x 0.8 s at 100 Hz
    assert np.isfinite(d.fixed["calibration/Phi"]).all()
    for k in range(6):  # every trial's samples are in the stream and reproduce its metrics
        rows = stream["trial"] == k
        t, x = stream["t"][rows], stream["x"][rows]
        assert trials["duration"][k] == pytest.approx(t[-1] - t[0])
        assert trials["re"][k] == pytest.approx(reach_error(t - t[0], x, trials["target"][k]))
        assert trials["sot"][k] == pytest.approx(straightness(x, trials["start"][k], trials["target"][k]))
        C, q_mean = d.fixed["calibration/C"], d.fixed["calibration/q_mean"]
        # x was computed from the glove's float64 q, and both are stored as float32: equal to
        # within the joint angles' rounding (half a float32 step) carried through C, plus x's own
        q = stream["q"][rows]
        step = 2.0**-24  # half a float32 step, relative
        tol = np.abs(q) @ np.abs(C.T) * step + np.abs(x) * step + 1e-12
        assert np.all(np.abs(x - ((q - q_mean) @ C.T + 2.5)) <= tol)
    # consecutive trials chain: each starts at the previous target, the first at the centre
    np.testing.assert_array_equal(trials["start"][0], TARGETS[2])
    np.testing.assert_array_equal(trials["start"][1:], trials["target"][:-1])
    chosen = d.tables["decisions"]["chosen"]
    np.testing.assert_array_equal(TARGETS[chosen], trials["target"])
    # the default participant starts misaligned by 90 degrees (FME sqrt 2) and learns from trial 1
    assert d.rows("truth") == 6 and d.tables["truth"]["fme"][-1] < np.sqrt(2) - 0.1
    assert "break" in set(d.tables["events"]["kind"])
    assert np.all(np.diff(stream["t"]) > 0)


def test_sessions_repeat_for_a_seed(tmp_path):
    _, _, a = run_small(tmp_path, "a.h5", **{"session.seed": 4})
    _, _, b = run_small(tmp_path, "b.h5", **{"session.seed": 4})
    _, _, c = run_small(tmp_path, "c.h5", **{"session.seed": 5})
    np.testing.assert_array_equal(a.tables["stream"]["q"], b.tables["stream"]["q"])
    np.testing.assert_array_equal(a.tables["trials"]["re"], b.tables["trials"]["re"])
    assert not np.array_equal(a.tables["trials"]["re"], c.tables["trials"]["re"])


def test_abort_from_another_thread_keeps_what_was_recorded(tmp_path):
    seen = []
    session = build_simulated(small_config(**{"protocol.trials_per_block": 50}), tmp_path / "s.h5",
                              subscribers=((SessionEvent, seen.append),))
    runner = session.runner

    def abort_after_three_trials(event):
        if event.summary.index == 2:
            threading.Timer(0.0, runner.abort).start()

    runner.subscribe(TrialFinished, abort_after_three_trials)
    assert runner.run() == "aborted"
    d = read_session(tmp_path / "s.h5")
    assert d.attrs["status"] == "aborted"
    assert 3 <= d.rows("trials") < 100
    assert "aborted" in set(d.tables["events"]["kind"])


def test_pause_holds_between_trials_until_resumed(tmp_path):
    session = build_simulated(small_config(), tmp_path / "s.h5")
    runner = session.runner
    state = {}

    def pause_once(event):
        if event.summary.index == 1 and "paused" not in state:
            runner.pause()
            state["paused"] = True

            def check_and_resume():
                snap = runner.snapshot()
                state["snapshot"] = snap
                state["trials_at_pause"] = len(runner.history)
                runner.resume()

            threading.Timer(0.3, check_and_resume).start()

    runner.subscribe(TrialFinished, pause_once)
    assert runner.run() == "completed"
    assert state["snapshot"].paused and state["snapshot"].status == "paused"
    assert state["trials_at_pause"] == 2  # no trial ran while paused
    kinds = list(read_session(tmp_path / "s.h5").tables["events"]["kind"])
    assert kinds.index("pause") < kinds.index("resume")


class FlakyGlove:
    """Wraps the simulated participant; the glove drops out once during trial ``at_trial``."""

    def __init__(self, inner, runner_ref, at_trial=3, after_samples=40):
        self.inner, self.runner_ref = inner, runner_ref
        self.at_trial, self.after = at_trial, after_samples
        self.count = None
        self.dropped = False

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def set_task(self, task):
        self.inner.set_task(task)
        if task.trial_start and len(self.runner_ref[0].history) == self.at_trial and not self.dropped:
            self.count = 0

    def read(self, timeout):
        if self.count is not None:
            self.count += 1
            if self.count > self.after:
                self.count, self.dropped = None, True
                raise GloveDisconnected("USB cable pulled")
        return self.inner.read(timeout)

    def reconnect(self):
        return None


def test_a_disconnect_interrupts_the_trial_which_is_then_repeated(tmp_path):
    session = build_simulated(small_config(), tmp_path / "s.h5")
    runner = session.runner
    flaky = FlakyGlove(session.source, [runner])
    runner.source = flaky
    assert runner.run() == "completed"
    d = read_session(tmp_path / "s.h5")
    trials = d.tables["trials"]
    assert d.rows("trials") == 7 and list(trials["interrupted"]).count(1) == 1
    k = int(np.flatnonzero(trials["interrupted"])[0])
    assert k == 3
    np.testing.assert_array_equal(trials["target"][k], trials["target"][k + 1])  # same target again
    assert (d.tables["stream"]["trial"] == 3).sum() == 40 + round(trials["duration"][k + 1] / 0.01) + 1
    kinds = list(d.tables["events"]["kind"])
    assert kinds.index("disconnect") < kinds.index("reconnect")
    assert "interrupted" in kinds


def test_calibration_redoes_the_named_posture_once(tmp_path):
    session = build_simulated(small_config(), tmp_path / "s.h5")
    inner_read = session.source.read
    state = {"posture": None, "spoiled": False}
    original_set_task = session.source.set_task

    def set_task(task):
        state["posture"] = task.posture
        original_set_task(task)

    def read(timeout):
        frame = inner_read(timeout)
        if state["posture"] == "E" and not state["spoiled"]:
            frame.q[0] = np.nan
            state["nan_sent"] = True
        return frame

    def spoil_only_first(task):
        if state.get("nan_sent") and task.posture != "E":
            state["spoiled"] = True
        set_task(task)

    session.source.set_task = spoil_only_first
    session.source.read = read
    assert session.runner.run() == "completed"
    d = read_session(tmp_path / "s.h5")
    messages = [m for k, m in zip(d.tables["events"]["kind"], d.tables["events"]["message"]) if k == "warning"]
    assert any("E" in m and "NaN" in m for m in messages)
    assert np.isfinite(d.tables["calibration"]["q"]).all()


def skipped_block_session(path):
    """A completed session of 2 blocks x 5 trials whose first block the experimenter ended
    after its second trial; its file read back."""
    session = build_simulated(small_config(**{"protocol.trials_per_block": 5}), path)
    runner = session.runner

    def skip_after_two(event):
        if event.summary.index == 1:
            runner.skip_block()

    runner.subscribe(TrialFinished, skip_after_two)
    assert runner.run() == "completed"
    return read_session(path)


def test_skip_block_moves_on_to_the_next_block_and_resume_follows_the_numbering(tmp_path):
    from sessions.resume import completed_history

    d = skipped_block_session(tmp_path / "s.h5")
    assert list(d.tables["trials"]["trial"]) == [0, 1, 5, 6, 7, 8, 9]
    assert list(d.tables["trials"]["block"]) == [0, 0, 1, 1, 1, 1, 1]
    assert [h.index for h in completed_history(d)] == [0, 1, 5, 6, 7, 8, 9]
    assert "skip" in set(d.tables["events"]["kind"])


def test_a_start_that_fails_leaves_a_file_marked_failed(tmp_path):
    from hardware.errors import GloveError
    from sessions.inspection import summarise

    session = build_simulated(small_config(), tmp_path / "s.h5")

    def no_glove():
        raise GloveError("no DK1 found on any serial port")
    session.source.start = no_glove
    with pytest.raises(GloveError):
        session.runner.run()
    d = read_session(tmp_path / "s.h5")
    assert d.attrs["status"] == "failed" and d.rows("trials") == 0
    assert "no DK1 found" in d.tables["events"]["message"][-1]
    text = "\n".join(summarise(tmp_path / "s.h5"))
    assert "status failed" in text and "can be resumed" not in text
    assert len(d.attrs["session_id"]) == 32


def test_an_abort_during_the_estimator_catch_up_ends_the_session_aborted(tmp_path):
    import time

    class SlowEstimator(Estimator):
        """Takes 0.3 s per trial, so the game finishes well before the estimates."""

        def begin(self, mapping, seed):
            pass

        def update(self, trial):
            time.sleep(0.3)
            return {"fme_mean": 0.5}

        def belief(self):
            return None

    holder = {}

    def abort_at_catch_up(event):
        if event.kind == "catch-up":
            holder["session"].runner.abort()

    session = build_simulated(small_config(), tmp_path / "s.h5", estimator=SlowEstimator(),
                              subscribers=((LogEntry, abort_at_catch_up),))
    holder["session"] = session
    assert session.runner.run() == "aborted"
    d = read_session(tmp_path / "s.h5")
    assert d.attrs["status"] == "aborted" and d.rows("trials") == 6
    assert d.rows("estimates") < 6  # it did not wait for the remaining estimates
    kinds, messages = list(d.tables["events"]["kind"]), list(d.tables["events"]["message"])
    assert kinds.count("aborted") == 1
    assert "while the estimator caught up" in messages[kinds.index("aborted")]


class _LaggingEstimator(Estimator):
    """Takes 0.2 s per trial (the game finishes well before the estimates) and records when
    it is told it may use all cores: after how many of its updates."""

    def __init__(self):
        self.updates = 0
        self.all_cores_after = []

    def begin(self, mapping, seed):
        pass

    def update(self, trial):
        import time

        time.sleep(0.2)
        self.updates += 1
        return {"fme_mean": 0.5}

    def use_all_cores(self):
        self.all_cores_after.append(self.updates)


@pytest.mark.parametrize("all_cores", [True, False])
def test_the_catch_up_at_the_end_runs_on_all_cores_only_when_asked(tmp_path, all_cores):
    """``simulate`` asks for it (the session has the process to itself), a study does not: the
    estimator is told once, when the game has ended and it still lags, and the catch-up's
    event says so; every estimate is still written."""
    estimator = _LaggingEstimator()
    session = build_simulated(small_config(), tmp_path / "s.h5", estimator=estimator,
                              all_cores_at_catch_up=all_cores)
    assert session.runner.run() == "completed"
    assert [row["fme_mean"] for row in session.runner.estimates] == [0.5] * 6
    d = read_session(tmp_path / "s.h5")
    catch_up = [m for k, m in zip(d.tables["events"]["kind"], d.tables["events"]["message"])
                if k == "catch-up"]
    assert len(catch_up) == 1
    if all_cores:
        assert len(estimator.all_cores_after) == 1 and estimator.all_cores_after[0] < 6
        assert catch_up[0].endswith("on all cores")
    else:
        assert estimator.all_cores_after == [] and not catch_up[0].endswith("on all cores")


def test_simulate_asks_for_the_catch_up_on_all_cores(tmp_path, monkeypatch):
    """The command line's session has the process to itself: its runner is built so, and its
    warm-up readies the filter's parallel kernel (which the catch-up never compiles)."""
    import sessions.runner as runner_module
    import sessions.warmup as warmup
    from console.cli import main

    readied = []
    real_ready = warmup.ready_parallel_kernel
    monkeypatch.setattr(warmup, "ready_parallel_kernel", lambda: readied.append(real_ready()))

    seen = []
    original = runner_module.SessionRunner.__init__

    def spy(self, *args, all_cores_at_catch_up=False, **kwargs):
        seen.append(all_cores_at_catch_up)
        original(self, *args, all_cores_at_catch_up=all_cores_at_catch_up, **kwargs)

    monkeypatch.setattr(runner_module.SessionRunner, "__init__", spy)
    assert main(["simulate", "--trials", "2", "--blocks", "1", "--out", str(tmp_path / "s.h5"),
                 "--quiet"]) == 0
    assert seen[-1] is True  # the session itself (the warm-up's tiny session comes first)
    assert seen[0] is False
    assert len(readied) == 1


def test_a_trial_is_reported_only_once_it_is_on_disk(tmp_path):
    """TrialFinished (the GUI's plots, the LSL marker, simulate's progress) and the estimator's
    hand-over come after the trial's flush: a kill after a trial was reported cannot lose it."""
    session = build_simulated(small_config(), tmp_path / "s.h5")
    writer = session.writer
    seen = []
    session.runner.subscribe(TrialFinished, lambda e: seen.append(
        (e.summary.index, writer._rows["trials/trial"], "trials/trial" in writer._pending)))
    assert session.runner.run() == "completed"
    # at each report, the trial's row was already written and flushed, nothing of it queued
    assert seen == [(k, k + 1, False) for k in range(6)]
