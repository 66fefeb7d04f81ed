"""The particle filter that estimates the learner's skill W_hat from the glove stream.

Model (paper Sec. 3.2, in the synergy reduction of :mod:`core.model`): the HML dynamics, one
Euler-Maruyama step per 100 Hz sample, with the model's process noise; the cursor that enters
the command law is the one shown to the participant. Observation: z = Phi q of the measured
joint angles with glove noise ``sigma_rad`` per joint, i.e. N(z, sigma_rad^2 diag(Phi Phi^T)).
The cursor x = C q + offset is a function of the same angles, so weighting it as well would
count the same glove noise twice (docs/estimation.md).

The filter is marginalised: particles sample W_hat and the velocity filter d; z and the command
s are linear-Gaussian given them and are Kalman-filtered per particle (:mod:`core.filter.kernels`).
A plain bootstrap filter over the whole state resamples at nearly every sample because each
4-D observation pins the command better than the cloud does, and the near-static W_hat then
collapses onto one ancestor within a trial (measured: a 90 % band 0.001 wide against an error
of 0.01-0.04); marginalising removes that. Weights are kept as logs; the cloud is resampled
systematically when the ESS drops below a fraction of N, W_hat is roughened after each
resampling and takes a small random step per trial, and a cloud whose weights all become zero
or NaN is re-seeded around the last estimate (reported in :attr:`FilterEstimate.recovered`).

This module is pure numerics: it takes arrays, not session objects. The runner's adapter is
:mod:`sessions.estimation`.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from core.errors import EstimatorError
from core.filter.kernel_choice import KernelChoice
from core.filter.kernels import (ess_of, filter_trial, filter_trial_parallel, fme_cloud, normalized_weights,
                                 parallel_kernels_safe)
from core.model import HMLParams


#: The initial clouds a filter can start from (FilterSettings.prior).
PRIORS = ("rotation", "preset")


@dataclass(frozen=True)
class FilterSettings:
    """Tuning of the particle filter.

    n_particles: cloud size N; sigma_rad: SD of the glove's angle noise per joint (rad);
    prior: what the initial cloud assumes of W_hat(0): "rotation" (default) holds every
    misalignment ``s R(theta) W`` of the participant's W, theta uniform over the full circle and
    s uniform in [0, prior_scale_max] (so also the near-zero start), nobody knowing a
    participant's theta; "preset" centres the cloud on the model preset's own W_hat(0);
    prior_scale_max: largest scale s of the "rotation" prior (dimensionless);
    prior_std: SD of the initial cloud around those W_hat(0) per entry (synergy-weight units);
    trial_drift: SD of the random step every W_hat entry takes at the start of a trial
    (synergy-weight units per trial; artificial dynamics for what the model does not explain;
    the fixed filter's, the co-adapted filter has its own, CoadaptSettings.trial_drift);
    resample_below: resample when ESS < resample_below * N (0..1); roughening: jitter after
    resampling as a fraction of each W_hat entry's weighted SD (dimensionless); roughening_floor:
    smallest SD the jitter is scaled from (synergy-weight units), so the cloud never collapses;
    reseed_std: SD of a re-seeded cloud around the last estimate (synergy-weight units);
    max_gap_steps: model steps taken at most for one gap in the time stamps (100 Hz steps);
    parallel: filter on numba's threads (all cores; :data:`core.filter.kernels.filter_trial_parallel`,
    the same bits as on one thread) where the threading layer allows it; the co-adapted filter
    filters its islands side by side instead (CoadaptiveFilter.use_all_cores). Off by default:
    it pays only when nothing else needs the cores (a lone filter over recorded data); beside a
    busy session thread it is slower than one thread (docs/estimation.md).
    """

    n_particles: int = 1000
    sigma_rad: float = 0.003
    prior: str = "rotation"
    prior_scale_max: float = 1.5
    prior_std: float = 0.02
    resample_below: float = 0.5
    trial_drift: float = 0.003
    roughening: float = 0.1
    roughening_floor: float = 1e-3
    reseed_std: float = 0.05
    max_gap_steps: int = 50
    parallel: bool = False

    def __post_init__(self):
        if not (isinstance(self.n_particles, int) and self.n_particles >= 2):
            raise EstimatorError(f"n_particles must be an integer >= 2, got {self.n_particles!r}")
        if self.prior not in PRIORS:
            raise EstimatorError(f"prior must be one of {', '.join(PRIORS)}, got {self.prior!r}")
        positive = ("sigma_rad", "prior_scale_max")
        nonneg = ("prior_std", "trial_drift", "roughening", "roughening_floor", "reseed_std")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise EstimatorError(f"{name} must be a finite number > 0, got {v!r}")
        for name in nonneg:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise EstimatorError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (0.0 <= self.resample_below <= 1.0):
            raise EstimatorError(f"resample_below must be between 0 and 1, got {self.resample_below!r}")
        if not (isinstance(self.max_gap_steps, int) and self.max_gap_steps >= 1):
            raise EstimatorError(f"max_gap_steps must be an integer >= 1, got {self.max_gap_steps!r}")


@dataclass(frozen=True)
class FilterEstimate:
    """The cloud after a trial. w_hat_mean, w_hat_std (2 x 4, synergy-weight units, weighted);
    fme_mean: weighted mean of the particles' FME; fme_lo, fme_hi: its 5 % and 95 % weighted
    quantiles (a 90 % band); ess: effective sample size of the final weights (particles);
    min_ess: smallest ESS seen during the trial; resampled, missing: samples at which the cloud
    was resampled / that had no finite observation; recovered: times the cloud degenerated and
    was re-seeded."""

    trial: int
    w_hat_mean: np.ndarray
    w_hat_std: np.ndarray
    fme_mean: float
    fme_lo: float
    fme_hi: float
    ess: float
    min_ess: float
    resampled: int
    missing: int
    recovered: int


def ready_parallel_kernel() -> bool:
    """Make the parallel filter kernel ready for every argument type the serial kernel has run
    with (from numba's cache, about 30 ms, or compiled, about 6 s once per installation), so
    that :meth:`ParticleFilter.use_all_cores` can switch to it. False where the threading
    layer allows no parallel kernel (:func:`core.filter.kernels.parallel_kernels_safe`)."""
    if not parallel_kernels_safe():
        return False
    for signature in filter_trial.signatures:
        filter_trial_parallel.compile(signature)
    return parallel_kernel_ready()


def parallel_kernel_ready() -> bool:
    """True when the parallel kernel is compiled for every argument type the serial kernel
    has run with (and the serial kernel has run)."""
    serial = set(filter_trial.signatures)
    return bool(serial) and serial <= set(filter_trial_parallel.signatures)


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The ``q`` quantile of ``values`` under normalised ``weights`` (inverse of the weighted
    empirical CDF, the smallest value whose cumulative weight reaches q)."""
    order = np.argsort(values)
    cw = np.cumsum(weights[order])
    i = min(int(np.searchsorted(cw, q * cw[-1], side="left")), len(values) - 1)
    return float(values[order][i])


def sample_steps(t: np.ndarray, dt: float, max_gap: int) -> np.ndarray:
    """Model steps to take before each sample: 1 before the first, then the number of dt grid
    points between consecutive time stamps (0 for a repeated stamp), at most ``max_gap``."""
    t = np.asarray(t, dtype=float)
    grid = np.round((t - t[0]) / dt).astype(np.int64)
    steps = np.empty(len(t), dtype=np.int64)
    steps[0] = 1
    steps[1:] = np.clip(np.diff(grid), 0, max_gap)
    return steps


def trial_samples(trial: int, t, q, x, n_joints: int):
    """One trial's samples as float arrays ``t`` (T,), ``q`` (T, n_joints), ``x`` (T, 2), checked
    (EstimatorError naming the trial), with a sample that repeats the previous one exactly
    (time stamp and angles: a packet sent twice) dropped."""
    q = np.asarray(q, dtype=float)
    x = np.ascontiguousarray(x, dtype=float)
    t = np.asarray(t, dtype=float)
    if q.ndim != 2 or q.shape[1] != n_joints or x.shape != (len(q), 2) or t.shape != (len(q),):
        raise EstimatorError(f"trial {trial + 1}: expected t (T,), q (T, {n_joints}), x (T, 2); "
                             f"got {t.shape}, {q.shape}, {x.shape}")
    if len(q) > 1:
        dup = np.zeros(len(q), dtype=bool)
        dup[1:] = (np.diff(t) == 0) & np.all(q[1:] == q[:-1], axis=1)
        if dup.any():
            t, q, x = t[~dup], q[~dup], x[~dup]
    return t, q, x


def scaled_rotations(W, scale, theta) -> np.ndarray:
    """``s R(theta) W`` for each of the n pairs (``scale`` s, ``theta`` in rad): n x 2 x 4, the
    misaligned starts of the "rotation" prior."""
    c, s = scale * np.cos(theta), scale * np.sin(theta)
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
    return R @ np.asarray(W, dtype=float)


def prior_cloud(settings: FilterSettings, w_hat0, W, rng) -> np.ndarray:
    """The initial particles (N x 2 x 4): ``settings.prior`` "preset" draws them around
    ``w_hat0``; "rotation" around ``s R(theta) W`` with theta ~ U(-180, 180) degrees and
    s ~ U(0, prior_scale_max), one (theta, s) per particle; both add N(0, prior_std^2) per entry."""
    n = settings.n_particles
    if settings.prior == "preset":
        centres = np.broadcast_to(np.asarray(w_hat0, dtype=float), (n, 2, 4))
    else:
        theta = rng.uniform(-np.pi, np.pi, n)
        centres = scaled_rotations(W, rng.uniform(0.0, settings.prior_scale_max, n), theta)
    return centres + settings.prior_std * rng.standard_normal((n, 2, 4))


def trial_seed(seed: int, trial: int, island: int = 0) -> int:
    """The 64-bit seed of trial ``trial`` in a session with seed ``seed`` (for the co-adapted
    filter's island ``island`` > 0, :class:`core.filter.coadapt.CoadaptiveFilter`, its own)."""
    entropy = [int(seed), 3, int(trial)] + ([int(island)] if island else [])
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint64)[0])


class ParticleFilter:
    """A particle filter over W_hat for one participant.

    ``params``: the HML model the filter assumes (a preset's, not necessarily the
    participant's own); ``w_hat0`` (2 x 4): the preset's W_hat(0), the centre of the "preset"
    prior (:func:`prior_cloud`; the "rotation" prior ignores it); ``phi`` (4 x n) and ``C``
    (2 x n, game units per rad): the participant's synergies and mapping; ``W`` (2 x 4): the
    synergy weights, ``C`` projected on the synergies (``C pinv(Phi)``); ``seed``: all
    randomness derives from it and the trial index, so a session's estimates repeat exactly,
    also after :meth:`restore`.

    :meth:`update` may run in a worker thread while other threads call :meth:`belief` or
    :meth:`estimate`; they see the cloud of the last finished trial.
    """

    def __init__(self, params: HMLParams, w_hat0, phi, W, C, settings: FilterSettings = FilterSettings(),
                 seed: int = 0):
        phi = np.ascontiguousarray(phi, dtype=float)
        W = np.ascontiguousarray(W, dtype=float)
        C = np.ascontiguousarray(C, dtype=float)
        w_hat0 = np.asarray(w_hat0, dtype=float)
        if phi.ndim != 2 or phi.shape[0] != 4 or C.shape != (2, phi.shape[1]) or W.shape != (2, 4):
            raise EstimatorError(f"the filter needs Phi (4 x n), W (2 x 4) and C (2 x n); got "
                              f"{phi.shape}, {W.shape}, {C.shape}")
        if w_hat0.shape != (2, 4):
            raise EstimatorError(f"W_hat(0) must be 2 x 4, got {w_hat0.shape}")
        if not all(np.all(np.isfinite(a)) for a in (phi, W, C, w_hat0)):
            raise EstimatorError("the mapping (Phi, W, C) or W_hat(0) holds NaN or infinite values; "
                              "calibrate again")
        self.params = params
        self.settings = settings
        self.seed = int(seed)
        self.phi = phi
        self.W = W
        self.C = C
        self.D = np.einsum("ij,ij->i", phi, phi)
        if np.any(self.D <= 0):
            raise EstimatorError("a synergy (row of Phi) is zero; calibrate again")
        R = C - W @ phi
        self.rrt = R @ R.T
        self.c_norm = float(np.linalg.norm(C, 2))
        self._p = params.as_array()
        self._lock = threading.Lock()
        n = settings.n_particles
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 1]))
        self._w_hat = prior_cloud(settings, w_hat0, W, rng)
        #: where a degenerate cloud is re-seeded when its own mean is unusable: the prior's mean
        self.w_hat0 = self._w_hat.mean(axis=0)
        self._logw = np.zeros(n)
        self._s = np.zeros((n, 4))
        self._d = np.zeros((n, 4))
        self._z = np.zeros((n, 4))
        self.kernels = KernelChoice(self.settings.parallel and parallel_kernels_safe())
        self.trials_done = 0  #: index of the next trial the filter expects
        self._last = self._summarise(-1, self._w_hat, self._logw, (n, 0, 0, 0, np.inf))

    # -- the filter ----------------------------------------------------------------------------
    def observations(self, trial: int, t, q, x):
        """A trial's samples as the kernels take them (:func:`trial_samples` checks and cleans
        them): ``x`` (T, 2), ``z_obs`` (T, 4) the angles in synergy coordinates and ``steps``
        (T,) model steps before each sample; None when no sample is left."""
        t, q, x = trial_samples(trial, t, q, x, self.phi.shape[1])
        if len(q) == 0:
            return None
        return x, np.ascontiguousarray(q @ self.phi.T), sample_steps(t, self.params.dt, self.settings.max_gap_steps)

    def update(self, trial: int, t, q, x, target) -> FilterEstimate:
        """Filter one trial: ``t`` (T,) s, ``q`` (T, n) rad, ``x`` (T, 2) the cursor shown,
        ``target`` (2) game units. Returns the estimate after the trial's last sample.
        A sample repeating the previous one exactly (time stamp and angles) is dropped."""
        obs = self.observations(trial, t, q, x)
        if obs is None:
            return self._last
        x, z_obs, steps = obs
        with self._lock:
            w_hat = self._w_hat.copy()
            logw = self._logw.copy()
        st = self.settings
        parallel = self.kernels.parallel()
        kernel = filter_trial_parallel if parallel else filter_trial
        t0 = time.perf_counter()
        stats = kernel(self._p, self.W, self.D, st.sigma_rad, z_obs, x, steps,
                             np.asarray(target, dtype=float), w_hat, logw, self._s, self._d, self._z,
                             np.uint64(trial_seed(self.seed, trial)), st.trial_drift, st.resample_below * st.n_particles,
                             st.roughening, st.roughening_floor, st.reseed_std, self.w_hat0.reshape(8))
        self.kernels.took(parallel, time.perf_counter() - t0, len(z_obs))
        est = self._summarise(trial, w_hat, logw, (ess_of(logw), *stats))
        with self._lock:
            self._w_hat = w_hat
            self._logw = logw
            self._last = est
            self.trials_done = trial + 1
        return est

    def _summarise(self, trial, w_hat, logw, stats, weights=None) -> FilterEstimate:
        """The estimate of a cloud; ``weights``: its normalised weights if the caller has them
        (else :meth:`_weights` of ``logw``)."""
        ess, n_res, n_rec, n_miss, min_ess = stats
        weights = self._weights(logw) if weights is None else weights
        mean = np.einsum("i,irc->rc", weights, w_hat)
        std = np.sqrt(np.einsum("i,irc->rc", weights, (w_hat - mean) ** 2))
        f = np.empty(len(logw))
        fme_cloud(w_hat, self.W, self.D, self.rrt, self.c_norm, f)
        return FilterEstimate(
            trial=trial, w_hat_mean=mean, w_hat_std=std, fme_mean=float(weights @ f),
            fme_lo=weighted_quantile(f, weights, 0.05), fme_hi=weighted_quantile(f, weights, 0.95),
            ess=float(ess), min_ess=float(min(min_ess, ess)), resampled=int(n_res), missing=int(n_miss),
            recovered=int(n_rec))

    def use_all_cores(self) -> None:
        """Nothing else needs the cores: from the next trial on, the serial or the parallel
        kernel runs each trial, whichever is faster on this machine now
        (:class:`KernelChoice`; the same bits either way), if the parallel kernel is ready
        (:func:`ready_parallel_kernel`). It is never compiled here: that takes about 6 s of
        the GIL on a first run, against the filter's and the game's threads, for a catch-up of
        about a second. Safe to call from another thread while :meth:`update` runs."""
        if not self.kernels.parallel_setting and parallel_kernels_safe() and parallel_kernel_ready():
            self.kernels.all_cores()

    # -- what others read ----------------------------------------------------------------------
    def estimate(self) -> FilterEstimate:
        """The estimate after the last finished trial (the prior before the first)."""
        with self._lock:
            return self._last

    def cloud(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the particles' W_hat (N x 2 x 4) and their normalised weights (N)."""
        with self._lock:
            w_hat = self._w_hat.copy()
            logw = self._logw.copy()
        return w_hat, self._weights(logw)

    def _weights(self, logw) -> np.ndarray:
        """The particles' normalised weights (N) of log weights ``logw`` (N)."""
        weights = np.empty(len(logw))
        normalized_weights(logw, weights)
        return weights

    # -- checkpoint ----------------------------------------------------------------------------
    def checkpoint(self) -> dict[str, np.ndarray]:
        """The state a resumed session needs: ``w_hat`` (N x 2 x 4), ``log_weights`` (N) and
        ``trials_done`` (the next trial index). s, d and z restart with every trial."""
        with self._lock:
            return {"w_hat": self._w_hat.copy(), "log_weights": self._logw.copy(),
                    "trials_done": np.float64(self.trials_done)}

    def restore(self, state: dict) -> None:
        """Continue from a :meth:`checkpoint` (e.g. read back from a session file)."""
        n = self.settings.n_particles
        try:
            w_hat = np.asarray(state["w_hat"], dtype=float)
            logw = np.asarray(state["log_weights"], dtype=float)
            done = float(state["trials_done"])
        except KeyError as exc:
            raise EstimatorError(f"filter checkpoint lacks {exc}; start the estimate afresh") from None
        if w_hat.shape != (n, 2, 4) or logw.shape != (n,):
            raise EstimatorError(f"filter checkpoint holds {w_hat.shape[0] if w_hat.ndim else 0} particles, "
                              f"the settings ask for {n}; resume with the same [estimator] settings")
        if not (np.isfinite(done) and done >= 0 and done == int(done)):
            raise EstimatorError("filter checkpoint has no trial count (the session ended before the "
                              "first estimate); start the estimate afresh")
        if not np.all(np.isfinite(w_hat)) or np.any(np.isnan(logw)) or not np.any(np.isfinite(logw)) \
                or np.any(logw == np.inf):
            raise EstimatorError("filter checkpoint holds NaN or infinite values (file damaged?); "
                              "start the estimate afresh")
        with self._lock:
            self._w_hat = w_hat.copy()
            self._logw = logw - logw.max()
            self.trials_done = int(done)
            self._last = self._summarise(int(done) - 1, self._w_hat, self._logw,
                                         (ess_of(self._logw), 0, 0, 0, np.inf))
