"""The session's skill estimator: the particle filter of :mod:`core.filter` behind the runner's
Estimator protocol, built from the ``[estimator]`` table of the configuration.

Keys of ``[estimator]`` (defaults in resources/default_config.toml; docs/estimation.md):

| key | meaning |
| --- | --- |
| enabled | run the filter in the session (true / false) |
| model | preset of the model the filter assumes, name or .toml path ("session" = the participant's) |
| particles | number of particles N |
| sigma_rad | SD of the glove's angle noise per joint, rad |
| prior | "rotation": the initial cloud holds every misalignment s R(theta) W (theta unknown); "preset": around the preset's W_hat(0) |
| prior_scale_max | largest scale s of the "rotation" prior |
| prior_std | SD of the initial cloud around those W_hat(0), per entry |
| resample_below | resample when ESS < this fraction of N |
| roughening | jitter after resampling, as a fraction of each W_hat entry's SD |
| roughening_floor | smallest SD the jitter scales from |
| reseed_std | SD of a cloud re-seeded around the last estimate after it degenerated |
| max_gap_steps | model steps taken at most across one gap in the time stamps |
| coadapt | also learn the participant's own HML parameters (true / false; :mod:`core.filter.coadapt`) |
| coadapt_params | the parameters learned, names of [gamma, eta, mu, k_P, sigma_u, sigma_q] |
| coadapt_population | presets whose parameters form the prior population (the six published fits) |
| coadapt_discount | Liu-West discount delta of the parameter move |
| coadapt_spread_floor | smallest SD of a learned log parameter the move scales from |
| coadapt_gauge_floor | smallest SD of the move along the gauge of eta, mu and k_P |
| outlier_prob | probability of the likelihood's outlier component (robust to glove spikes; 0: Gaussian) |
| outlier_rad | SD of the outlier component's extra noise per joint, rad |
| coadapt_start_trials | first trials sampled by the tempered start (SMC sampler with MH moves; 0: none) |
| coadapt_start_moves | Metropolis-Hastings steps per temperature of that start |
| coadapt_trial_drift | the co-adapted filter's trial_drift (trial_drift stays the fixed filter's) |
| coadapt_island_size | particles per island: the cloud is particles // this independent filters, pooled (0: one) |
| coadapt_kp_gauge | W_hat follows each move of k_P along the gauge (k_P / c, c W_hat) while W_hat is small (true / false) |
| coadapt_lost_island_nats | an island whose log evidence falls this far behind the islands' median over the window is replaced by a copy of another (0: never) |
| coadapt_lost_island_trials | that window, in trials |
"""
from __future__ import annotations

import time

import numpy as np

from core.calibration import Mapping
from core.curriculum import Belief
from core.errors import ConfigError, EstimatorError
from core.estimator import Estimator, TrialData
from core.filter import FilterSettings, ParticleFilter
from core.filter.coadapt import PARAM_NAMES, PRIOR_SHRINK, CoadaptSettings, CoadaptiveFilter, ParamPrior
from core.game import TARGETS
from core.presets import ModelPreset
from core.settings import setting_error, validate_table
from sessions.completed_trials import completed_trials
from sessions.config import COADAPT_FIELDS, ESTIMATOR, ESTIMATOR_FIELDS
from sessions.resources import load_preset

#: Datasets of the filter's checkpoint in the session file (below this group).
CHECKPOINT_GROUP = "estimator"

#: Fewest particles with which the co-adapted filter's 90 % band held the truth in the
#: acceptance runs (docs/estimation.md, "Why the bands are too narrow"): at 1000 the cloud of
#: six learned parameters degenerates and the band is far too narrow.
COADAPT_MIN_PARTICLES = 4000


class ParticleFilterEstimator(Estimator):
    """The runner's estimator: one :class:`core.filter.ParticleFilter` per session.

    ``preset`` is the model the filter assumes (its parameters and W_hat(0)); ``settings`` its
    tuning. :meth:`update` runs in the runner's estimator thread; :meth:`belief` may be called
    from the planning thread at the same time.

    With ``coadapt`` (and its population ``prior``) the filter is a
    :class:`core.filter.coadapt.CoadaptiveFilter`: its rows carry ``params_mean``,
    ``params_lo`` and ``params_hi`` (6 each, PARAM_NAMES order) and its checkpoint the
    parameter cloud.
    """

    restores_checkpoint = True

    def __init__(self, preset: ModelPreset, settings: FilterSettings = FilterSettings(),
                 coadapt: CoadaptSettings | None = None, prior: ParamPrior | None = None):
        if coadapt is not None and prior is None:
            raise EstimatorError("a co-adapted filter needs a parameter prior")
        self.preset = preset
        self.settings = settings
        self.coadapt = coadapt
        self.prior = prior
        self.params = preset.params  #: the HML parameters the filter (and so SNMPC) assumes
        self.filter: ParticleFilter | None = None
        self._advice_due = False

    def begin(self, mapping: Mapping, seed: int) -> None:
        """A new cloud for this participant's mapping (seeded by the session's seed)."""
        args = (self.params, self.preset.w_hat0(mapping.W), mapping.phi, mapping.W, mapping.C)
        if self.coadapt is None:
            self.filter = ParticleFilter(*args, self.settings, seed)
        else:
            self.filter = CoadaptiveFilter(*args, self.prior, self.settings, self.coadapt, seed)
        self._advice_due = self.coadapt is not None and self.settings.n_particles < COADAPT_MIN_PARTICLES

    def _need_filter(self) -> ParticleFilter:
        if self.filter is None:
            raise EstimatorError("the estimator was used before begin(mapping, seed); "
                                 "calibrate (or load the mapping) first")
        return self.filter

    def update(self, trial) -> dict:
        """Filter one finished trial (a :class:`core.estimator.TrialData`); returns the
        /estimates row and, under "messages", what the runner should log as events."""
        f = self._need_filter()
        starting = isinstance(f, CoadaptiveFilter) and f.starting
        began = time.perf_counter()
        est = f.update(trial.index, trial.t, trial.q, trial.x, trial.target)
        row = {"w_hat_mean": est.w_hat_mean, "w_hat_std": est.w_hat_std, "fme_mean": est.fme_mean,
               "fme_lo": est.fme_lo, "fme_hi": est.fme_hi, "ess": est.ess}
        if self.coadapt is not None:
            row.update(params_mean=est.params_mean, params_lo=est.params_lo, params_hi=est.params_hi)
        messages = []
        if self._advice_due:
            self._advice_due = False
            messages.append(f"particle filter: co-adapting with {self.settings.n_particles} particles; "
                            f"below {COADAPT_MIN_PARTICLES} its 90 % band is too narrow (it holds the "
                            f"true skill far less often than 90 %), set estimator.particles = "
                            f"{COADAPT_MIN_PARTICLES} or more")
        if starting:
            messages.append(f"particle filter: tempered start, trial {trial.index + 1} of "
                            f"{self.coadapt.start_trials}: {est.resampled} temperatures in "
                            f"{time.perf_counter() - began:.1f} s (its estimates come late; "
                            "estimator.coadapt_start_trials = 0 turns it off, docs/estimation.md)")
        if isinstance(f, CoadaptiveFilter):
            for k, island, source, behind in f.replaced:
                if k == trial.index:
                    messages.append(
                        f"particle filter: in trial {k + 1} island {island + 1} of {len(f.islands)} was "
                        f"{-behind:.0f} nats of log evidence behind the islands' median over the last "
                        f"{self.coadapt.lost_island_trials} trials (lost on a wrong explanation) and was "
                        f"replaced by a copy of island {source + 1} (estimator.coadapt_lost_island_nats, "
                        "docs/estimation.md)")
        if est.recovered:
            messages.append(f"particle filter: the cloud degenerated {est.recovered} time(s) in trial "
                            f"{trial.index + 1} (all weights zero or NaN) and was re-seeded around the "
                            "last estimate; check the glove signal and the [estimator] settings")
        if est.missing:
            messages.append(f"particle filter: {est.missing} sample(s) of trial {trial.index + 1} had "
                            "NaN or infinite joint angles and were skipped (glove dropout?)")
        if messages:
            row["messages"] = tuple(messages)
        return row

    def use_all_cores(self) -> None:
        """Passed on to the filter (:meth:`core.filter.ParticleFilter.use_all_cores`)."""
        if self.filter is not None:
            self.filter.use_all_cores()

    def belief(self) -> Belief | None:
        """The cloud after the last finished trial, for the curriculum (with co-adaptation
        each particle's parameters too, of the same trial as its W_hat)."""
        if self.filter is None:
            return None
        if self.coadapt is None:
            w_hat, weights = self.filter.cloud()
            return Belief(w_hat=w_hat, weights=weights)
        w_hat, params, weights = self.filter.params_cloud()
        fixed = np.broadcast_to(self.params.as_array()[len(PARAM_NAMES):], (len(params), 2))
        return Belief(w_hat=w_hat, weights=weights, params=np.ascontiguousarray(np.hstack([params, fixed])))

    # -- checkpoint in the session file ----------------------------------------------------------
    def reserved_datasets(self, n_joints: int) -> dict[str, tuple]:
        """Fixed datasets for :meth:`checkpoint` (path -> (dtype, shape))."""
        n = self.settings.n_particles
        g = CHECKPOINT_GROUP
        out = {f"{g}/w_hat": ("f8", (n, 2, 4)), f"{g}/log_weights": ("f8", (n,)),
               f"{g}/trials_done": ("f8", ())}
        if self.coadapt is not None:
            out[f"{g}/log_params"] = ("f8", (n, len(PARAM_NAMES)))
        return out

    def reserved_columns(self) -> dict[str, tuple]:
        """Appendable /estimates columns beyond the fixed filter's (path -> (dtype, row shape,
        attrs)): the parameter posterior of a co-adapted filter, its names and units in attributes."""
        if self.coadapt is None:
            return {}
        attrs = {"names": list(PARAM_NAMES), "learned": list(self.coadapt.learn),
                 "units": ["1/s per (rad/s)^2", "1/s", "1", "1/game unit", "rad/s^1.5", "rad/s^1.5"]}
        return {f"estimates/{c}": ("f8", (len(PARAM_NAMES),), attrs)
                for c in ("params_mean", "params_lo", "params_hi")}

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The filter's state as {dataset path: value}; ``trials_done`` is the next trial index."""
        return {f"{CHECKPOINT_GROUP}/{k}": v for k, v in self._need_filter().checkpoint().items()}

    def restore(self, data) -> list[tuple[int, dict]]:
        """Continue from the checkpoint in an interrupted session's file (a
        :class:`sessions.session_file.SessionData`), after :meth:`begin`.

        Trials the old file completed after its last checkpoint (the filter lags a virtual
        clock, or the file has no checkpoint yet) are filtered again from its stream, so the
        cloud matches the trials done; returns their (trial, /estimates row) pairs, which the
        runner writes, so the resumed file holds an estimate for every completed trial.
        """
        f = self._need_filter()
        g = CHECKPOINT_GROUP
        state = {k: data.fixed.get(f"{g}/{k}") for k in ("w_hat", "log_weights", "trials_done")}
        if self.coadapt is not None:
            state["log_params"] = data.fixed.get(f"{g}/log_params")
            if state["log_params"] is None:
                raise EstimatorError(f"{data.path} holds no parameter cloud (recorded with "
                                     "estimator.coadapt = false); resume with the same [estimator] settings")
        if any(v is None for v in state.values()):
            raise EstimatorError(f"{data.path} holds no particle-filter checkpoint (it was recorded "
                                 "without the filter); resume with [estimator] enabled = false")
        if np.isfinite(state["trials_done"]):
            f.restore(state)  # otherwise no estimate was written: filter from the fresh cloud
        rows = []
        for trial in completed_trials(data)[0][f.trials_done:]:
            rows.append((trial.k, self.update(TrialData(trial.k, trial.t, trial.q, trial.x,
                                                        TARGETS[trial.start], TARGETS[trial.target],
                                                        False))))
        return rows


def settings_from_table(table: dict) -> tuple[str, FilterSettings, bool]:
    """(model, settings, enabled) from the ``[estimator]`` table, checked against
    :data:`sessions.config.ESTIMATOR` (a SettingError names the key); keys not given take
    :class:`core.filter.FilterSettings`' defaults."""
    values = validate_table(table, ESTIMATOR, "estimator.")
    enabled, model = values.pop("enabled"), values.pop("model")
    values = {k: v for k, v in values.items() if k in ESTIMATOR_FIELDS}
    try:
        settings = FilterSettings(**{ESTIMATOR_FIELDS[k]: v for k, v in values.items()})
    except EstimatorError as exc:  # the schema holds the filter's ranges: a bug if this happens
        raise EstimatorError(f"estimator settings rejected by the filter: {exc}") from exc
    return model, settings, enabled


def coadapt_from_table(table: dict) -> tuple[CoadaptSettings | None, tuple[str, ...]]:
    """(co-adaptation settings or None when ``estimator.coadapt`` is false, the prior's
    population presets) from the ``[estimator]`` table, checked against
    :data:`sessions.config.ESTIMATOR` (a SettingError names the key)."""
    values = validate_table(table, ESTIMATOR, "estimator.")
    fields = {attr: values[key] for key, attr in COADAPT_FIELDS.items()}
    fields["learn"] = tuple(fields["learn"])
    try:
        settings = CoadaptSettings(**fields)
    except EstimatorError as exc:  # the schema holds the ranges: a bug if this happens
        raise EstimatorError(f"co-adaptation settings rejected by the filter: {exc}") from exc
    return (settings if values["coadapt"] else None), tuple(values["coadapt_population"])


def population_prior(names, config=None, shrink: float = PRIOR_SHRINK, widen: float = 1.0) -> ParamPrior:
    """The parameter prior of the presets ``names`` (their spread, :meth:`ParamPrior.population`,
    the correlation shrunk by ``shrink``, the SDs times ``widen``); ConfigError naming
    ``estimator.coadapt_population`` for an unknown preset."""
    fits = []
    for name in names:
        try:
            text = config.stored_preset(name) if config is not None else None
            fits.append(load_preset(name, text).params)
        except ConfigError as exc:
            raise setting_error("estimator.coadapt_population", f"names no usable preset: {exc}") from None
    return ParamPrior.population(fits, widen=widen, shrink=shrink)


def make_estimator(config) -> ParticleFilterEstimator | None:
    """The estimator the configuration asks for, or None when ``estimator.enabled`` is false.

    ``estimator.model = "session"`` makes the filter assume the participant's preset
    (``session.model``); any other value names the preset the filter uses instead. With
    ``estimator.coadapt = true`` the filter learns the parameters named in
    ``estimator.coadapt_params`` from the prior of ``estimator.coadapt_population``.
    """
    try:
        table = config["estimator"]
    except KeyError:
        table = {}
    model, settings, enabled = settings_from_table(table)
    coadapt, population = coadapt_from_table(table)
    if not enabled:
        return None
    if model == "session":
        preset = load_preset(config["session.model"], config.stored_preset(config["session.model"]))
    else:
        try:
            preset = load_preset(model, config.stored_preset(model))
        except ConfigError as exc:
            raise setting_error("estimator.model", f"names no usable preset: {exc}") from None
    if coadapt is None:
        return ParticleFilterEstimator(preset, settings)
    return ParticleFilterEstimator(preset, settings, coadapt, population_prior(population, config))
