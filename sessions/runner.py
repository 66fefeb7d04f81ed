"""The session protocol: calibration, familiarization, blocks of trials, breaks, pause/abort.

One :class:`SessionRunner` drives both the GUI (in a worker thread) and the headless
``simulate`` command. It pulls frames from a :class:`hardware.source.GloveSource`, maps them to
the cursor and applies the game rules; its parts do the rest: the
:class:`sessions.recorder.Recorder` appends everything to the session file, the
:class:`sessions.estimate_pipeline.EstimatePipeline` feeds finished trials to the estimator,
and the :class:`sessions.decision_scheduler.DecisionScheduler` asks the curriculum for the next
target one trial ahead, so that the game never waits for planning unless the plugin is slower
than a trial.

Threading: ``run`` blocks its thread; ``pause``/``resume``/``abort`` and ``snapshot`` may be
called from any other thread.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, TypeVar

import numpy as np

from core.calibration import CalibrationSettings, Mapping, calibrate
from core.curriculum import Curriculum, PlanContext, TrialSummary
from core.errors import CalibrationError, SessionAborted
from core.estimator import Estimator, TrialData
from core.game import CAPTURE_VARIANCE, TARGETS, capture_samples, captured, reach_error, score, straightness
from hardware.source import GloveDisconnected, GloveSource, Task
from sessions.config import SessionConfig
from sessions.decision_scheduler import DecisionScheduler
from sessions.estimate_pipeline import EstimatePipeline
from sessions.events import (Calibrated, DecisionMade, EstimateReady, EventBus, GloveState, LogEntry,
                             PhaseChanged, SessionEvent, TrialFinished)
from sessions.recorder import Recorder
from sessions.session_file import DiskFullError, SessionWriter, recorded

START_TARGET = 2  #: the session starts with the cursor at the centre target (2.5, 2.5)
E = TypeVar("E", bound=SessionEvent)

__all__ = ["SessionRunner", "Snapshot", "ResumePoint", "SessionAborted", "TrialData", "Estimator",
           "START_TARGET"]


@dataclass(frozen=True)
class ResumePoint:
    """Where an interrupted session continues: its mapping (no calibration), its completed
    trials (no familiarization; training goes on after the last one) and the old file's
    SessionData, from which the estimator restores its checkpoint."""

    mapping: Mapping
    history: tuple[TrialSummary, ...]
    estimator_state: object = None


@dataclass(frozen=True)
class Snapshot:
    """The runner's state for the GUI. ``trial`` counts finished training trials."""

    phase: str
    status: str
    paused: bool
    block: int
    trial: int
    trials_total: int
    target: tuple | None
    start: tuple | None
    cursor: tuple | None
    posture: str | None
    elapsed_in_trial: float
    message: str
    estimates_behind: int = 0  #: finished trials the estimator has not delivered yet


class SessionRunner:
    """Runs one session. ``writer`` may be None (nothing is saved, e.g. in quick tests);
    ``mapping`` skips calibration (the GUI wizard calibrates on its own); ``resume`` continues
    an interrupted session (:class:`ResumePoint`; its mapping is used);
    ``subscribers`` are (event type, callback) pairs, as for :meth:`subscribe`;
    ``all_cores_at_catch_up``: a session with the process to itself lets the estimator use
    all cores while the session waits for it at the end
    (:class:`sessions.estimate_pipeline.EstimatePipeline`)."""

    def __init__(self, config: SessionConfig, source: GloveSource, curriculum: Curriculum,
                 writer: SessionWriter | None = None, estimator: Estimator | None = None,
                 mapping: Mapping | None = None, pause_at_breaks: bool = False,
                 auto_resume_after_reconnect: bool = True, resume: ResumePoint | None = None,
                 subscribers: Iterable[tuple[type[SessionEvent], Callable]] = (),
                 all_cores_at_catch_up: bool = False):
        self.config = config
        self.source = source
        self.writer = writer
        self.recorder = Recorder(writer)
        self.estimator = estimator
        self.mapping = resume.mapping if resume is not None else mapping
        self._calibration_samples = None  # set by use_calibration
        self._resume_point = resume
        self._disconnects = 0  # counts glove losses; a posture being recorded starts again
        self.pause_at_breaks = pause_at_breaks
        self.auto_resume = auto_resume_after_reconnect
        self._bus = EventBus(lambda message: self._event("warning", message, notify=False))
        for kind, callback in subscribers:
            self._bus.subscribe(kind, callback)
        self.seed = int(config["session.seed"])
        self.blocks = int(config["protocol.blocks"])
        self.per_block = int(config["protocol.trials_per_block"])
        self.history: list[TrialSummary] = list(resume.history) if resume is not None else []
        self._lock = threading.Lock()
        self._pause = threading.Event()
        self._resumed = threading.Event()
        self._abort = threading.Event()
        self._abort_reason = "session aborted by the experimenter"
        self.stop_reason = ""  # why a session ended "interrupted" (a full disk)
        self._mapping_saved = resume is not None  # /calibration holds the mapping (resumable)
        self._skip = threading.Event()
        self._k = 0  # index of the training trial running or next
        self._phase = "idle"
        self._status = "ready"
        self._message = ""
        self._posture = None
        self._target = None
        self._start = None
        self._cursor = None
        self._trial_t0 = None
        self._t = 0.0
        self._t_wall = None  # time.monotonic() when the frame at self._t was read
        # on the wall clock the estimator and the planner yield the CPU to the game's threads;
        # on a virtual clock nothing waits for a frame (sessions/thread_priority.py)
        background = not source.virtual_clock
        self.pipeline = EstimatePipeline(estimator, self.recorder, self._event,
                                         lambda k, row: self._bus.publish(EstimateReady(k, row)),
                                         background=background, all_cores_at_catch_up=all_cores_at_catch_up)
        self.decisions = DecisionScheduler(curriculum, config["protocol.decision_deadline_s"],
                                           self._context, self.pipeline.belief, self._event,
                                           self._check_abort, background=background)

    # -- control from other threads ---------------------------------------------------------
    def pause(self) -> None:
        """Pause at the end of the running trial (immediately outside trials)."""
        self._resumed.clear()
        self._pause.set()

    def resume(self) -> None:
        self._pause.clear()
        self._resumed.set()

    def abort(self, reason: str = "session aborted by the experimenter",
              wait_for_estimates: bool = True) -> None:
        """Stop as soon as possible (within a frame or 0.1 s of any wait); the file keeps
        everything recorded and says "aborted", with ``reason`` as the aborted event's message.
        The estimator still catches up with the trials done (the GUI shows its progress and can
        cut it short, :meth:`stop_estimating`) unless ``wait_for_estimates`` is False, as for
        Ctrl-C on the command line: then the estimates not delivered yet are given up at once."""
        self._abort_reason = reason
        if not wait_for_estimates:
            self.pipeline.stop()
        self._abort.set()
        self._resumed.set()

    def skip_block(self) -> None:
        """End the current block at the end of the running trial; training goes on with the
        next block. Skipped trials are not run. Skipping in the last block ends the session
        "aborted" (not completed: it can be resumed to run the rest)."""
        self._skip.set()

    def stop_estimating(self) -> None:
        """Cut the estimator's catch-up short at the end of a session (the filter may lag many
        trials): the estimates written so far stay, the others are given up and an event of
        kind "estimator" says after which trial the estimates stop."""
        self.pipeline.stop()

    @property
    def plan_running_late(self) -> bool:
        """True while a curriculum call that missed its deadline still runs: until it returns,
        later plans cannot start, and their trials get the fallback
        (:meth:`sessions.decision_scheduler.DecisionScheduler.take`)."""
        return self.decisions.running_late

    @property
    def curriculum(self) -> Curriculum:
        """The curriculum plugin that decides (set it before ``run``)."""
        return self.decisions.curriculum

    @curriculum.setter
    def curriculum(self, curriculum: Curriculum) -> None:
        self.decisions.curriculum = curriculum

    @property
    def estimates(self) -> list[dict]:
        """The /estimates rows written so far."""
        return self.pipeline.estimates

    def snapshot(self) -> Snapshot:
        now = self._t
        t0 = self._trial_t0
        return Snapshot(
            phase=self._phase, status=self._status, paused=self._pause.is_set(),
            block=self._k // self.per_block + 1,
            trial=len(self.history), trials_total=self.blocks * self.per_block,
            target=self._target, start=self._start, cursor=self._cursor, posture=self._posture,
            elapsed_in_trial=(now - t0) if t0 is not None else 0.0, message=self._message,
            estimates_behind=self.pipeline.behind)

    def subscribe(self, kind: type[E], callback: Callable[[E], None]) -> Callable[[], None]:
        """Call ``callback(event)`` in the runner's thread for every event of type ``kind``
        (a :class:`sessions.events.SessionEvent` subclass; SessionEvent itself: all of them);
        returns a function that ends the subscription. A callback that raises is logged as a
        warning and the session goes on."""
        return self._bus.subscribe(kind, callback)

    # -- helpers ------------------------------------------------------------------------------

    def _now(self) -> float:
        """Session time now (s, the frames' clock): the last frame's time, plus the wall time
        since it was read when the source runs in real time (while the glove is lost no frame
        comes, and events must still carry the time they happened)."""
        if self.source.virtual_clock or self._t_wall is None:
            return self._t
        return self._t + (time.monotonic() - self._t_wall)

    def _event(self, kind: str, message: str, notify: bool = True) -> None:
        self._message = message
        t = self._now()
        self.recorder.event(t, kind, message)
        if notify:
            self._bus.publish(LogEntry(t, kind, message))

    def _set_phase(self, phase: str, task: Task) -> None:
        self._phase = phase
        self.source.set_task(task)
        self._bus.publish(PhaseChanged(phase))

    def _check_abort(self) -> None:
        if self._abort.is_set():
            raise SessionAborted(self._abort_reason)

    def _read(self, timeout):
        """Next frame, honouring abort; GloveDisconnected propagates to the caller."""
        while True:
            self._check_abort()
            frame = self.source.read(timeout)
            if frame is not None:
                self._t, self._t_wall = frame.t, time.monotonic()
                return frame

    def _loose_frame(self, timeout):
        """A frame outside trials: recorded to the stream with trial = -1. A disconnect is
        handled here (pause, reconnect) and reading goes on afterwards."""
        while True:
            try:
                frame = self._read(timeout)
                break
            except GloveDisconnected as exc:
                self._handle_disconnect(exc)
        x = self.mapping.cursor(frame.q) if self.mapping is not None else np.full(2, np.nan)
        self._cursor = (float(x[0]), float(x[1]))
        self.recorder.loose_sample(frame.t, frame.q, x)
        return frame

    def _wait_while_paused(self, timeout):
        """Hold the session while paused; a live glove's frames are still recorded."""
        if not self._pause.is_set():
            return
        self._event("pause", "session paused")
        self._status = "paused"
        self.recorder.flush()
        while not self._resumed.is_set():
            if self._abort.is_set():
                raise SessionAborted(self._abort_reason)
            self.pipeline.collect(block=False)  # e.g. the block's last trial, during a break
            if self.source.virtual_clock:
                self._resumed.wait(0.02)
            else:
                self._loose_frame(timeout)
        if self._abort.is_set():  # abort wakes the wait too: stop here, no new trial
            raise SessionAborted(f"{self._abort_reason} while paused")
        self._status = "running"
        self._event("resume", "session resumed")

    def _handle_disconnect(self, exc):
        """Glove lost: record it and reconnect with the source's back-off; the session is on
        hold meanwhile (status "disconnected"). Afterwards it goes on ("running"), unless the
        experimenter asked for a pause meanwhile or before, or auto-resume is off: then the
        pause takes effect before the next trial and Resume continues. A source that cannot
        come back (a replay played to its end: ``exc.final``) ends the session."""
        if exc.final:
            raise SessionAborted(f"the glove source ended: {exc}")
        self._disconnects += 1
        self._event("disconnect", f"glove disconnected ({exc}); waiting for it to come back")
        self._bus.publish(GloveState(False, str(exc)))
        self.recorder.flush()
        status, self._status = self._status, "disconnected"
        while True:
            if self._abort.is_set():
                raise SessionAborted("session aborted while the glove was disconnected")
            try:
                self.source.reconnect()
                break
            except GloveDisconnected as again:
                self._message = f"waiting for the glove: {again}"
                time.sleep(0.5)
        if not self.auto_resume:
            self.pause()
        self._status = status
        held = " (paused: click Resume to go on)" if self._pause.is_set() else "; the session goes on"
        self._event("reconnect", f"glove reconnected: {self.source.describe()}" + held)
        self._bus.publish(GloveState(True, self.source.describe()))

    # -- phases -------------------------------------------------------------------------------
    def run(self) -> str:
        """Run the whole session; returns the final status ("completed" or "aborted")."""
        status = "aborted"
        self._status = "running"
        try:
            self.source.start()
            # provenance once connected (device id, port, mode, parser of a DK1)
            self._event("glove", f"glove: {self.source.describe()}")
            self._bus.publish(GloveState(True, self.source.describe()))
            if self.mapping is None:
                self._calibrate()
            elif self._calibration_samples is not None:
                self._save_calibration(*self._calibration_samples)
            self._set_mapping(self.mapping)
            if self._resume_point is None:
                self._familiarize()
            self._train()
            status = "completed"
        except SessionAborted as exc:
            self._event("aborted", str(exc))
        except DiskFullError as exc:
            status = "interrupted"
            self.stop_reason = str(exc)
            self._event("disk-full", str(exc))
        except Exception as exc:
            # resumable once the mapping is in the file; before that the start failed
            status = "interrupted" if self._mapping_saved else "failed"
            self._event("error", f"{type(exc).__name__}: {exc}")
            raise
        finally:
            self._status = "finishing"  # while the estimator catches up
            self.pipeline.finish()
            if status == "completed" and self._abort.is_set():  # e.g. Ctrl-C during the catch-up
                status = "aborted"
                self._event("aborted", f"{self._abort_reason} while the estimator caught up")
            self._status = status
            self.pipeline.shutdown()
            self.decisions.shutdown()
            self.source.stop()
            self.recorder.close(status, {"glove": self._describe_glove()})
            self._phase = "done"
            self._bus.publish(PhaseChanged("done"))
        return status

    def _describe_glove(self) -> str:
        try:
            return self.source.describe()
        except Exception as exc:  # noqa: BLE001 - provenance must not stop the file's closing
            return f"(description failed: {exc})"

    def _record_posture(self, name, timeout):
        self._posture = name
        self._set_phase("calibration", Task("calibration", posture=name))
        settle = self.config["calibration.settle_s"]
        hold = self.config["calibration.hold_s"]
        t0 = None
        samples = []
        losses = self._disconnects
        while True:
            frame = self._loose_frame(timeout)
            if self._disconnects != losses:  # the glove was lost meanwhile: form it again
                losses, t0, samples = self._disconnects, None, []
                self.source.set_task(Task("calibration", posture=name))
            t0 = frame.t if t0 is None else t0
            if frame.t - t0 >= settle + hold - 1e-9:
                break
            if frame.t - t0 >= settle - 1e-9:
                samples.append(frame.q)
        return np.array(samples)

    def calibration_settings(self) -> CalibrationSettings:
        """The configured acceptance limits of a calibration."""
        return CalibrationSettings(min_samples=self.config["calibration.min_samples"],
                                   hold_tol_rad=self.config["calibration.hold_tol_rad"])

    def use_calibration(self, samples: np.ndarray, labels) -> Mapping:
        """Calibrate from posture samples recorded outside the runner, before ``run``.

        The GUI's wizard records posture by posture so that the experimenter can redo single
        postures; this computes the mapping with the session's settings (raising
        :class:`CalibrationError` naming the postures to redo), makes ``run`` use it, and has
        ``run`` write the samples and the mapping to /calibration like its own calibration.
        """
        self.mapping = calibrate(samples, labels, self.calibration_settings())
        self._calibration_samples = (np.asarray(samples), list(labels))
        return self.mapping

    def _calibrate(self):
        names = list(self.config["calibration.postures"])
        settings = self.calibration_settings()
        timeout = self.config["glove.read_timeout_s"]
        recorded = {}
        redo = names
        for attempt in range(2):
            for name in redo:
                recorded[name] = self._record_posture(name, timeout)
            samples = np.vstack([recorded[n] for n in names])
            labels = [n for n in names for _ in range(len(recorded[n]))]
            try:
                self.mapping = calibrate(samples, labels, settings)
                break
            except CalibrationError as exc:
                self._event("warning", f"calibration: {exc}")
                if attempt == 1 or not exc.postures:
                    raise
                redo = list(exc.postures)
        self._posture = None
        self._save_calibration(samples, labels)

    def _save_calibration(self, samples, labels):
        """Write the calibration samples and the mapping to the file; tell the subscribers."""
        self.recorder.calibration(samples, labels, self.mapping)
        self._mapping_saved = True
        self._bus.publish(Calibrated(self.mapping))

    def _set_mapping(self, mapping):
        self.source.set_mapping(mapping)
        resume = self._resume_point
        self.pipeline.begin(mapping, self.seed, len(self.history),
                            resume.estimator_state if resume is not None else None)

    def _familiarize(self):
        self._set_phase("familiarization", Task("familiarization"))
        duration = self.config["protocol.familiarization_s"]
        timeout = self.config["glove.read_timeout_s"]
        t0 = None
        while duration > 0:
            frame = self._loose_frame(timeout)
            t0 = frame.t if t0 is None else t0
            if frame.t - t0 >= duration - 1e-9:
                break
        self.recorder.flush()

    # -- training -----------------------------------------------------------------------------
    def _decision_seed(self, k):
        return int(np.random.SeedSequence([self.seed, 7919, k]).generate_state(1)[0])

    def _context(self, k: int, current: int) -> PlanContext:
        """What the curriculum knows when it plans trial k (the belief is added in its thread)."""
        m = self.mapping
        return PlanContext(trial_index=k, current=current, history=tuple(self.history),
                           seed=self._decision_seed(k), belief=None, W=m.W, D=m.D,
                           params=self.estimator.params if self.estimator is not None else None,
                           cursor=self._cursor)

    def _train(self):
        total = self.blocks * self.per_block
        k, current = 0, START_TARGET
        if self._resume_point is not None and self.history:
            k, current = self.history[-1].index + 1, self.history[-1].target
        future = self.decisions.submit(k, current)
        planned_beside_s = 0.0  # virtual clock: glove s of the trial the next plan runs beside
        breaks_done = set()
        while k < total:
            block = k // self.per_block
            if k > 0 and k % self.per_block == 0 and block not in breaks_done:
                breaks_done.add(block)  # once, even when the block's first trial is repeated
                self._block_break(block)
            self._wait_while_paused(self.config["glove.read_timeout_s"])
            decision, planning_ms, waited_ms = self.decisions.take(k, current, future, planned_beside_s)
            target_idx = decision.chosen
            future = self.decisions.submit(k + 1, target_idx) if k + 1 < total else None
            trial, finished = self._run_trial(k, block, current, target_idx)
            if self.source.virtual_clock and len(trial.t):
                planned_beside_s = float(trial.t[-1] - trial.t[0])
            self.recorder.decision(k, decision, planning_ms, waited_ms)
            if trial.interrupted:
                # the same target again, planned from the same place
                future = self.decisions.repeat(decision)
                self.recorder.flush()
                self._bus.publish(DecisionMade(k, decision, planning_ms, waited_ms))
                continue
            current = target_idx
            self.pipeline.collect(block=False)
            self.recorder.flush()
            # only now, with the trial on disk, do the estimator and the views get it: they
            # compete with this thread for the GIL and the cores, and a flush racing them took
            # 10 to 23 ms beside a busy loop instead of 3, while the game waited for its frames
            if self.estimator is not None:
                self.pipeline.submit(trial)
            self._bus.publish(finished)
            self._bus.publish(DecisionMade(k, decision, planning_ms, waited_ms))
            k += 1
            if self._skip.is_set():
                self._skip.clear()
                next_block = (block + 1) * self.per_block
                if k < next_block:
                    self._event("skip", f"block {block + 1} ended early by the experimenter after "
                                f"{k - block * self.per_block} of {self.per_block} trials")
                    if next_block >= total:  # the last block: the session was not completed
                        raise SessionAborted(f"the session was ended early in its last block, "
                                             f"after {len(self.history)} of {total} trials")
                    k = next_block
            self._k = k
        self._set_phase("idle", Task("idle"))

    def _block_break(self, block):
        self._set_phase("break", Task("break"))
        self._event("break", f"break before block {block + 1}")
        pause_s = self.config["protocol.block_break_s"]
        timeout = self.config["glove.read_timeout_s"]
        if pause_s > 0:
            t0 = None
            while True:
                frame = self._loose_frame(timeout)
                t0 = frame.t if t0 is None else t0
                if frame.t - t0 >= pause_s:
                    break
        if self.pause_at_breaks:
            self.pause()
        self.recorder.flush()

    def _run_trial(self, k, block, start_idx, target_idx) -> tuple[TrialData, TrialFinished | None]:
        """Trial k from target start_idx to target_idx: until the capture rule holds or
        ``protocol.max_trial_s`` of glove time (the frames' clock, whatever its rate) have
        passed since the trial's first frame (to within half a frame at the glove's rate).
        Returns the trial and its news for once it is on disk (None when interrupted)."""
        target = TARGETS[target_idx]
        start = TARGETS[start_idx]
        self._target = (float(target[0]), float(target[1]))
        self._start = (float(start[0]), float(start[1]))
        self._set_phase("training", Task("training", target=self._target, trial_start=True))
        n = self.source.n_joints
        limit_s = self.config["protocol.max_trial_s"] - 0.5 / self.source.rate_hz
        window = capture_samples(self.source.rate_hz)  # 0.15 s of this glove's frames
        size = int(np.ceil(self.config["protocol.max_trial_s"] * self.source.rate_hz * 1.25)) + 16
        ts = np.empty(size)
        qs = np.empty((size, n))
        xs = np.empty((size, 2))
        C = self.mapping.C
        offset = 2.5 - C @ self.mapping.q_mean
        timeout = self.config["glove.read_timeout_s"]
        interrupted = False
        got = False
        i = 0
        while True:
            try:
                frame = self._read(timeout)
            except GloveDisconnected as exc:
                interrupted = True
                self._event("interrupted", f"trial {k + 1} interrupted: glove disconnected")
                self._commit_trial(k, block, start, target, ts[:i], qs[:i], xs[:i], False, True)
                self._handle_disconnect(exc)
                break
            if i == 0:
                self._trial_t0 = frame.t
            if i == len(ts):  # a glove faster than its nominal rate
                ts, qs, xs = (np.concatenate([a, np.empty_like(a)]) for a in (ts, qs, xs))
            ts[i] = frame.t
            qs[i] = frame.q
            x = C @ frame.q + offset
            xs[i] = x
            self._cursor = (x[0], x[1])
            i += 1
            if captured(xs, i, target, window, CAPTURE_VARIANCE):
                got = True
                break
            if frame.t - ts[0] >= limit_s:
                break
        self._trial_t0 = None
        finished = None
        if not interrupted:
            finished = self._commit_trial(k, block, start, target, ts[:i], qs[:i], xs[:i], got, False)
        return TrialData(k, ts[:i].copy(), qs[:i].copy(), xs[:i].copy(), start, target, interrupted), finished

    def _commit_trial(self, k, block, start, target, ts, qs, xs, got, interrupted) -> TrialFinished | None:
        """Queue the trial's rows (and the truth) for the file and add it to the history;
        returns its news, which _train publishes once the trial is on disk (None when the
        trial was interrupted or has no samples)."""
        if len(ts) == 0:
            return None
        # the trial's buffers (views) in place as the file stores them: the reach error, the
        # filter and the returned TrialData then see exactly the file's samples
        qs[...], xs[...] = recorded(qs), recorded(xs)
        duration = float(ts[-1] - ts[0])
        re = reach_error(ts - ts[0], xs, target)
        sot = straightness(xs, start, target)
        sc = score(re, sot, duration)
        self.recorder.trial(k, block, start, target, ts, qs, xs, got, interrupted, re, sot, sc)
        if interrupted:
            return None
        true_w_hat = true_fme = None
        if self.source.has_truth:
            true_w_hat, true_fme = self.source.truth()
            self.recorder.truth(true_w_hat, true_fme)
        summary = TrialSummary(index=k, block=block, start=int(np.argmin(np.abs(TARGETS - start).sum(1))),
                               target=int(np.argmin(np.abs(TARGETS - target).sum(1))),
                               duration=duration, captured=got, re=re, sot=sot)
        with self._lock:
            self.history.append(summary)
        return TrialFinished(summary, int(sc), true_w_hat, true_fme)
