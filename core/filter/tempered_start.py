"""The co-adapted filter's first trials, sampled by an SMC sampler with adaptive tempering.

An option (``[estimator] coadapt_start_trials``, 0 by default): on simulated participants it
makes the band far more honest; but the estimates of its trials come minutes late, during which
a curriculum that plans on the belief (SNMPC) falls back, and on the real participant of
../shared/data the estimate then rises once, where without it it never does
(docs/estimation.md).

Why: the first trial fixes the combinations of parameters and W_hat(0) that the command law sees
so sharply that the sequential filter resamples 30 to 130 times within it. Each resampling at a
tiny effective sample size puts the cloud at one Monte Carlo accident of a place along the
directions the trial leaves open, and static parameters never leave it: the band after the
trial is narrower than the posterior and misses the truth in two of three filter seeds
(``benchmarks/coadapt_first_trial.py``, docs/estimation.md).

How: while the history is short, the state of a particle is static: its learned log
parameters and the latents of its W_hat(0) (the "rotation" prior's ``a = s (cos theta,
sin theta)`` and the 8 offsets N(0, prior_std^2); the "preset" prior's offsets alone). Without
the trial drift and with expected learning the W_hat that follows is a deterministic function
of these and the observations, so the likelihood of the data so far is exact for any particle:
one pass of the filter's kernel without resampling, with G held at the cloud's value at the
trial's start and the kernel's log normaliser added back, so that a particle's likelihood does
not depend on the other particles of its pass. The data enter like new batches in Chopin's IBIS
sampler ("A sequential particle filter method for static models", Biometrika 89, 2002), in
stages: a trial's first n / 2^j samples, j = J, ..., 1, 0 (:func:`stages`), so that the first
samples, cheap to pass over, remove the prior's hopeless regions before the long passes come.
Within a stage the new samples' likelihood is raised to a power that grows from 0 to 1 in steps
that keep the effective sample size at N / 2 (adaptive tempering; Del Moral, Doucet & Jasra,
"Sequential Monte Carlo samplers", JRSS B 68, 2006; Jasra et al., Scand. J. Stat. 38, 2011);
after each step the cloud is resampled and moved by random-walk Metropolis-Hastings steps whose
target is the prior times the likelihood of the data before the stage times the tempered one of
the stage's samples. The proposal's covariance is the cloud's own, scaled by 2.38 / sqrt(d)
(Roberts, Gelman & Gilks 1997), the scale adapted to keep the acceptance rate in [0.15, 0.35].
After the start the cloud has equal weights and the sequential filter continues from its W_hat.

Cost: per temperature ``start_moves`` passes of N proposals over the start trials so far (the
stage's trial once up to the stage's end and, while tempering, once up to its start), so the
k-th start trial costs about k + 1.5 times its temperatures times start_moves trials of
filtering: 12 to 55 s per start trial at N = 2000 in the benchmarks (``benchmarks/bench_coadapt.py``).
The session's estimator thread does it; the GUI and the game go on, and the estimates of the
first trials come late. Pure numerics like the rest of :mod:`core.filter`.
"""
from __future__ import annotations

import numpy as np

from core.errors import EstimatorError
from core.filter.coadapt_kernels import N_THETA, cloud_g, coadapt_trial, natural_params
from core.filter.kernels import ess_of, systematic_indices
from core.filter.particle import scaled_rotations, trial_seed

#: Acceptance rates the proposal's scale is steered between (Roberts, Gelman & Gilks 1997: about
#: 0.23 is efficient for a random walk in many dimensions).
ACCEPT_LOW, ACCEPT_HIGH = 0.15, 0.35


#: Samples of a trial's first stage at least: the stages are the trial's samples halved until
#: shorter than twice this (module docstring).
FIRST_STAGE = 8


def stages(n_samples: int) -> list[int]:
    """The samples of a trial each stage ends at: ..., n / 4, n / 2, n (integer halvings, the
    first at least FIRST_STAGE long unless the trial is shorter)."""
    out = [n_samples]
    while out[-1] // 2 >= FIRST_STAGE:
        out.append(out[-1] // 2)
    return out[::-1]


class TemperedStart:
    """The start of one :class:`core.filter.coadapt.CoadaptiveFilter` ``f`` (its settings,
    priors and kernel inputs); ``theta`` (N x 6): the filter's initial log parameters, a draw
    of its prior; ``centre`` (2 x 4): the "preset" prior's W_hat(0); ``rng``: a numpy
    Generator for the latents, the tempering and the moves.

    :meth:`add` takes one start trial after the other and returns the cloud after it.
    """

    def __init__(self, f, theta: np.ndarray, centre, rng: np.random.Generator):
        self.f = f
        self.centre = np.asarray(centre, dtype=float)
        self.rng = rng
        st = f.settings
        n = len(theta)
        # a learned parameter without prior spread stays at its value (its prior is a point)
        self.learned = f.coadapt.learned() & (np.asarray(f.prior.log_sd) > 0)
        self.prior_mean = np.asarray(f.prior.log_mean)[self.learned]
        self.prior_prec = np.linalg.inv(f.prior.covariance()[np.ix_(self.learned, self.learned)])
        self.rotation = st.prior == "rotation"
        angle = rng.uniform(-np.pi, np.pi, n)
        scale = rng.uniform(0.0, st.prior_scale_max, n) if self.rotation else np.zeros(n)
        self.theta = np.array(theta, dtype=float)
        self.lat = np.concatenate([(scale * np.cos(angle))[:, None], (scale * np.sin(angle))[:, None],
                                   st.prior_std * rng.standard_normal((n, 8))], axis=1)
        self.moving = np.concatenate([self.learned, [self.rotation] * 2, [st.prior_std > 0] * 8])
        self.trials = []  # (trial, x, z_obs, steps, target, G diagonal) of the start trials so far
        self.w_end = self.w_hat0(self.lat)  # each particle's W_hat after the data so far
        self.done = np.zeros(n)  # each particle's log likelihood of the data before the stage
        self.mark = 0  # samples of the last trial in self.done
        self.step = 2.38 / np.sqrt(max(1, np.count_nonzero(self.moving)))

    def w_hat0(self, lat: np.ndarray) -> np.ndarray:
        """W_hat(0) (n x 2 x 4) of the latents (n x 10)."""
        f = self.f
        if self.rotation:
            centre = scaled_rotations(f.W, np.hypot(lat[:, 0], lat[:, 1]), np.arctan2(lat[:, 1], lat[:, 0]))
        else:
            centre = np.broadcast_to(self.centre, (len(lat), 2, 4))
        return centre + lat[:, 2:].reshape(-1, 2, 4)

    def log_prior(self, theta: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """Log prior density (up to a constant) of the learned log parameters and the latents:
        the population's log-normal, a uniform s in [0, prior_scale_max] and angle (density
        1 / |a| in the plane of ``a``), N(0, prior_std^2) offsets."""
        st = self.f.settings
        d = theta[:, self.learned] - self.prior_mean
        out = -0.5 * np.einsum("ni,ij,nj->n", d, self.prior_prec, d)
        if st.prior_std > 0:
            out = out - 0.5 * np.sum(lat[:, 2:] ** 2, axis=1) / st.prior_std ** 2
        if self.rotation:
            radius = np.hypot(lat[:, 0], lat[:, 1])
            inside = (radius > 0) & (radius < st.prior_scale_max)
            out = np.where(inside, out - np.log(np.where(inside, radius, 1.0)), -np.inf)
        return out

    def loglik(self, theta: np.ndarray, lat: np.ndarray, upto: int, mark: int | None = None):
        """Log likelihood per particle of the start trials so far, the last one up to sample
        ``upto`` (absolute: each particle's own, whatever the batch), and each particle's W_hat
        there; unless ``mark`` is None also the log likelihood of the same with the last trial
        up to sample ``mark`` instead (0: the earlier trials alone). -inf for a particle the
        Euler step cannot integrate. Also the last trial's (missing samples, outlier samples)
        as the kernel counts them."""
        n = len(theta)
        w_hat = np.ascontiguousarray(self.w_hat0(lat))
        th = np.ascontiguousarray(theta)
        total = np.zeros(n)
        for trial, x, z, steps, target, g in self.trials[:-1]:
            total += self._pass(trial, x, z, steps, target, g, w_hat, th)[0]
        trial, x, z, steps, target, g = self.trials[-1]
        at_mark = None if mark is None else total.copy()
        if mark:
            at_mark += self._pass(trial, x[:mark], z[:mark], steps[:mark], target, g, w_hat.copy(), th)[0]
        ll, counts = self._pass(trial, x[:upto], z[:upto], steps[:upto], target, g, w_hat, th)
        total += ll
        total[~np.all(np.isfinite(w_hat.reshape(n, 8)), axis=1)] = -np.inf
        return total, at_mark, w_hat, counts

    def _pass(self, trial, x, z, steps, target, g, w_hat, theta):
        """One trial's log likelihood per particle (w_hat advanced in place), and the kernel's
        (missing, outlier) counts."""
        f = self.f
        st, co = f.settings, f.coadapt
        logw, norm = np.zeros(len(theta)), np.zeros(1)
        _, _, n_miss, _, n_out = coadapt_trial(
            f._p, f.W, f.D, st.sigma_rad, float(co.outlier_prob), float(co.outlier_rad), np.ascontiguousarray(z),
            np.ascontiguousarray(x), np.ascontiguousarray(steps), target, w_hat, theta, logw,
            np.uint64(trial_seed(f.seed, trial)), 0.0, 0.0, st.roughening, st.roughening_floor, co.shrink,
            co.floors(), co.gauge_spread, co.follows_kp_gauge, st.reseed_std,
            np.ascontiguousarray(f.w_hat0.reshape(8)), True, False, g, norm)
        ll = logw + norm[0]
        ll[~np.isfinite(ll)] = -np.inf  # NaN: a W_hat that overflowed in an earlier trial
        return ll, (n_miss, n_out)

    def _g(self) -> np.ndarray:
        """The diagonal of G (4) of the cloud as it is (equal weights), as the kernel takes it
        from the cloud at a trial's start; fixed for the trial, so that every pass gives each
        particle the same likelihood."""
        n = len(self.theta)
        pe = np.empty((n, 8))
        natural_params(np.ascontiguousarray(self.theta), self.f._p, pe)
        g = np.zeros(4)
        cloud_g(np.ascontiguousarray(self.w_end), pe, np.full(n, 1.0 / n), np.empty(8), g)
        return g

    def add(self, trial: int, x, z_obs, steps, target):
        """Add start trial ``trial`` (its observations as the filter's kernel takes them) and
        sample the posterior of all start trials so far. Returns (log parameters N x 6, W_hat
        after the trial N x 2 x 4, temperatures, missing samples, outlier samples); the cloud
        has equal weights."""
        self.trials.append((trial, x, z_obs, steps, np.asarray(target, dtype=float), self._g()))
        self.mark = 0
        temps, counts = 0, (0, 0)
        for upto in stages(len(z_obs)):
            new, _, self.w_end, counts = self.loglik(self.theta, self.lat, upto)
            if not np.any(np.isfinite(new)):
                raise EstimatorError(f"no particle of the co-adapted filter's start could follow trial {trial + 1} "
                                     "(every W_hat overflowed); check the model's parameters and the mapping")
            phi = 0.0
            while phi < 1.0:
                delta = self._next_step(new - self.done, 1.0 - phi)
                phi, temps = (1.0 if delta >= 1.0 - phi else phi + delta), temps + 1
                new = new[self._resample(delta * (new - self.done))]
                for _ in range(self.f.coadapt.start_moves):
                    new = self._move(phi, new, upto)
            self.done, self.mark = new, upto
        return self.theta.copy(), self.w_end.copy(), temps, *counts

    def _next_step(self, ll: np.ndarray, most: float) -> float:
        """The largest temperature step up to ``most`` whose weights keep the effective sample
        size at N / 2 (bisection on the step)."""
        n = len(ll)
        if ess_of(most * ll) >= n / 2:
            return most
        lo, hi = 0.0, most
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ess_of(mid * ll) >= n / 2 else (lo, mid)
        return max(lo, 1e-12)

    def _resample(self, logw: np.ndarray) -> np.ndarray:
        """Systematic resampling of the cloud (and its cached likelihood and W_hat) by ``logw``;
        returns the ancestors' indices."""
        n = len(logw)
        w = np.exp(logw - np.max(logw))
        idx = np.empty(n, dtype=np.int64)
        systematic_indices(w / w.sum(), self.rng.uniform(), idx)
        self.theta, self.lat, self.done, self.w_end = self.theta[idx], self.lat[idx], self.done[idx], self.w_end[idx]
        return idx

    def _move(self, phi: float, new: np.ndarray, upto: int):
        """One Metropolis-Hastings step of every particle, targeting the prior times the
        likelihood of the data before this stage (``self.done``) times that of the stage's
        samples (``new - done``) to the power ``phi``; the proposal's scale follows the
        acceptance rate. Returns the particles' likelihood up to ``upto``."""
        n = len(self.theta)
        state = np.concatenate([self.theta, self.lat], axis=1)
        cols = np.flatnonzero(self.moving)
        cov = np.atleast_2d(np.cov(state[:, cols].T)) + 1e-12 * np.eye(len(cols))
        proposal = state.copy()
        proposal[:, cols] += self.step * self.rng.standard_normal((n, len(cols))) @ np.linalg.cholesky(cov).T
        new_theta, new_lat = proposal[:, :N_THETA], proposal[:, N_THETA:]
        tempered = phi < 1.0
        p_new, p_done, w_end, _ = self.loglik(new_theta, new_lat, upto, self.mark if tempered else None)
        with np.errstate(invalid="ignore"):  # -inf - -inf: both outside the support
            if tempered:
                log_a = (1.0 - phi) * (p_done - self.done) + phi * (p_new - new)
            else:
                log_a = p_new - new
            log_a += self.log_prior(new_theta, new_lat) - self.log_prior(self.theta, self.lat)
        take = (np.log(self.rng.uniform(size=n)) < log_a) & np.isfinite(p_new)
        self.theta[take], self.lat[take], self.w_end[take] = new_theta[take], new_lat[take], w_end[take]
        new = np.where(take, p_new, new)
        if tempered:
            self.done = np.where(take, p_done, self.done)
        rate = float(take.mean())
        if rate < ACCEPT_LOW:
            self.step *= 0.7
        elif rate > ACCEPT_HIGH:
            self.step /= 0.7
        return new
