"""The session's skill estimator: the particle filter of :mod:`core.filter` behind the runner's
Estimator protocol, built from the ``[estimator]`` table of the configuration.

Keys of ``[estimator]`` (defaults in resources/default_config.toml; docs/estimation.md):

| key | meaning |
| --- | --- |
| enabled | run the filter in the session (true / false) |
| model | preset of the model the filter assumes, name or .toml path ("session" = the participant's) |
| particles | number of particles N |
| sigma_rad | SD of the glove's angle noise per joint, rad |
| prior_std | SD of the initial cloud around the preset's W_hat(0), per entry |
| resample_below | resample when ESS < this fraction of N |
| roughening | jitter after resampling, as a fraction of each W_hat entry's SD |
| roughening_floor | smallest SD the jitter scales from |
| reseed_std | SD of a cloud re-seeded around the last estimate after it degenerated |
| max_gap_steps | model steps taken at most across one gap in the time stamps |
"""
from __future__ import annotations

from dataclasses import fields

import numpy as np

from core.calibration import Mapping
from core.curriculum import Belief
from core.errors import ConfigError, EstimatorError
from core.filter import FilterSettings, ParticleFilter
from core.presets import ModelPreset
from sessions.resources import load_preset

#: Datasets of the filter's checkpoint in the session file (below this group).
CHECKPOINT_GROUP = "estimator"

_SETTING_KEYS = {"particles": "n_particles", **{f.name: f.name for f in fields(FilterSettings)
                                                if f.name != "n_particles"}}


class ParticleFilterEstimator:
    """The runner's estimator: one :class:`core.filter.ParticleFilter` per session.

    ``preset`` is the model the filter assumes (its parameters and W_hat(0)); ``settings`` its
    tuning. :meth:`update` runs in the runner's estimator thread; :meth:`belief` may be called
    from the planning thread at the same time.
    """

    def __init__(self, preset: ModelPreset, settings: FilterSettings = FilterSettings()):
        self.preset = preset
        self.settings = settings
        self.params = preset.params  #: the HML parameters the filter (and so SNMPC) assumes
        self.filter: ParticleFilter | None = None

    def begin(self, mapping: Mapping, seed: int) -> None:
        """A new cloud for this participant's mapping (seeded by the session's seed)."""
        self.filter = ParticleFilter(self.params, self.preset.w_hat0, mapping.phi, mapping.W, mapping.C,
                                     self.settings, seed)

    def _need_filter(self) -> ParticleFilter:
        if self.filter is None:
            raise EstimatorError("the estimator was used before begin(mapping, seed); "
                                 "calibrate (or load the mapping) first")
        return self.filter

    def update(self, trial) -> dict:
        """Filter one finished trial (a :class:`sessions.runner.TrialData`); returns the
        /estimates row and, under "messages", what the runner should log as events."""
        f = self._need_filter()
        est = f.update(trial.index, trial.t, trial.q, trial.x, trial.target)
        row = {"w_hat_mean": est.w_hat_mean, "w_hat_std": est.w_hat_std, "fme_mean": est.fme_mean,
               "fme_lo": est.fme_lo, "fme_hi": est.fme_hi, "ess": est.ess}
        messages = []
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

    def belief(self) -> Belief | None:
        """The cloud after the last finished trial, for the curriculum."""
        if self.filter is None:
            return None
        w_hat, weights = self.filter.cloud()
        return Belief(w_hat=w_hat, weights=weights)

    # -- checkpoint in the session file ----------------------------------------------------------
    def reserved_datasets(self, n_joints: int) -> dict[str, tuple]:
        """Fixed datasets for :meth:`checkpoint` (path -> (dtype, shape))."""
        n = self.settings.n_particles
        g = CHECKPOINT_GROUP
        return {f"{g}/w_hat": ("f8", (n, 2, 4)), f"{g}/log_weights": ("f8", (n,)),
                f"{g}/trials_done": ("f8", ())}

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The filter's state as {dataset path: value}; ``trials_done`` is the next trial index."""
        return {f"{CHECKPOINT_GROUP}/{k}": v for k, v in self._need_filter().checkpoint().items()}

    def restore(self, data) -> None:
        """Continue from the checkpoint in an interrupted session's file (a
        :class:`sessions.session_file.SessionData`), after :meth:`begin`.

        Trials the old file completed after its last checkpoint (the filter lags a virtual
        clock) are filtered again from its stream, so the cloud matches the trials done; their
        /estimates rows stay missing (the ``trial`` column shows the gap).
        """
        f = self._need_filter()
        g = CHECKPOINT_GROUP
        state = {k: data.fixed.get(f"{g}/{k}") for k in ("w_hat", "log_weights", "trials_done")}
        if any(v is None for v in state.values()):
            raise EstimatorError(f"{data.path} holds no particle-filter checkpoint (it was recorded "
                                 "without the filter); resume with [estimator] enabled = false")
        if not np.isfinite(state["trials_done"]):
            return  # interrupted before the first estimate: the fresh cloud is the right start
        f.restore(state)
        trials = data.tables.get("trials", {})
        stream = data.tables.get("stream", {})
        done = [i for i in range(data.rows("trials")) if not trials["interrupted"][i]]
        for k in range(f.trials_done, len(done)):
            row = done[k]
            # an interrupted attempt of trial k precedes the completed one in the stream
            sel = (stream["trial"] == k) & (stream["t"] >= trials["t_start"][row])
            f.update(k, stream["t"][sel], stream["q"][sel], stream["x"][sel], trials["target"][row])


def settings_from_table(table: dict) -> tuple[str, FilterSettings, bool]:
    """(model, settings, enabled) from the ``[estimator]`` table; ConfigError names the key."""
    known = {"enabled", "model", *_SETTING_KEYS}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ConfigError(f"config: unknown key(s) {', '.join('estimator.' + k for k in unknown)} "
                          f"(known: {', '.join('estimator.' + k for k in sorted(known))})")
    enabled = table.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError(f"config: 'estimator.enabled' must be true or false, got {enabled!r}")
    model = table.get("model", "session")
    if not isinstance(model, str) or not model:
        raise ConfigError(f"config: 'estimator.model' must be a preset name, got {model!r}")
    defaults = FilterSettings()
    values = {}
    for key, attr in _SETTING_KEYS.items():
        v = table.get(key, getattr(defaults, attr))
        want_int = isinstance(getattr(defaults, attr), int)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (want_int and not isinstance(v, int)):
            kind = "an integer" if want_int else "a number"
            raise ConfigError(f"config: 'estimator.{key}' must be {kind}, got {v!r}")
        values[attr] = v if want_int else float(v)
    try:
        settings = FilterSettings(**values)
    except EstimatorError as exc:
        attr = str(exc).split()[0]
        key = next((k for k, a in _SETTING_KEYS.items() if a == attr), attr)
        raise ConfigError(f"config: 'estimator.{key}': {exc}") from None
    return model, settings, enabled


def make_estimator(config) -> ParticleFilterEstimator | None:
    """The estimator the configuration asks for, or None when ``estimator.enabled`` is false.

    ``estimator.model = "session"`` makes the filter assume the participant's preset
    (``session.model``); any other value names the preset the filter uses instead.
    """
    try:
        table = config["estimator"]
    except KeyError:
        table = {}
    model, settings, enabled = settings_from_table(table)
    if not enabled:
        return None
    if model == "session":
        preset = load_preset(config["session.model"])
    else:
        try:
            preset = load_preset(model)
        except ConfigError as exc:
            raise ConfigError(f"config: 'estimator.model': {exc}") from None
    return ParticleFilterEstimator(preset, settings)
