"""The session protocol: calibration, familiarization, blocks of trials, breaks, pause/abort.

One :class:`SessionRunner` drives both the GUI (in a worker thread) and the headless
``simulate`` command. It pulls frames from a :class:`hardware.source.GloveSource`, maps them to
the cursor, applies the game rules, appends everything to the session file, feeds finished
trials to the estimator and asks the curriculum for the next target one trial ahead, in a
worker, so that the game never waits for planning unless the plugin is slower than a trial.

Threading: ``run`` blocks its thread; ``pause``/``resume``/``abort`` and ``snapshot`` may be
called from any other thread.
"""
from __future__ import annotations

import concurrent.futures as cf
import threading
import time
from dataclasses import dataclass, replace
from typing import Callable, Protocol

import numpy as np

from core.calibration import CalibrationSettings, Mapping, calibrate
from core.curriculum import Curriculum, Decision, PlanContext, TrialSummary, admissible, random_decision
from core.errors import CalibrationError, ConsoleError, PluginError
from core.game import CAPTURE_SAMPLES, CAPTURE_VARIANCE, TARGETS, captured, reach_error, score, straightness
from hardware.source import GloveDisconnected, GloveSource, Task
from plugins.heuristic import HeuristicCurriculum
from sessions.config import SessionConfig
from sessions.session_file import MAX_CANDIDATES, SessionWriter

START_TARGET = 2  #: the session starts with the cursor at the centre target (2.5, 2.5)
FLUSH_EVERY = 100  #: samples between flushes outside trials (1 s at 100 Hz)


class SessionAborted(ConsoleError):
    """The experimenter aborted the session; everything recorded so far is in the file."""


@dataclass(frozen=True)
class TrialData:
    """The samples of one finished trial, as the estimator receives them.
    t (T,) s; q (T, n) rad; x (T, 2) game units; start/target: centres in game units."""

    index: int
    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    start: np.ndarray
    target: np.ndarray
    interrupted: bool


class Estimator(Protocol):
    """What the runner needs of a skill estimator (the particle filter implements it)."""

    def begin(self, mapping: Mapping, seed: int) -> None: ...

    def update(self, trial: TrialData) -> dict: ...  # one /estimates row (without "trial");
    # an optional "messages" entry (strings) is logged as events of kind "estimator" instead

    def belief(self): ...  # a core.curriculum.Belief, or None

    # Optional: ``reserved_datasets(n_joints) -> {path: (dtype, shape)}`` fixed datasets the
    # writer creates up front, and ``checkpoint() -> {path: array}`` written into them after
    # every estimate (so a resumed session continues from the filter's state).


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


class SessionRunner:
    """Runs one session. ``writer`` may be None (nothing is saved, e.g. in quick tests);
    ``mapping`` skips calibration (the GUI wizard calibrates on its own);
    ``listeners`` are called from the runner thread as ``listener(kind, payload)`` with kind
    "phase", "trial", "estimate", "event", "calibration", "decision"."""

    def __init__(self, config: SessionConfig, source: GloveSource, curriculum: Curriculum,
                 writer: SessionWriter | None = None, estimator: Estimator | None = None,
                 mapping: Mapping | None = None, pause_at_breaks: bool = False,
                 auto_resume_after_reconnect: bool = True,
                 listeners: tuple[Callable[[str, object], None], ...] = ()):
        self.config = config
        self.source = source
        self.curriculum = curriculum
        self.writer = writer
        self.estimator = estimator
        self.mapping = mapping
        self._calibration_samples = None  # set by use_calibration
        self._resume_at = None  # (first trial, current target) set by continue_from
        self._estimator_state = None
        self._disconnects = 0  # counts glove losses; a posture being recorded starts again
        self.pause_at_breaks = pause_at_breaks
        self.auto_resume = auto_resume_after_reconnect
        self.listeners = list(listeners)
        self.seed = int(config["session.seed"])
        self.blocks = int(config["protocol.blocks"])
        self.per_block = int(config["protocol.trials_per_block"])
        self.history: list[TrialSummary] = []
        self.estimates: list[dict] = []
        self._lock = threading.Lock()
        self._pause = threading.Event()
        self._resume = threading.Event()
        self._abort = threading.Event()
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
        self._stream_pending = 0
        self._planner = cf.ThreadPoolExecutor(1, thread_name_prefix="curriculum")
        self._plan_gate = threading.Lock()  # one curriculum call at a time (see _plan_job)
        self._late_plan: cf.Future | None = None  # a plan that missed its deadline
        self._estimator_pool = cf.ThreadPoolExecutor(1, thread_name_prefix="estimator")
        self._estimate_futures: list[tuple[int, cf.Future]] = []

    # -- control from other threads ---------------------------------------------------------
    def pause(self) -> None:
        """Pause at the end of the running trial (immediately outside trials)."""
        self._resume.clear()
        self._pause.set()

    def resume(self) -> None:
        self._pause.clear()
        self._resume.set()

    def abort(self) -> None:
        """Stop as soon as possible; the file keeps everything recorded and says "aborted"."""
        self._abort.set()
        self._resume.set()

    def skip_block(self) -> None:
        """End the current block at the end of the running trial; training goes on with the
        next block (after the last block the session ends). Skipped trials are not run."""
        self._skip.set()

    def snapshot(self) -> Snapshot:
        now = self._t
        t0 = self._trial_t0
        return Snapshot(
            phase=self._phase, status=self._status, paused=self._pause.is_set(),
            block=self._k // self.per_block + 1,
            trial=len(self.history), trials_total=self.blocks * self.per_block,
            target=self._target, start=self._start, cursor=self._cursor, posture=self._posture,
            elapsed_in_trial=(now - t0) if t0 is not None else 0.0, message=self._message)

    # -- helpers ------------------------------------------------------------------------------
    def _notify(self, kind, payload):
        for listener in self.listeners:
            try:
                listener(kind, payload)
            except Exception as exc:  # noqa: BLE001 - a broken listener must not stop a session
                self._event("warning", f"listener failed: {type(exc).__name__}: {exc}", notify=False)

    def _event(self, kind: str, message: str, notify: bool = True) -> None:
        self._message = message
        if self.writer is not None:
            self.writer.append("events", t=[self._t], kind=[kind], message=[message])
        if notify:
            self._notify("event", (self._t, kind, message))

    def _set_phase(self, phase: str, task: Task) -> None:
        self._phase = phase
        self.source.set_task(task)
        self._notify("phase", phase)

    def _flush(self):
        if self.writer is not None:
            self.writer.flush()
        self._stream_pending = 0

    def _record_stream(self, t, q, x, trial):
        if self.writer is not None:
            self.writer.append("stream", t=t, q=q, x=x, trial=trial)

    def _read(self, timeout):
        """Next frame, honouring abort; GloveDisconnected propagates to the caller."""
        while True:
            if self._abort.is_set():
                raise SessionAborted("session aborted by the experimenter")
            frame = self.source.read(timeout)
            if frame is not None:
                self._t = frame.t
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
        self._record_stream([frame.t], frame.q[None], x[None], [-1])
        self._stream_pending += 1
        if self._stream_pending >= FLUSH_EVERY:
            self._flush()
        return frame

    def _wait_while_paused(self, timeout):
        """Hold the session while paused; a live glove's frames are still recorded."""
        if not self._pause.is_set():
            return
        self._event("pause", "session paused")
        self._status = "paused"
        self._flush()
        while not self._resume.is_set():
            if self._abort.is_set():
                raise SessionAborted("session aborted by the experimenter")
            if self.source.virtual_clock:
                self._resume.wait(0.02)
            else:
                self._loose_frame(timeout)
        self._status = "running"
        self._event("resume", "session resumed")

    def _handle_disconnect(self, exc):
        """Glove lost: record it, pause, reconnect with the source's back-off. A source that
        cannot come back (a replay played to its end: ``exc.final``) ends the session."""
        if getattr(exc, "final", False):
            raise SessionAborted(f"the glove source ended: {exc}")
        self._disconnects += 1
        paused_before = self._pause.is_set()
        self._event("disconnect", f"glove disconnected ({exc}); session paused until it is back")
        self._flush()
        self._status = "disconnected"
        self._resume.clear()
        self._pause.set()
        while True:
            if self._abort.is_set():
                raise SessionAborted("session aborted while the glove was disconnected")
            try:
                self.source.reconnect()
                break
            except GloveDisconnected as again:
                self._message = f"waiting for the glove: {again}"
                time.sleep(0.5)
        self._event("reconnect", "glove reconnected")
        self._status = "paused"
        if self.auto_resume and not paused_before:
            self.resume()

    # -- phases -------------------------------------------------------------------------------
    def run(self) -> str:
        """Run the whole session; returns the final status ("completed" or "aborted")."""
        status = "aborted"
        self._status = "running"
        self.source.start()
        try:
            if self.mapping is None:
                self._calibrate()
            elif self._calibration_samples is not None:
                self._save_calibration(*self._calibration_samples)
            self._set_mapping(self.mapping)
            if self._resume_at is None:
                self._familiarize()
            self._train()
            status = "completed"
        except SessionAborted as exc:
            self._event("aborted", str(exc))
        except Exception as exc:
            self._event("error", f"{type(exc).__name__}: {exc}")
            raise
        finally:
            self._status = status
            self._finish_estimates()
            self._planner.shutdown(wait=False, cancel_futures=True)
            self._estimator_pool.shutdown(wait=False, cancel_futures=True)
            self.source.stop()
            if self.writer is not None:
                self.writer.close(status)
            self._phase = "done"
            self._notify("phase", "done")
        return status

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

    def continue_from(self, history: list[TrialSummary], estimator_state=None) -> None:
        """Continue an interrupted session after ``history`` (its completed trials): no
        calibration (the runner must have been given the mapping) and no familiarization.
        ``estimator_state`` (the old file's SessionData) goes to ``estimator.restore`` if the
        estimator has one, after ``begin``."""
        if self.mapping is None:
            raise ValueError("continue_from needs the mapping of the interrupted session")
        self.history = list(history)
        self._estimator_state = estimator_state
        current = history[-1].target if history else START_TARGET
        self._resume_at = (history[-1].index + 1 if history else 0, current)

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
        """Write the calibration samples and the mapping to the file; tell the listeners."""
        if self.writer is not None:
            m = self.mapping
            self.writer.append("calibration", q=samples, labels=labels)
            for key, value in (("Phi", m.phi), ("W", m.W), ("C", m.C), ("q_mean", m.q_mean),
                               ("unit", m.unit), ("eigenvalues", m.eigenvalues),
                               ("explained", m.explained)):
                self.writer.write_fixed(f"calibration/{key}", value)
            self._flush()
        self._notify("calibration", self.mapping)

    def _set_mapping(self, mapping):
        self.source.set_mapping(mapping)
        if self.estimator is not None:
            self.estimator.begin(mapping, self.seed)
            restore = getattr(self.estimator, "restore", None)
            if self._estimator_state is not None and restore is not None:
                restore(self._estimator_state)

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
        self._flush()

    # -- training -----------------------------------------------------------------------------
    def _decision_seed(self, k):
        return int(np.random.SeedSequence([self.seed, 7919, k]).generate_state(1)[0])

    def _context(self, k, current, belief=None):
        m = self.mapping
        return PlanContext(trial_index=k, current=current, history=tuple(self.history),
                           seed=self._decision_seed(k), belief=belief, W=m.W, D=m.D,
                           params=getattr(self.estimator, "params", None), cursor=self._cursor)

    def _plan_job(self, future, context, belief):
        """Run the plugin in its daemon thread, one call at a time (a late earlier call is
        waited for unless this one is given up meanwhile); ``belief`` is the estimator's belief
        as a future of the estimator thread, i.e. after every trial in ``context.history``."""
        while not self._plan_gate.acquire(timeout=0.02):
            if future.cancelled():
                return
        try:
            if not future.set_running_or_notify_cancel():
                return
            t = time.perf_counter()
            try:
                if belief is not None:
                    context = replace(context, belief=belief.result())
                decision = self.curriculum.choose(context)
            except BaseException as exc:  # noqa: BLE001 - handed to _take_decision
                future.set_exception(exc)
            else:
                future.set_result((decision, (time.perf_counter() - t) * 1e3))
        finally:
            self._plan_gate.release()

    def _submit_plan(self, k, current, deferred=True):
        """Start planning trial k in a daemon thread (a hung plugin cannot keep the process
        alive) and return its future. A curriculum with ``plan_ahead = False`` is planned only
        when the trial before has ended: then this returns None and _take_decision submits."""
        if deferred and not getattr(self.curriculum, "plan_ahead", True):
            return None
        belief = None
        if self.estimator is not None and self.curriculum.uses_belief:
            belief = self._estimator_pool.submit(self.estimator.belief)
        future = cf.Future()
        threading.Thread(target=self._plan_job, args=(future, self._context(k, current), belief),
                         name=f"curriculum-trial-{k + 1}", daemon=True).start()
        return future

    def _fallback_decision(self, k, current):
        """The curriculum's configured fallback (its ``fallback`` attribute: "heuristic" or
        "random"), marked as a fallback."""
        if getattr(self.curriculum, "fallback", "random") == "heuristic":
            try:
                return replace(HeuristicCurriculum().choose(self._context(k, current)), fallback=True)
            except Exception as exc:  # noqa: BLE001 - then random, the fallback of last resort
                self._event("error", f"heuristic fallback failed for trial {k + 1} "
                            f"({type(exc).__name__}: {exc}); a random target was used")
        return random_decision(current, self._decision_seed(k), fallback=True)

    def _take_decision(self, k, current, future):
        """The decision for trial k, waiting at most the deadline; otherwise the fallback.

        While a plan that missed its deadline is still running, later plans cannot start, so
        they are given up at once instead of waiting out the deadline every trial.
        """
        deadline = self.config["protocol.decision_deadline_s"]
        t = time.perf_counter()
        if future is None:
            future = self._submit_plan(k, current, deferred=False)
        planning_ms = np.nan
        name = self.curriculum.name
        fallback = getattr(self.curriculum, "fallback", "random")
        late = self._late_plan
        try:
            if late is not None and not late.done() and future.cancel():
                raise cf.TimeoutError
            decision, planning_ms = future.result(timeout=deadline)
            if not isinstance(decision, Decision) or decision.chosen not in admissible(current):
                raise PluginError(f"returned {decision!r}, not a Decision among {admissible(current)}")
        except cf.TimeoutError:
            if future.cancelled() or future.cancel():  # never started: an earlier plan ran late
                why = "is still busy with an earlier plan that missed its deadline"
            else:
                why = f"missed the {deadline:g} s deadline"
                self._late_plan = future
            self._event("warning", f"curriculum '{name}' {why} for trial {k + 1}; "
                        f"the {fallback} fallback chose the target")
            decision = self._fallback_decision(k, current)
        except Exception as exc:  # noqa: BLE001 - a failing plugin must not end the session
            self._event("error", f"curriculum '{name}' failed for trial {k + 1} "
                        f"({type(exc).__name__}: {exc}); the {fallback} fallback chose the target")
            decision = self._fallback_decision(k, current)
        waited_ms = (time.perf_counter() - t) * 1e3
        return decision, planning_ms, waited_ms

    def _write_decision(self, k, decision, planning_ms, waited_ms):
        if self.writer is None:
            return
        n = MAX_CANDIDATES
        cand = np.full(n, -1, dtype=np.int32)
        qv = np.full(n, np.nan)
        pr = np.full(n, np.nan)
        m = len(decision.candidates)
        cand[:m] = decision.candidates
        pr[:m] = decision.probabilities
        if decision.q_values:
            qv[:m] = decision.q_values
        self.writer.append("decisions", trial=[k], chosen=[decision.chosen], candidates=cand[None],
                           q_values=qv[None], probabilities=pr[None], planning_ms=[planning_ms],
                           waited_ms=[waited_ms], fallback=[int(decision.fallback)])

    def _train(self):
        total = self.blocks * self.per_block
        k, current = self._resume_at or (0, START_TARGET)
        max_samples = int(np.ceil(self.config["protocol.max_trial_s"] / 0.01)) + 1
        future = self._submit_plan(k, current)
        breaks_done = set()
        while k < total:
            block = k // self.per_block
            if k > 0 and k % self.per_block == 0 and block not in breaks_done:
                breaks_done.add(block)  # once, even when the block's first trial is repeated
                self._block_break(block)
            self._wait_while_paused(self.config["glove.read_timeout_s"])
            decision, planning_ms, waited_ms = self._take_decision(k, current, future)
            target_idx = decision.chosen
            future = self._submit_plan(k + 1, target_idx) if k + 1 < total else None
            trial = self._run_trial(k, block, current, target_idx, max_samples)
            self._write_decision(k, decision, planning_ms, waited_ms)
            self._notify("decision", (k, decision, planning_ms, waited_ms))
            if trial.interrupted:
                # the same target again, planned from the same place
                future = self._planner.submit(lambda d=decision: (d, 0.0))
                self._flush()
                continue
            current = target_idx
            self._collect_estimates(block=False)
            k += 1
            if self._skip.is_set():
                self._skip.clear()
                next_block = (block + 1) * self.per_block
                if k < next_block:
                    self._event("skip", f"block {block + 1} ended early by the experimenter after "
                                f"{k - block * self.per_block} of {self.per_block} trials")
                    k = next_block
            self._k = k
            self._flush()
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
        self._flush()

    def _run_trial(self, k, block, start_idx, target_idx, max_samples) -> TrialData:
        target = TARGETS[target_idx]
        start = TARGETS[start_idx]
        self._target = (float(target[0]), float(target[1]))
        self._start = (float(start[0]), float(start[1]))
        self._set_phase("training", Task("training", target=self._target, trial_start=True))
        n = self.source.n_joints
        ts = np.empty(max_samples)
        qs = np.empty((max_samples, n))
        xs = np.empty((max_samples, 2))
        C = self.mapping.C
        offset = 2.5 - C @ self.mapping.q_mean
        timeout = self.config["glove.read_timeout_s"]
        interrupted = False
        got = False
        i = 0
        while i < max_samples:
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
            ts[i] = frame.t
            qs[i] = frame.q
            x = C @ frame.q + offset
            xs[i] = x
            self._cursor = (x[0], x[1])
            i += 1
            if captured(xs, i, target, CAPTURE_SAMPLES, CAPTURE_VARIANCE):
                got = True
                break
        self._trial_t0 = None
        if not interrupted:
            self._commit_trial(k, block, start, target, ts[:i], qs[:i], xs[:i], got, False)
        return TrialData(k, ts[:i].copy(), qs[:i].copy(), xs[:i].copy(), start, target, interrupted)

    def _commit_trial(self, k, block, start, target, ts, qs, xs, got, interrupted):
        if len(ts) == 0:
            return
        duration = float(ts[-1] - ts[0])
        re = reach_error(ts - ts[0], xs, target)
        sot = straightness(xs, start, target)
        sc = score(re, sot, duration)
        self._record_stream(ts, qs, xs, np.full(len(ts), k, dtype=np.int32))
        if self.writer is not None:
            self.writer.append("trials", trial=[k], block=[block], target=target[None], start=start[None],
                               t_start=[ts[0]], duration=[duration], captured=[int(got)], re=[re],
                               sot=[sot], score=[sc], interrupted=[int(interrupted)])
            truth = getattr(self.source, "truth", None)
            if truth is not None and not interrupted:
                w_hat, f = truth()
                self.writer.append("truth", w_hat=w_hat[None], fme=[f])
        if interrupted:
            return
        summary = TrialSummary(index=k, block=block, start=int(np.argmin(np.abs(TARGETS - start).sum(1))),
                               target=int(np.argmin(np.abs(TARGETS - target).sum(1))),
                               duration=duration, captured=got, re=re, sot=sot)
        with self._lock:
            self.history.append(summary)
        if self.estimator is not None:
            data = TrialData(k, ts.copy(), qs.copy(), xs.copy(), start, target, interrupted)
            self._estimate_futures.append((k, self._estimator_pool.submit(self.estimator.update, data)))
        self._notify("trial", (summary, sc))

    def _collect_estimates(self, block: bool):
        """Write the estimates that are ready (all of them when ``block``), in trial order."""
        while self._estimate_futures:
            k, fut = self._estimate_futures[0]
            if not block and not fut.done():
                break
            self._estimate_futures.pop(0)
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - the estimator must not end the session
                self._event("error", f"estimator failed on trial {k + 1}: {type(exc).__name__}: {exc}")
                continue
            messages = row.pop("messages", ())
            self.estimates.append(row)
            for message in messages:
                self._event("estimator", message)
            if self.writer is not None:
                self.writer.append("estimates", trial=[k], **{c: [v] for c, v in row.items()})
                checkpoint = getattr(self.estimator, "checkpoint", None)
                if checkpoint is not None:
                    for name, value in checkpoint().items():
                        self.writer.write_fixed(name, value)
            self._notify("estimate", (k, row))

    def _finish_estimates(self):
        try:
            self._collect_estimates(block=True)
        except Exception as exc:  # noqa: BLE001
            self._event("error", f"estimates lost at the end: {exc}")
