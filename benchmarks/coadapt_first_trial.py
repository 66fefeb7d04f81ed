"""The co-adapted filter's posterior after the first trial against a reference: is its band a
Monte Carlo accident?

The first trial fixes the parameters the command law sees so sharply that the filter
resamples 30 to 130 times within it (``coadapt_trace.py`` prints the count). Each resampling
with a tiny effective sample size places the cloud somewhere on the directions the trial leaves
open, and the static parameters never leave that place. This benchmark makes the place
visible: for each ``--filter-seeds`` it prints the filter's posterior after trial 1 of one
recorded session, and beside it a reference posterior of the same trial by an SMC sampler
with adaptive tempering (Del Moral, Doucet & Jasra, "Sequential Monte Carlo samplers", JRSS B
68, 2006): from the same priors (the population prior of the parameters, W_hat(0) = s R(theta)
W + N(0, prior_std^2) with its latents s, theta and the 8 offsets), the trial's likelihood is
raised to a power that grows from 0 to 1 in steps that keep the effective sample size at N/2;
after each step the cloud is resampled and moved by ``--mh`` random-walk Metropolis-Hastings
steps whose target is that tempered posterior (the likelihood of the whole trial for every
proposal, by the filter's own kernel without resampling or drift). If the filter's bands
from different seeds do not overlap while the reference's do, the filter's band is a Monte
Carlo accident, not the posterior. This is a diagnosis (a reference at 10 to 60 times the
filter's cost), not the filter.

    python benchmarks/coadapt_first_trial.py [--preset default | --drawn 5] [--seed 1]
        [--filter-seeds 1,2,3] [--particles 4000] [--learn eta,mu,k_P] [--centre truth|population]
        [--mh 3]
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from core.filter import FilterSettings
from core.filter.coadapt import PARAM_NAMES, CoadaptSettings, CoadaptiveFilter
from core.filter.coadapt_kernels import coadapt_trial
from core.filter.kernels import systematic_indices
from core.filter.particle import scaled_rotations, trial_seed, weighted_quantile
from core.model import fme
from sessions.config import POPULATION
from sessions.resources import load_preset

from coadapt_accuracy import population_prior, record  # noqa: E402  (benchmarks/ is on sys.path)
from coadapt_calibration import draw  # noqa: E402
from filter_accuracy import mean_model  # noqa: E402


class FirstTrial:
    """Trial 1 of a session as the filter ``f`` (a fresh CoadaptiveFilter) sees it, the filter's
    priors, and its kernel's likelihood of the trial for any particles."""

    def __init__(self, f: CoadaptiveFilter, trial):
        self.f = f
        self.mask = np.array([n in f.coadapt.learn for n in PARAM_NAMES])
        self.prior_mean = np.asarray(f.prior.log_mean)[self.mask]
        self.prior_prec = np.linalg.inv(f.prior.covariance()[np.ix_(self.mask, self.mask)])
        self.own = np.log(f.params.as_array()[:len(PARAM_NAMES)])
        self.x, self.z, self.steps = f.observations(0, *trial[:3])
        self.target = np.asarray(trial[3], dtype=float)

    def w_hat0(self, lat):
        """W_hat(0) (n x 2 x 4) of the latents (n x 10): scale s, angle theta, 8 offsets."""
        return scaled_rotations(self.f.W, lat[:, 0], lat[:, 1]) + lat[:, 2:].reshape(-1, 2, 4)

    def log_prior(self, theta, lat):
        """Log prior density (up to a constant) of the learned log parameters and the latents."""
        d = theta[:, self.mask] - self.prior_mean
        st = self.f.settings
        inside = (lat[:, 0] > 0) & (lat[:, 0] < st.prior_scale_max)
        offsets = -0.5 * np.sum(lat[:, 2:] ** 2, axis=1) / st.prior_std ** 2
        return np.where(inside, -0.5 * np.einsum("ni,ij,nj->n", d, self.prior_prec, d) + offsets, -np.inf)

    def log_likelihood(self, theta, lat):
        """Log likelihood of the trial per particle (one additive constant for the batch) and
        the particles' W_hat at its end."""
        w_hat, th = np.ascontiguousarray(self.w_hat0(lat)), np.ascontiguousarray(theta.copy())
        logw = np.zeros(len(theta))
        f = self.f
        st, co = f.settings, f.coadapt
        coadapt_trial(f.params.as_array(), f.W, f.D, st.sigma_rad, co.outlier_prob, co.outlier_rad, self.z,
                      self.x, self.steps, self.target, w_hat, th, logw, np.uint64(trial_seed(f.seed, 0)),
                      0.0, 0.0, st.roughening, st.roughening_floor, co.shrink, co.floors(), co.gauge_spread,
                      st.reseed_std, np.zeros(8), co.expected_learning)
        if not np.array_equal(th, theta):  # the kernel resampled a particle it could not integrate
            raise RuntimeError("a particle's W_hat overflowed in the likelihood pass")
        logw[~np.isfinite(logw)] = -np.inf
        return logw, w_hat


def ess(logw):
    w = np.exp(logw - logw.max())
    return w.sum() ** 2 / np.sum(w ** 2)


def tempered(ft: FirstTrial, n: int, mh: int, rng):
    """The reference: (log parameters n x 6, W_hat after the trial n x 2 x 4, temperatures, MH
    acceptance rate)."""
    st = ft.f.settings
    theta = np.tile(ft.own, (n, 1))
    theta[:, ft.mask] = ft.prior_mean + rng.standard_normal((n, ft.mask.sum())) @ np.linalg.cholesky(
        np.linalg.inv(ft.prior_prec)).T
    lat = np.concatenate([rng.uniform(0, st.prior_scale_max, (n, 1)), rng.uniform(-np.pi, np.pi, (n, 1)),
                          st.prior_std * rng.standard_normal((n, 8))], axis=1)
    ll, _ = ft.log_likelihood(theta, lat)
    phi, temps, accepted = 0.0, 0, []
    scale = 2.38 / np.sqrt(ft.mask.sum() + lat.shape[1])
    while phi < 1.0:
        lo, hi = 0.0, 1.0 - phi
        if ess(hi * ll) < n / 2:  # the largest step keeping the ESS at n / 2 (bisection)
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ess(mid * ll) >= n / 2 else (lo, mid)
            hi = max(lo, 1e-12)
        phi, temps = min(1.0, phi + hi), temps + 1
        w = np.exp(hi * (ll - ll.max()))
        idx = np.empty(n, dtype=np.int64)
        systematic_indices(w / w.sum(), rng.uniform(), idx)
        theta, lat, ll = theta[idx], lat[idx], ll[idx]
        for _ in range(mh):
            chol = np.linalg.cholesky(np.atleast_2d(np.cov(theta[:, ft.mask].T)) + 1e-12 * np.eye(ft.mask.sum()))
            new_theta = theta.copy()
            new_theta[:, ft.mask] += scale * rng.standard_normal((n, ft.mask.sum())) @ chol.T
            new_lat = lat + scale * (lat.std(axis=0) + 1e-12) * rng.standard_normal(lat.shape)
            new_lat[:, 1] = (new_lat[:, 1] + np.pi) % (2 * np.pi) - np.pi
            both, _ = ft.log_likelihood(np.concatenate([theta, new_theta]), np.concatenate([lat, new_lat]))
            log_a = (phi * (both[n:] - both[:n]) + ft.log_prior(new_theta, new_lat) - ft.log_prior(theta, lat))
            take = np.log(rng.uniform(size=n)) < log_a
            theta[take], lat[take] = new_theta[take], new_lat[take]
            ll = np.where(take, both[n:] - both[:n] + ll, ll)  # the batch constant cancels in the difference
            accepted.append(take.mean())
    _, w_end = ft.log_likelihood(theta, lat)
    return theta, w_end, temps, float(np.mean(accepted))


def describe(tag, values, fmes, weights, true, names):
    """One line: the FME and the learned parameters' weighted mean and 90 % band."""
    def band(v):
        return weights @ v, weighted_quantile(v, weights, 0.05), weighted_quantile(v, weights, 0.95)
    parts = [f"FME {band(fmes)[0]:.3f} [{band(fmes)[1]:.3f}, {band(fmes)[2]:.3f}]"]
    for a, name in enumerate(PARAM_NAMES):
        if name in names:
            m, lo, hi = band(values[:, a])
            hold = "" if lo <= true[a] <= hi else " (misses)"
            parts.append(f"{name} {m:.3g} [{lo:.3g}, {hi:.3g}]{hold}")
    print(f"  {tag:<9} " + " ".join(parts), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="default")
    ap.add_argument("--drawn", type=int, help="participant K of coadapt_calibration.py instead of --preset")
    ap.add_argument("--seed", type=int, default=1, help="session seed")
    ap.add_argument("--filter-seeds", default="1,2,3")
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--learn", default="eta,mu,k_P", help="learned; the others at the participant's own values")
    ap.add_argument("--centre", choices=("truth", "population"), default="truth",
                    help="centre of the parameter prior (its spread is the population's)")
    ap.add_argument("--mh", type=int, default=3, help="Metropolis-Hastings steps per temperature")
    args = ap.parse_args()

    learn = tuple(args.learn.split(","))
    settings, coadapt = FilterSettings(n_particles=args.particles), CoadaptSettings(learn=learn)
    prior = population_prior(POPULATION)
    with tempfile.TemporaryDirectory() as folder:
        model = args.preset
        if args.drawn is not None:
            model = str(Path(folder) / f"drawn-{args.drawn}.toml")
            Path(model).write_text(draw(args.drawn, prior, settings.prior_scale_max)[0], encoding="utf-8")
        true = load_preset(model).params
        mapping, trials, truth = record(model, args.seed, 1)
    if args.centre == "truth":
        prior = dataclasses.replace(prior, log_mean=tuple(np.log(true.as_array()[:len(PARAM_NAMES)])))
    print(f"{model if args.drawn is None else f'drawn participant {args.drawn}'}, session seed {args.seed}, "
          f"N = {args.particles}, learned {', '.join(learn)}, prior centred on the {args.centre}; "
          f"true FME after trial 1 {truth[0]:.3f}, true " +
          " ".join(f"{n} {v:.3g}" for n, v in zip(PARAM_NAMES, true.as_array()) if n in learn))
    pooled = mean_model(list(POPULATION))
    phi, C = mapping.phi, mapping.C
    for fseed in map(int, args.filter_seeds.split(",")):
        print(f"filter seed {fseed}:")
        f = CoadaptiveFilter(true, pooled.w_hat0(mapping.W), phi, mapping.W, C, prior, settings, coadapt, seed=fseed)
        t0 = time.perf_counter()
        est = f.update(0, *trials[0])
        w_hat, values, weights = f.params_cloud()
        describe(f"filter ({est.resampled} resamplings, {time.perf_counter() - t0:.1f} s)", values,
                 np.array([fme(C, w, phi) for w in w_hat]), weights, true.as_array(), learn)
        t0 = time.perf_counter()
        ft = FirstTrial(CoadaptiveFilter(true, pooled.w_hat0(mapping.W), phi, mapping.W, C, prior, settings,
                                         coadapt, seed=fseed), trials[0])
        theta, w_end, temps, acc = tempered(ft, args.particles, args.mh, np.random.default_rng([fseed, 7]))
        describe(f"reference ({temps} temperatures, MH acceptance {acc:.2f}, {time.perf_counter() - t0:.0f} s)",
                 np.exp(theta), np.array([fme(C, w, phi) for w in w_end]), np.full(len(theta), 1.0 / len(theta)),
                 true.as_array(), learn)


if __name__ == "__main__":
    main()
