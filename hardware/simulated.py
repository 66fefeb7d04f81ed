"""A simulated participant wearing a glove: 20 joint angles at 100 Hz with sensor noise.

- Calibration: on a posture task the hand moves to the posture from the posture library in
  ``TRANSITION_S`` (linear in joint space) and holds it with tremor (independent normal noise
  of ``tremor_rad`` per joint and sample).
- Familiarization: the hand first relaxes to the mean posture (the window centre), then moves
  freely under the HML dynamics towards random points of the window that change every
  ``WANDER_S`` seconds.
- Training: the HML model in joint space (:func:`core.model.joint_step`) plays the game; each
  trial starts with u = dq = 0, while x, q and W_hat carry over (the authors' convention).
- Breaks and idle: the hand rests where it is (tremor only).

Every sample adds glove noise (``preset.sensor_noise_rad``). On the virtual clock frames come
as fast as they are read, deterministically for a seed; with ``realtime=True`` ``read`` paces
them at 100 Hz of wall time.
"""
from __future__ import annotations

import time

import numpy as np

from core.calibration import Mapping
from core.errors import ConfigError
from core.game import WINDOW
from core.model import fme, joint_step
from core.presets import ModelPreset
from hardware.source import GloveFrame, GloveSource, Task

TRANSITION_S = 0.4  #: seconds to move between postures
WANDER_S = 1.5  #: seconds between free-movement waypoints


class SimulatedParticipant(GloveSource):
    """A virtual participant; ``postures`` maps names to 20 joint angles (rad)."""

    name = "simulated"
    label = "Simulated participant"
    has_truth = True
    session_arguments = ("preset", "postures", "seed", "realtime")
    settings_help = {"tremor_rad": "SD of the hand's tremor while holding a posture (rad)"}

    @classmethod
    def from_session(cls, table, section, config, resources):
        """The participant of preset ``session.model`` forming the configured postures."""
        postures = resources.postures()
        missing = [p for p in config["calibration.postures"] if p not in postures]
        if missing:
            raise ConfigError(f"config: 'calibration.postures' names {', '.join(missing)}, not in the "
                              f"posture library (known: {', '.join(postures)})")
        return cls.from_config(table, section, preset=resources.preset(config["session.model"]),
                               postures=postures, seed=int(config["session.seed"]),
                               realtime=bool(config["glove.realtime"]))

    def __init__(self, preset: ModelPreset, postures: dict[str, np.ndarray], seed: int,
                 realtime: bool = False, tremor_rad: float = 0.012):
        self.preset = preset
        self.postures = {k: np.asarray(v, dtype=float) for k, v in postures.items()}
        self.rng = np.random.default_rng(seed)
        self.realtime = realtime
        self.virtual_clock = not realtime
        self.tremor_rad = tremor_rad
        self.p = preset.params.as_array()
        self.dt = preset.params.dt
        self.rate_hz = 1.0 / self.dt
        first = next(iter(self.postures.values()))
        self.n_joints = len(first)
        self.q = first.copy()
        self.u = np.zeros(self.n_joints)
        self.dq = np.zeros(self.n_joints)
        self.x = np.zeros(2)
        self.w_hat: np.ndarray | None = None  #: W_hat(0) comes with the mapping (set_mapping)
        self.mapping: Mapping | None = None
        self.task = Task("idle")
        self.k = 0  # sample counter: t = k dt
        self._move_from = self.q.copy()
        self._move_to = self.q.copy()
        self._move_k = 0
        self._goal = np.array([WINDOW / 2, WINDOW / 2])
        self._goal_k = 0
        self._wall0 = None

    def describe(self) -> str:
        return f"simulated participant (model {self.preset.name})"

    def start(self) -> None:
        self._wall0 = time.monotonic() - self.k * self.dt  # a restart continues the clock

    def restore(self, seed_sequence: np.random.SeedSequence, w_hat: np.ndarray | None,
                q: np.ndarray | None, t_last: float) -> None:
        """Continue an interrupted session (before ``start``): a new random stream, the
        learner's W_hat (2 x 4) and the hand's last joint angles q (rad) when the file has them,
        and the clock just after ``t_last`` (s, the last recorded sample)."""
        self.rng = np.random.default_rng(seed_sequence)
        if w_hat is not None:
            self.w_hat = np.array(w_hat, dtype=float)
        if q is not None:
            self.q = np.array(q, dtype=float)
            self.k = int(round(t_last / self.dt)) + 1

    def set_mapping(self, mapping: Mapping) -> None:
        """The calibrated mapping; the learner starts from the preset's W_hat(0) for its W
        (unless a resumed session already restored W_hat)."""
        self.mapping = mapping
        self.x = mapping.cursor(self.q)
        if self.w_hat is None:
            self.w_hat = self.preset.w_hat0(mapping.W)

    def set_task(self, task: Task) -> None:
        previous = self.task
        self.task = task
        if task.phase == "calibration" and task.posture is not None:
            if task.posture not in self.postures:
                raise KeyError(f"the simulated participant has no posture '{task.posture}'")
            self._begin_move(self.postures[task.posture])
        elif task.phase == "familiarization" and previous.phase != "familiarization":
            if self.mapping is None:
                raise RuntimeError("familiarization needs the mapping from calibration first")
            self._begin_move(self.mapping.q_mean)
            self._goal_k = self.k + int(round(TRANSITION_S / self.dt))
        if task.trial_start or task.phase == "familiarization":
            self.u[:] = 0.0
            self.dq[:] = 0.0

    def _begin_move(self, goal):
        self._move_from = self.q.copy()
        self._move_to = np.asarray(goal, dtype=float).copy()
        self._move_k = self.k

    def _moving(self) -> bool:
        n = int(round(TRANSITION_S / self.dt))
        steps = self.k - self._move_k
        if steps >= n:
            return False
        frac = (steps + 1) / n
        self.q = self._move_from + frac * (self._move_to - self._move_from)
        if self.mapping is not None:
            self.x = self.mapping.cursor(self.q)
        return True

    def _hml_step(self, target):
        m = self.mapping
        xi = self.rng.standard_normal(2 * self.n_joints)
        joint_step(self.p, m.C, m.phi, m.W, self.x, self.w_hat, self.dq, self.u, self.q,
                   np.asarray(target, dtype=float), xi[: self.n_joints], xi[self.n_joints:])

    def _advance(self) -> np.ndarray:
        """One sample of the hand, returned as the true joint angles (without glove noise)."""
        phase = self.task.phase
        if phase == "calibration":
            if not self._moving():
                self.q = self._move_to.copy()
            return self.q + self.tremor_rad * self.rng.standard_normal(self.n_joints)
        if phase == "familiarization":
            if self._moving():
                return self.q.copy()
            if self.k >= self._goal_k:
                self._goal = self.rng.uniform(0.5, WINDOW - 0.5, size=2)
                self._goal_k = self.k + int(round(WANDER_S / self.dt))
            self._hml_step(self._goal)
            return self.q.copy()
        if phase == "training" and self.task.target is not None:
            self._hml_step(self.task.target)
            return self.q.copy()
        return self.q + 0.25 * self.tremor_rad * self.rng.standard_normal(self.n_joints)

    def read(self, timeout: float) -> GloveFrame:
        t = self.k * self.dt
        if self.realtime:
            wait = self._wall0 + t - time.monotonic()
            if wait > timeout:
                time.sleep(timeout)
                return None
            if wait > 0:
                time.sleep(wait)
        q = self._advance()
        self.k += 1
        noise = self.preset.sensor_noise_rad * self.rng.standard_normal(self.n_joints)
        return GloveFrame(t, q + noise)

    def truth(self) -> tuple[np.ndarray, float]:
        """The participant's true W_hat (2 x 4) and FME, for /truth in the session file."""
        m = self.mapping
        return self.w_hat.copy(), fme(m.C, self.w_hat, m.phi)
