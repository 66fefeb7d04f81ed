"""The co-adapted filter's posterior after the first trial, sequential against tempered: is the
sequential filter's band a Monte Carlo accident?

The first trial fixes the parameters the command law sees so sharply that the sequential filter
resamples 30 to 130 times within it (``coadapt_trace.py`` prints the count). Each resampling
with a tiny effective sample size places the cloud somewhere on the directions the trial leaves
open, and the static parameters never leave that place. This benchmark makes the place
visible: for each ``--filter-seeds`` it prints the posterior after trial 1 of one recorded
session by the sequential filter (``start_trials = 0``) and by the tempered start
(:mod:`core.filter.tempered_start`: an SMC sampler with stages, adaptive tempering and
Metropolis-Hastings moves whose target is the whole trial's likelihood; its correctness is
tested against a grid posterior in tests/core/test_tempered_start.py). If the sequential
filter's bands from different seeds do not overlap while the tempered ones do, the sequential
band is a Monte Carlo accident, not the posterior.

    python benchmarks/coadapt_first_trial.py [--preset default | --drawn 5] [--seed 1]
        [--filter-seeds 1,2,3] [--particles 4000] [--learn eta,mu,k_P] [--centre truth|population]
        [--moves 2]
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
from core.filter.particle import weighted_quantile
from core.model import fme
from sessions.config import POPULATION
from sessions.resources import load_preset

from coadapt_accuracy import population_prior, record  # noqa: E402  (benchmarks/ is on sys.path)
from coadapt_calibration import draw  # noqa: E402
from filter_accuracy import mean_model  # noqa: E402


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
    ap.add_argument("--moves", type=int, default=CoadaptSettings().start_moves,
                    help="Metropolis-Hastings steps per temperature of the tempered start")
    args = ap.parse_args()

    learn = tuple(args.learn.split(","))
    settings = FilterSettings(n_particles=args.particles)
    coadapt = CoadaptSettings(learn=learn, start_moves=args.moves)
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
        for tag, start in (("sequential", 0), ("tempered", 1)):
            f = CoadaptiveFilter(true, pooled.w_hat0(mapping.W), phi, mapping.W, C, prior, settings,
                                 dataclasses.replace(coadapt, start_trials=start), seed=fseed)
            t0 = time.perf_counter()
            est = f.update(0, *trials[0])
            w_hat, values, weights = f.params_cloud()
            what = "resamplings" if start == 0 else "temperatures"
            describe(f"{tag} ({est.resampled} {what}, {time.perf_counter() - t0:.1f} s)", values,
                     np.array([fme(C, w, phi) for w in w_hat]), weights, true.as_array(), learn)


if __name__ == "__main__":
    main()
