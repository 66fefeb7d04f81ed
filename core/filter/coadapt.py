"""The co-adapted particle filter: the participant's own learning parameters in the state.

The fixed filter (:class:`core.filter.ParticleFilter`) assumes one model for every participant;
when the participant is not that model its band is confidently wrong. :class:`CoadaptiveFilter`
learns the HML parameters [gamma, eta, mu, k_P, sigma_u, sigma_q] together with W_hat: every
particle carries its own values (as logarithms, so they stay positive), drawn at the start
from a population prior (:class:`ParamPrior`, by default the spread of the six published
fits). With ``start_trials`` the first trials are sampled by the tempered start
(:mod:`core.filter.tempered_start`: an SMC sampler whose Metropolis-Hastings moves see the
whole history, so the first, most informative trials do not place the cloud by Monte Carlo
accident); after them the kernel :func:`core.filter.coadapt_kernels.coadapt_trial` goes on
sample by sample, the parameters kept from degenerating by the Liu-West kernel move at each
resampling, the weights from a Gaussian likelihood with an outlier component so that glove
spikes do not collapse the cloud. docs/estimation.md has the method and its references.

Pure numerics, like :mod:`core.filter.particle`; the runner's adapter is :mod:`sessions.estimation`.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from core.errors import EstimatorError
from core.filter.coadapt_kernels import GAUGE, N_THETA, coadapt_trial
from core.filter.kernels import ess_of, normalized_weights
from core.filter.tempered_start import TemperedStart
from core.filter.particle import (FilterEstimate, FilterSettings, ParticleFilter, trial_seed,
                                  weighted_quantile)
from core.model import HMLParams

#: The learnable HML parameters, in the order of HMLParams.as_array (and of /estimates/params_*).
PARAM_NAMES = ("gamma", "eta", "mu", "k_P", "sigma_u", "sigma_q")
#: The parameters learned by default: all six. The command law cannot tell (eta, W_hat, k_P, mu)
#: from (c eta, W_hat / sqrt c, k_P / sqrt c, mu / c) (the gauge); only learning, whose fixed point
#: is W itself, can. So the kernel moves each particle's W_hat with its eta (coadapt_kernels), and
#: then eta, mu and k_P can be learned without a wrong one ruining the FME. Measured in
#: docs/estimation.md.
LEARNED = PARAM_NAMES
#: How far a population prior's correlation is shrunk towards independence, (1 - s) R + s I: six
#: fits of six parameters give a singular R. Measured against other values in docs/estimation.md.
PRIOR_SHRINK = 0.2
_TINY = 1e-300  #: a parameter of value 0 is held as log(1e-300)
LOST_ISLAND_STREAM = 10 ** 6  #: the lost-island test's random stream, past every island's own


@dataclass(frozen=True)
class ParamPrior:
    """Log-normal prior of the six parameters: ``log_mean`` and ``log_sd`` (6 each, natural log
    of the parameter's own unit, in PARAM_NAMES order) and ``log_corr``, the correlation matrix
    of the logarithms (6 x 6, symmetric, unit diagonal, positive definite; None: independent)."""

    log_mean: tuple
    log_sd: tuple
    log_corr: tuple | None = None

    def __post_init__(self):
        m = np.asarray(self.log_mean, dtype=float)
        s = np.asarray(self.log_sd, dtype=float)
        if m.shape != (N_THETA,) or s.shape != (N_THETA,) or not np.all(np.isfinite(m)) \
                or not np.all(np.isfinite(s)) or np.any(s < 0):
            raise EstimatorError("the parameter prior needs 6 finite log means and 6 finite log SDs >= 0 "
                                 f"(order {', '.join(PARAM_NAMES)})")
        if self.log_corr is not None:
            r = np.asarray(self.log_corr, dtype=float)
            ok = r.shape == (N_THETA, N_THETA) and np.all(np.isfinite(r)) and np.allclose(r, r.T) \
                and np.allclose(np.diag(r), 1.0)
            if ok:
                try:
                    np.linalg.cholesky(r)
                except np.linalg.LinAlgError:
                    ok = False
            if not ok:
                raise EstimatorError("the parameter prior's correlation matrix must be 6 x 6, symmetric, "
                                     "with a unit diagonal and positive definite")

    @classmethod
    def population(cls, fits, widen: float = 1.0, shrink: float = PRIOR_SHRINK) -> "ParamPrior":
        """The spread of a population of fits (HMLParams): the mean, SD (times ``widen``) and
        correlation of each parameter's logarithm over ``fits``. The fits lie along the gauge
        (a large eta with a small mu, module core.filter.coadapt_kernels), so the logarithms
        are correlated; with as few fits as parameters the sample correlation is singular, so
        it is shrunk towards independence: ``(1 - shrink) R + shrink I`` (shrink in (0, 1];
        1: independent log-normals)."""
        logs = np.log(np.maximum([f.as_array()[:N_THETA] for f in fits], _TINY))
        if len(logs) < 2:
            raise EstimatorError("a population prior needs at least two fits")
        if not (0.0 < shrink <= 1.0):
            raise EstimatorError(f"the prior's shrinkage must be in (0, 1], got {shrink!r}")
        sd = logs.std(axis=0, ddof=1)
        corr = np.eye(N_THETA)
        spread = sd > 0  # a parameter all fits share has no correlation (and stays at its value)
        if shrink < 1.0 and np.count_nonzero(spread) > 1:
            r = np.corrcoef(logs[:, spread].T)
            corr[np.ix_(spread, spread)] = (1.0 - shrink) * r + shrink * np.eye(len(r))
        return cls(tuple(logs.mean(axis=0)), tuple(widen * sd),
                   None if shrink == 1.0 else tuple(map(tuple, corr)))

    def covariance(self) -> np.ndarray:
        """The covariance of the logs (6 x 6)."""
        sd = np.asarray(self.log_sd, dtype=float)
        corr = np.eye(N_THETA) if self.log_corr is None else np.asarray(self.log_corr, dtype=float)
        return corr * np.outer(sd, sd)

    def widened_along_gauge(self, sd: float) -> "ParamPrior":
        """This prior with more spread along the gauge (``GAUGE``, module coadapt_kernels):
        ``Sigma + lam u u^T`` with ``lam = max(0, sd^2 - 1 / (u^T Sigma^-1 u))``, so that its SD
        along the gauge given the other five directions is at least ``sd`` (log units). That
        conditional SD is what a cloud keeps once the first trial has pinned the combinations
        the command law sees: for the six fits it is 0.20, set mostly by mu's narrow spread
        (0.16), which pins eta and k_P of a participant off the fits' orbit."""
        cov = self.covariance()
        try:
            precision = GAUGE @ np.linalg.solve(cov, GAUGE)
        except np.linalg.LinAlgError:
            raise EstimatorError("the prior must spread in every parameter to be widened along "
                                 "the gauge") from None
        cov = cov + max(0.0, sd * sd - 1.0 / precision) * np.outer(GAUGE, GAUGE)
        new_sd = np.sqrt(np.diag(cov))
        return ParamPrior(self.log_mean, tuple(new_sd), tuple(map(tuple, cov / np.outer(new_sd, new_sd))))

    def sample(self, n: int, rng) -> np.ndarray:
        """``n`` draws of the log parameters (n x 6)."""
        z = rng.standard_normal((n, N_THETA))
        if self.log_corr is not None:
            z = z @ np.linalg.cholesky(np.asarray(self.log_corr, dtype=float)).T
        return np.asarray(self.log_mean) + np.asarray(self.log_sd) * z


@dataclass(frozen=True)
class CoadaptSettings:
    """Tuning of the co-adaptation. learn: the parameters learned (default LEARNED; the others
    stay at the filter model's value); discount: Liu-West discount delta in (0, 1], the shrinkage
    a = (3 delta - 1) / (2 delta) (1: no move); spread_floor: smallest SD of a learned log
    parameter the move scales from (log units, >= 0), so a cloud whose weight fell on one
    particle can spread again; gauge_floor: the same along the gauge of eta, mu and k_P (SD of
    the logs along its unit direction, coadapt_kernels.floor_along_gauge; 0: none); outlier_prob:
    the likelihood's outlier probability eps in [0, 0.5] (0: Gaussian); outlier_rad: SD of the
    outlier component's extra noise per joint (rad, > 0), coadapt_kernels; expected_learning:
    W_hat learns from the expected d d^T (the particle's noise-free d plus the variance the
    perceptual noise adds, module coadapt_kernels) instead of from a private noise draw per
    particle, which the weights would punish as W_hat jitter (False: the fixed filter's noisy
    learning, for comparison); start_trials: the first trials sampled by the tempered start
    (:mod:`core.filter.tempered_start`; 0, the default: the sequential filter from the first
    sample; on simulated participants 2 makes the band far better, but its minutes of lag make
    a planning curriculum fall back while it runs, and on the real participant of
    ../shared/data the estimate then rises once: docs/estimation.md; needs expected_learning);
    start_moves: Metropolis-Hastings steps per temperature of that start (>= 1);
    trial_drift: SD of the random step of every W_hat entry at a trial's start (>= 0), in
    place of FilterSettings.trial_drift, which stays the fixed filter's (0.003): the spread the
    drift leaves sets a floor under the cloud's FME, and a third of it lets the estimate follow
    the real participant's learning (docs/estimation.md, "The trial drift sets a floor");
    island_size: particles per island (>= 0): the cloud of N is N // island_size independent
    filters (at least one; 0: one of all N), pooled with equal mass (island particle model,
    docs/estimation.md "Islands"): one cloud settles its parameters by Monte Carlo accident in
    the first trials and its band then misses, while the pool's band holds that accident's
    spread too; kp_gauge: W_hat follows each move of k_P along the approximate gauge
    (k_P / c, c W_hat) while the cloud's quadratic term is small against mu
    (coadapt_kernels.kp_gauge_share; docs/estimation.md "The k_P gauge"): for a participant
    who starts near zero the first trials fix little more than k_P W_hat, and without it the
    cloud's k_P stays where the first resamplings put it (False: the move of eta alone, as
    before 2026-12-25); lost_island_nats, lost_island_trials: an island whose log evidence
    over the last lost_island_trials trials falls more than lost_island_nats (natural log
    units, >= 0; 0: never) behind the islands' median is lost, and its particles are replaced
    by a copy of a healthy island's (:meth:`CoadaptiveFilter.replace_lost_islands`;
    docs/estimation.md "Lost islands"): islands never exchange particles otherwise, and one
    that settled on a wrong explanation in its first trials keeps its share of the pool."""

    learn: tuple = LEARNED
    discount: float = 0.9
    spread_floor: float = 0.02
    gauge_floor: float = 0.0
    outlier_prob: float = 0.01
    outlier_rad: float = 1.0
    expected_learning: bool = True
    start_trials: int = 0
    start_moves: int = 2
    trial_drift: float = 0.001
    island_size: int = 500
    kp_gauge: bool = True
    lost_island_nats: float = 250.0
    lost_island_trials: int = 5

    def __post_init__(self):
        unknown = [p for p in self.learn if p not in PARAM_NAMES]
        if unknown or not self.learn or len(set(self.learn)) != len(self.learn):
            raise EstimatorError(f"learn must name distinct parameters of {', '.join(PARAM_NAMES)}, "
                                 f"got {list(self.learn)!r}")
        if not (np.isfinite(self.discount) and 1.0 / 3.0 < self.discount <= 1.0):
            raise EstimatorError(f"discount must be a number in (1/3, 1], got {self.discount!r}")
        if not (np.isfinite(self.spread_floor) and self.spread_floor >= 0):
            raise EstimatorError(f"spread_floor must be a finite number >= 0, got {self.spread_floor!r}")
        if not (np.isfinite(self.gauge_floor) and self.gauge_floor >= 0):
            raise EstimatorError(f"gauge_floor must be a finite number >= 0, got {self.gauge_floor!r}")
        if not (0.0 <= self.outlier_prob <= 0.5):  # also NaN
            raise EstimatorError(f"outlier_prob must be a number in [0, 0.5], got {self.outlier_prob!r}")
        if not (np.isfinite(self.outlier_rad) and self.outlier_rad > 0):
            raise EstimatorError(f"outlier_rad must be a finite number > 0 (rad), got {self.outlier_rad!r}")
        if not (np.isfinite(self.trial_drift) and self.trial_drift >= 0):
            raise EstimatorError(f"trial_drift must be a finite number >= 0, got {self.trial_drift!r}")
        if not (np.isfinite(self.lost_island_nats) and self.lost_island_nats >= 0):
            raise EstimatorError(f"lost_island_nats must be a finite number >= 0 (0: never), "
                                 f"got {self.lost_island_nats!r}")
        for key, least in (("start_trials", 0), ("start_moves", 1), ("island_size", 0),
                           ("lost_island_trials", 1)):
            value = getattr(self, key)
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= least):
                raise EstimatorError(f"{key} must be an integer >= {least}, got {value!r}")
        if not isinstance(self.kp_gauge, (bool, np.bool_)):
            raise EstimatorError(f"kp_gauge must be true or false, got {self.kp_gauge!r}")
        if self.start_trials and not self.expected_learning:
            raise EstimatorError("the tempered start (start_trials > 0) needs expected_learning: with a "
                                 "private noise draw per particle the likelihood of a trial is not a function "
                                 "of the parameters; set start_trials = 0")

    def islands(self, n_particles: int) -> int:
        """How many islands a cloud of ``n_particles`` makes: n_particles // island_size, at least 1."""
        return max(1, n_particles // self.island_size) if self.island_size else 1

    @property
    def gauge_spread(self) -> float:
        """gauge_floor where eta, mu and k_P are all learned (the gauge moves all three), else 0."""
        return self.gauge_floor if {"eta", "mu", "k_P"} <= set(self.learn) else 0.0

    @property
    def follows_kp_gauge(self) -> bool:
        """kp_gauge where k_P is learned (a move of k_P is what W_hat follows), else False."""
        return bool(self.kp_gauge) and "k_P" in self.learn

    @property
    def shrink(self) -> float:
        """Liu-West shrinkage a = (3 delta - 1) / (2 delta)."""
        return (3.0 * self.discount - 1.0) / (2.0 * self.discount)

    def learned(self) -> np.ndarray:
        """True for each learned parameter (6, PARAM_NAMES order)."""
        return np.array([p in self.learn for p in PARAM_NAMES])

    def floors(self) -> np.ndarray:
        """spread_floor for each learned parameter, 0 for the others (6, PARAM_NAMES order)."""
        return np.where(self.learned(), self.spread_floor, 0.0)


@dataclass(frozen=True)
class CoadaptEstimate(FilterEstimate):
    """A :class:`FilterEstimate` with the parameter posterior: params_mean (6, weighted mean of
    each parameter, PARAM_NAMES order and units), params_lo / params_hi (its 5 % and 95 %
    weighted quantiles); outliers: samples of the trial the likelihood took for outliers (weighted outlier
    probability above 1/2)."""

    params_mean: np.ndarray = None
    params_lo: np.ndarray = None
    params_hi: np.ndarray = None
    outliers: int = 0


class CoadaptiveFilter(ParticleFilter):
    """A particle filter over W_hat and the participant's own HML parameters.

    Arguments as :class:`ParticleFilter`; ``params`` supplies the parameters not learned (and
    a, dt); ``prior`` is the population prior of the learned ones; ``coadapt`` the tuning.
    Thread-safety as in :class:`ParticleFilter`.
    """

    def __init__(self, params: HMLParams, w_hat0, phi, W, C, prior: ParamPrior,
                 settings: FilterSettings = FilterSettings(), coadapt: CoadaptSettings = CoadaptSettings(),
                 seed: int = 0):
        self.prior = prior
        self.coadapt = coadapt
        n = settings.n_particles
        #: the particles of each island (contiguous rows of the cloud's arrays, as np.array_split cuts them)
        self.islands = [slice(int(rows[0]), int(rows[-1]) + 1)
                        for rows in np.array_split(np.arange(n), coadapt.islands(n))]
        #: threads that filter the islands side by side (:meth:`use_all_cores`), or None
        self._threads = None
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 2]))
        theta = prior.sample(n, rng)
        own = np.log(np.maximum(params.as_array()[:N_THETA], _TINY))
        for a, name in enumerate(PARAM_NAMES):
            if name not in coadapt.learn:
                theta[:, a] = own[a]
        self._theta = np.ascontiguousarray(theta)
        self._outliers = 0
        #: each island's log evidence minus the islands' median, per trial of the lost-island
        #: test's window (replace_lost_islands)
        self._deficits = []
        #: the islands replaced by the lost-island test: (trial, island, the island copied, the
        #: island's summed deficit over the window in nats, < -lost_island_nats)
        self.replaced = []
        super().__init__(params, w_hat0, phi, W, C, settings, seed)
        if settings.parallel:
            self.use_all_cores()
        #: the tempered start while it lasts (its first coadapt.start_trials trials), then None
        self._start = None
        if coadapt.start_trials:
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), 4]))
            start = TemperedStart(self, self._theta, w_hat0, rng)
            self._start = start if start.moving.any() else None  # a one-point prior: nothing to sample
        if self._start is not None:
            self._w_hat = np.ascontiguousarray(self._start.w_end)
            self._last = self._summarise(-1, self._w_hat, self._logw, (n, 0, 0, 0, np.inf))

    @property
    def starting(self) -> bool:
        """True while the tempered start lasts: the next trial goes to it."""
        return self._start is not None

    def use_all_cores(self) -> None:
        """From the next trial on, filter the islands side by side, on one thread per core (at
        most one per island; nothing changes with one island). The kernel releases the GIL and
        each island writes its own rows, so the results are the same bits as on one thread.
        Called for ``FilterSettings.parallel`` and by the runner's catch-up; safe to call from
        another thread while :meth:`update` runs."""
        if len(self.islands) > 1 and self._threads is None:
            self._threads = ThreadPoolExecutor(min(len(self.islands), os.cpu_count() or 1),
                                               thread_name_prefix="coadapt-islands")

    def update(self, trial: int, t, q, x, target) -> CoadaptEstimate:
        """Filter one trial (arguments as :meth:`ParticleFilter.update`)."""
        obs = self.observations(trial, t, q, x)
        if obs is None:
            return self._last
        x, z_obs, steps = obs
        st, co = self.settings, self.coadapt
        if self._start is not None and trial < co.start_trials:
            return self._update_start(trial, x, z_obs, steps, target)
        with self._lock:
            w_hat = self._w_hat.copy()
            theta = self._theta.copy()
            logw = self._logw.copy()
        target = np.asarray(target, dtype=float)
        log_norm = np.zeros((len(self.islands), 1))  # each island's normaliser (coadapt_trial)
        start_mass = [np.logaddexp.reduce(logw[isl]) for isl in self.islands]

        def island(i, isl):
            return coadapt_trial(
                self._p, self.W, self.D, st.sigma_rad, float(co.outlier_prob), float(co.outlier_rad), z_obs, x,
                steps, target, w_hat[isl], theta[isl], logw[isl], np.uint64(trial_seed(self.seed, trial, i)),
                co.trial_drift, st.resample_below * (isl.stop - isl.start), st.roughening, st.roughening_floor,
                co.shrink, co.floors(), co.gauge_spread, co.follows_kp_gauge, st.reseed_std, self.w_hat0.reshape(8),
                co.expected_learning, True, np.full(4, np.nan), log_norm[i])

        threads = self._threads
        stats = np.array(list((threads.map if threads else map)(island, range(len(self.islands)), self.islands)))
        n_res, n_rec = stats[:, 0].sum(), stats[:, 1].sum()
        evidence = [log_norm[i, 0] + np.logaddexp.reduce(logw[isl]) - start_mass[i]
                    for i, isl in enumerate(self.islands)]
        self.replace_lost_islands(trial, np.array(evidence), w_hat, theta, logw)
        # every island sees the same samples; the pool's ESS is M^2 / sum(1 / ESS_i) for M islands
        # of equal mass, so the same of each island's smallest ESS is a lower bound of the pool's
        n_miss, min_ess = stats[0, 2], len(self.islands) ** 2 / np.sum(1.0 / np.maximum(stats[:, 3], 1e-300))
        est = self._summarise(trial, w_hat, logw, (np.nan, n_res, n_rec, n_miss, min_ess), theta,
                              round(stats[:, 4].mean()))
        with self._lock:
            self._w_hat = w_hat
            self._theta = theta
            self._logw = logw
            self._last = est
            self.trials_done = trial + 1
        return est

    def replace_lost_islands(self, trial: int, evidence, w_hat, theta, logw) -> None:
        """The lost-island test after a sequential trial, in place on the cloud's arrays.

        ``evidence`` (islands): each island's log evidence for the trial (its particle filter's
        estimate of the trial's marginal likelihood, natural log). Every island saw the same
        samples, so their differences measure how much worse one island's cloud explains them.
        An island whose differences from the median of the finite ones, summed over the last
        ``lost_island_trials`` trials, fall below ``-lost_island_nats`` is lost: its W_hat,
        parameters and weights become a copy of an island drawn at random from those not
        lost (random stream ``trial_seed(seed, trial, LOST_ISLAND_STREAM)``), and it inherits
        that island's window. From the next trial on the copy moves with its own random
        numbers. Each replacement is recorded in :attr:`replaced` as (trial, island, source,
        its window's sum in nats).
        A non-finite evidence (an island without weight) counts as -inf. With one island,
        ``lost_island_nats = 0`` or no finite evidence nothing happens. The window is not
        checkpointed: after a resume it starts empty."""
        co = self.coadapt
        evidence = np.where(np.isfinite(evidence), evidence, -np.inf)  # no weight: it explains nothing
        if len(self.islands) < 2 or not co.lost_island_nats or not np.isfinite(evidence).any():
            return
        median = np.median(evidence[np.isfinite(evidence)])
        self._deficits = (self._deficits + [evidence - median])[-co.lost_island_trials:]
        window = np.sum(self._deficits, axis=0)
        lost = np.flatnonzero(window < -co.lost_island_nats)
        healthy = np.flatnonzero(window >= -co.lost_island_nats)
        if not len(lost) or not len(healthy):
            return
        rng = np.random.default_rng(trial_seed(self.seed, trial, LOST_ISLAND_STREAM))
        for i in lost:
            j = int(rng.choice(healthy))
            src, dst = self.islands[j], self.islands[i]
            w_hat[dst], theta[dst], logw[dst] = w_hat[src], theta[src], logw[src]
            for deficit in self._deficits:
                deficit[i] = deficit[j]
            self.replaced.append((trial, int(i), j, float(window[i])))

    def _update_start(self, trial, x, z_obs, steps, target) -> CoadaptEstimate:
        """A start trial: the tempered start's cloud, with equal weights (its resamplings are
        its temperatures, its smallest ESS N / 2)."""
        theta, w_hat, temps, n_miss, n_out = self._start.add(trial, x, z_obs, steps, target)
        n = self.settings.n_particles
        logw = np.zeros(n)
        est = self._summarise(trial, w_hat, logw, (float(n), temps, 0, n_miss, n / 2), theta, n_out)
        with self._lock:
            self._w_hat = np.ascontiguousarray(w_hat)
            self._theta = np.ascontiguousarray(theta)
            self._logw = logw
            self._last = est
            self.trials_done = trial + 1
            if self.trials_done >= self.coadapt.start_trials:
                self._start = None
        return est

    def _weights(self, logw) -> np.ndarray:
        """The pool's normalised weights (N): each island's own, times 1 / islands. An island
        whose weights are all 0 has none (the others share its mass)."""
        weights = np.zeros(len(logw))
        for isl in self.islands:
            if np.isfinite(logw[isl]).any():
                normalized_weights(logw[isl], weights[isl])
        return weights / weights.sum()

    def _summarise(self, trial, w_hat, logw, stats, theta=None, outliers=0) -> CoadaptEstimate:
        """The pool's estimate; its ESS is computed here from the pooled weights (the first of
        ``stats`` is ignored)."""
        weights = self._weights(logw)
        with np.errstate(divide="ignore"):
            stats = (ess_of(np.log(weights)), *stats[1:])
        base = super()._summarise(trial, w_hat, logw, stats, weights)
        theta = self._theta if theta is None else theta
        values = np.exp(theta)
        lo = [weighted_quantile(values[:, a], weights, 0.05) for a in range(N_THETA)]
        hi = [weighted_quantile(values[:, a], weights, 0.95) for a in range(N_THETA)]
        return CoadaptEstimate(**vars(base), params_mean=weights @ values, params_lo=np.array(lo),
                               params_hi=np.array(hi), outliers=int(outliers))

    def params_cloud(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of the particles' W_hat (N x 2 x 4), their parameters (N x 6, PARAM_NAMES
        order, natural units) and normalised weights (N), all of the same trial."""
        with self._lock:
            w_hat = self._w_hat.copy()
            theta = self._theta.copy()
            logw = self._logw.copy()
        return w_hat, np.exp(theta), self._weights(logw)

    def checkpoint(self) -> dict[str, np.ndarray]:
        """:meth:`ParticleFilter.checkpoint` plus ``log_params`` (N x 6)."""
        out = super().checkpoint()
        with self._lock:
            out["log_params"] = self._theta.copy()
        return out

    def restore(self, state: dict) -> None:
        """Continue from a :meth:`checkpoint`; one without ``log_params`` (a fixed-model
        filter's) cannot be continued with co-adaptation."""
        theta = state.get("log_params")
        n = self.settings.n_particles
        if theta is None:
            raise EstimatorError("filter checkpoint holds no parameter cloud (recorded with "
                                 "estimator.coadapt = false); resume with the same [estimator] settings")
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (n, N_THETA) or not np.all(np.isfinite(theta)):
            raise EstimatorError(f"filter checkpoint's parameter cloud has shape {theta.shape} or holds "
                                 f"NaN (expected {n} x {N_THETA}); resume with the same [estimator] settings")
        with self._lock:
            self._theta = np.ascontiguousarray(theta)
            self._start = None  # its latents are not in the checkpoint: the sequential filter goes on
        super().restore(state)
