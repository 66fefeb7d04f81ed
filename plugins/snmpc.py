"""The stochastic nonlinear MPC curriculum of the paper (Sec. 3.3.2, the "SNMPC" group).

For each admissible next target v the planner estimates

    Q(v) = V_1(v) + E[V*_{P-1}]  =  min over the P-step target sequences that start with v of
           E[ sum_{i<P} l_i + beta_P l_P ],   l = beta_W ||W_hat - W||_2 + beta_RE RE + beta_SoT SoT,

by Monte Carlo: ``samples`` draws of the learner's state from the belief, each rolled through
every one of the 3**P sequences with the HML model (:func:`core.planning.tree_costs`; common
random numbers across branches). The next target is drawn from ``softmin_tau(Q)``.

Where the samples come from:

- with an estimator's belief (``context.belief``, a particle cloud over W_hat): ``samples``
  particles drawn by systematic resampling with the particle weights; a co-adapted filter's
  belief also carries each particle's HML parameters (``Belief.params``), and then every sample
  is rolled out with the parameters of the particle its W_hat came from (parameters and W_hat
  drawn jointly), unless the ``model`` setting names the planner's model;
- without one (no estimator configured, or the filter not yet available): an open-loop belief
  the plugin keeps itself -- ``samples`` copies of the planner model's initial W_hat, each
  rolled by the model through the targets of every finished trial (seeded by the trial index,
  so it repeats), i.e. the model's own prediction of the learner given the curriculum so far.

The cursor starts at the observed ``context.cursor``. Planning ahead: when the runner asks
while the trial before is still running (``context.history`` ends before
``context.trial_index - 1``), that trial's target (``context.current``) is known, so every
sample is first rolled through it -- the planner predicts the belief at the end of the running
trial and chooses the target after it, ready when the capture happens.

Settings (``[curriculum.settings]``), defaults in :data:`SPEC`:

- ``horizon`` P (1..8), ``samples`` M, ``tau`` (cost units; 0 = greedy);
- ``beta_W``, ``beta_RE``, ``beta_SoT``, ``beta_P``: cost weights. The paper does not publish
  its values; ``beta_W = 100`` expresses the skill error in percent of ||W||_2 for the
  calibrations here (||W||_2 = 1), which makes tau = 0.2 a fifth of a percentage point: a
  choice, not uniform noise. RE and SoT weigh 0 by default: they reward easy movements now,
  against learning (benchmarks/curriculum_study.py compares settings);
- ``skill_error``: "w" (the paper's ||W_tilde||_2) or "fme" (||W_tilde Phi||_2 / ||C||_2);
- ``model``: the planner's model preset (packaged name or .toml path). Unset, the planner
  uses the estimator's model (``context.params``) and else the ``default`` preset; set, it
  overrides the estimator's (a planner deliberately given another model, as in the paper's
  robustness study). Its initial W_hat starts the open-loop belief;
- ``rollout_max_s``: a simulated trial that has not captured by then ends there (s);
- ``plan_ahead`` (default true): false asks the runner to plan only when the trial before has
  ended, on its result (the paper's mode; the game then waits for the planner);
- ``fallback``: "heuristic" or "random", what the runner uses if the planner is late or fails.
"""
from __future__ import annotations

import threading
import tomllib
from importlib import resources as importlib_resources
from pathlib import Path

import numpy as np

from core.curriculum import Curriculum, Decision, PlanContext, admissible
from core.errors import PluginError
from core.game import TARGETS
from core.model import DT, fme_synergy
from core.planning import N_BRANCH, propagate, q_values, re_index, softmin, tree_costs
from core.presets import ModelPreset, parse_preset
from core.settings import Setting, setting_error, validate_table

SPEC = {
    "horizon": Setting("int", 4, 1, 8, help="P, trials planned ahead"),
    "samples": Setting("int", 16, 1, 100_000, help="M, Monte Carlo samples per sequence"),
    "tau": Setting("number", 0.2, lo=0.0, help="softmin temperature"),
    "beta_W": Setting("number", 100.0, lo=0.0),
    "beta_RE": Setting("number", 0.0, lo=0.0),
    "beta_SoT": Setting("number", 0.0, lo=0.0),
    "beta_P": Setting("number", 1.0, lo=0.0),
    "skill_error": Setting("choice", "w", choices=("w", "fme")),
    "model": Setting("str", "", help="planner's model preset; empty = the estimator's"),
    "rollout_max_s": Setting("number", 10.0, 0.1, 600.0, help="s"),
    "plan_ahead": Setting("bool", True),
    "fallback": Setting("choice", "heuristic", choices=("heuristic", "random")),
}
DEFAULT_MODEL = "default"
#: Key of the seed stream of the open-loop belief (independent of every decision seed).
OPEN_LOOP_STREAM = 0x5EED


def load_model(name: str) -> ModelPreset:
    """The planner's model: a packaged preset by name or a preset .toml path.

    Plugins cannot import the session layer, so this reads the packaged ``resources/models``
    directly; a SettingError names ``curriculum.settings.model``.
    """
    path = Path(name)
    try:
        if path.suffix == ".toml":
            text = path.read_text("utf-8")
        else:
            text = importlib_resources.files("resources").joinpath("models", f"{name}.toml").read_text("utf-8")
        data = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise setting_error("curriculum.settings.model", f"cannot read model preset '{name}' ({exc}); "
                            "name a packaged preset (e.g. 'default', 'kamboj2024-s01') or a "
                            "preset .toml file") from None
    return parse_preset(data, f"curriculum.settings.model '{name}'")


class SNMPCCurriculum(Curriculum):
    """Stochastic nonlinear MPC over target sequences (see the module docstring)."""

    name = "snmpc"
    uses_belief = True

    def __init__(self, settings: dict | None = None):
        super().__init__(settings)
        s = validate_table(self.settings, SPEC, "curriculum.settings.")
        self.horizon = s["horizon"]
        self.samples = s["samples"]
        self.tau = s["tau"]
        self.betas = np.array([s["beta_W"], s["beta_RE"], s["beta_SoT"], s["beta_P"]])
        self.skill_error = s["skill_error"]
        self.rollout_max_s = s["rollout_max_s"]
        self.plan_ahead = s["plan_ahead"]
        self.fallback = s["fallback"]
        self.model_explicit = bool(s["model"])
        self.model = load_model(s["model"] or DEFAULT_MODEL)
        self._lock = threading.Lock()
        self._open_loop = None  # (trials propagated as (index, target) tuples, x (M x 2), w (M x 2 x 4))

    # -- the learner's state at planning time -------------------------------------------------
    def _params(self, context: PlanContext) -> np.ndarray:
        if context.params is not None and not self.model_explicit:
            return context.params.as_array()
        return self.model.params.as_array()

    def _max_steps(self, p) -> int:
        return int(np.ceil(self.rollout_max_s / p[DT])) + 1

    def _from_belief(self, belief, rng) -> tuple[np.ndarray, np.ndarray | None]:
        """``samples`` W_hat draws (M x 2 x 4) from a weighted particle cloud, systematic
        resampling, and the same particles' HML parameters (M x 8) when the belief has them
        (a co-adapted filter's) and no ``model`` setting overrides them, else None."""
        w_hat = np.asarray(belief.w_hat, dtype=float)
        weights = np.asarray(belief.weights, dtype=float)
        if (w_hat.ndim != 3 or w_hat.shape[1:] != (2, 4) or weights.shape != (len(w_hat),)
                or len(w_hat) == 0 or not np.all(np.isfinite(w_hat))
                or not np.all(np.isfinite(weights)) or np.any(weights < 0) or weights.sum() <= 0):
            raise PluginError("the estimator's belief is unusable (needs N x 2 x 4 finite particles "
                              "and N finite non-negative weights with a positive sum); check the "
                              "estimator's events, the fallback curriculum is used meanwhile")
        cdf = np.cumsum(weights / weights.sum())
        positions = (rng.random() + np.arange(self.samples)) / self.samples
        idx = np.minimum(np.searchsorted(cdf, positions, side="right"), len(w_hat) - 1)
        params = getattr(belief, "params", None)
        if params is None or self.model_explicit:
            return w_hat[idx].copy(), None
        params = np.asarray(params, dtype=float)
        if params.shape != (len(w_hat), 8) or not np.all(np.isfinite(params)) or np.any(params < 0):
            raise PluginError("the estimator's parameter cloud is unusable (needs N x 8 finite "
                              "non-negative HML parameters); the fallback curriculum is used meanwhile")
        return w_hat[idx].copy(), np.ascontiguousarray(params[idx])

    def _open_loop_belief(self, context: PlanContext, p, max_steps):
        """The model's prediction through the finished trials (x, W_hat per sample), updated
        incrementally and kept between decisions."""
        done = tuple((t.index, t.target) for t in context.history)
        if self._open_loop is None or self._open_loop[0] != done[:len(self._open_loop[0])]:
            start = context.history[0].start if context.history else context.current
            x = np.tile(TARGETS[start], (self.samples, 1))
            w = np.tile(self.model.w_hat0(context.W), (self.samples, 1, 1))
            self._open_loop = ((), x, w)
        known, x, w = self._open_loop
        for index, target in done[len(known):]:
            seeds = np.random.SeedSequence([OPEN_LOOP_STREAM, index]).generate_state(self.samples)
            propagate(p, context.W, context.D, x, w, np.array([target]), seeds[:, None].astype(np.int64),
                      max_steps)
        self._open_loop = (done, x, w)
        return x.copy(), w.copy()

    # -- the decision ---------------------------------------------------------------------------
    def choose(self, context: PlanContext) -> Decision:
        if context.W is None or context.D is None:
            raise PluginError("the SNMPC curriculum needs the calibrated mapping (W, D) in its "
                              "context; run it from a session after calibration")
        p = self._params(context)
        max_steps = self._max_steps(p)
        rng = np.random.default_rng(context.seed)
        last = context.history[-1].index if context.history else -1
        running = last < context.trial_index - 1  # the trial before has not ended yet
        sample_params = None
        with self._lock:
            if context.belief is not None:
                w, sample_params = self._from_belief(context.belief, rng)
                start = context.history[-1].target if (running and context.history) else context.current
                x = np.tile(TARGETS[start], (self.samples, 1))
            else:
                x, w = self._open_loop_belief(context, p, max_steps)
        if context.cursor is not None:  # observed where the next rolled trial starts
            x[:] = context.cursor
        # sample m rolls out with its own parameters when drawn jointly with its W_hat
        groups = [(p, slice(None))] if sample_params is None else \
            [(sample_params[m], slice(m, m + 1)) for m in range(self.samples)]
        if running:  # predict the end of the running trial, whose target is known
            seeds = rng.integers(0, 2**31 - 1, size=(self.samples, 1))
            for pm, sl in groups:
                propagate(pm, context.W, context.D, x[sl], w[sl], np.array([context.current]), seeds[sl],
                          max_steps)
        seeds = rng.integers(0, 2**31 - 1, size=(self.samples, self.horizon))
        costs = np.empty((self.samples, N_BRANCH ** self.horizon))
        g = self._skill_weights(context)
        for pm, sl in groups:
            tree_costs(pm, context.W, context.D, g, x[sl], w[sl], context.current, self.horizon, seeds[sl],
                       max_steps, self.betas, re_index(p[DT]), costs[sl])
        q = q_values(costs)
        probabilities = softmin(q, self.tau)
        candidates = admissible(context.current)
        chosen = candidates[int(rng.choice(len(candidates), p=probabilities))]
        return Decision(chosen, candidates, tuple(float(v) for v in probabilities),
                        tuple(float(v) for v in q))

    def _skill_weights(self, context: PlanContext) -> np.ndarray:
        """g of the skill norm ||W_tilde diag(sqrt(g))||_2: ones for ||W_tilde||_2, and
        D / ||C||_2**2 for the FME (||C||_2 = ||W diag(sqrt(D))||_2)."""
        D = np.asarray(context.D, dtype=float)
        if self.skill_error == "w":
            return np.ones(4)
        return D / fme_synergy(np.asarray(context.W, dtype=float), D) ** 2
