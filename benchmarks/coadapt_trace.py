"""The co-adapted filter's posterior, trial by trial, on one simulated participant: where the
FME band goes wrong and which parameters take it there (a diagnosis, not an acceptance figure).

One session of ``--preset`` (random curriculum, ``--trials`` trials, session seed ``--seed``) is
recorded, then filtered (filter seed ``--filter-seed``; coadapt_accuracy uses the session's seed)
by the co-adapted filter learning ``--learn``; the parameters not learned are held at the
participant's own true values with ``--others truth``, at the population mean (what the acceptance
run does) with ``--others mean``. The prior is the population's spread
(:func:`sessions.estimation.population_prior`), centred on the population's mean (``--centre
population``) or on the participant's true parameters (``--centre truth``: the same spread and
correlation, so only the data decide whether the cloud stays there).
Printed at chosen trials: the true FME, the estimate and its 90 % band, the resamplings of
the trial, and each parameter's posterior mean and 90 % band, with the true values on top;
at the end the run's RMSE and band coverage.

    python benchmarks/coadapt_trace.py [--preset kamboj2024-s01] [--seed 3] [--filter-seed 1]
        [--particles 1000] [--learn gamma,sigma_q] [--others truth|mean] [--centre population|truth]
        [--discount 0.9] [--spread-floor 0.02] [--outlier-prob 0.01] [--outlier-rad 1] [--noisy-learning]
        [--trial-drift 0.003] [--resample-below 0.5] [--prior-shrink 0.2] [--prior-widen 1]
        [--prior-gauge-sd 0] [--island-size 500] [--kp-gauge] [--lost-island-nats 250] [--quiet]
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from core.filter import FilterSettings
from core.filter.coadapt import PARAM_NAMES, CoadaptiveFilter
from sessions.config import POPULATION
from sessions.resources import load_preset

from coadapt_accuracy import add_coadapt_arguments, prior_from, record, settings_from  # noqa: E402  (benchmarks/ is on sys.path)
from filter_accuracy import mean_model, score  # noqa: E402

SHOWN = (0, 1, 2, 5, 10, 20, 40, 80, 160, 240, 320, 400, 479)  #: trials printed (0-based)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="kamboj2024-s01")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--filter-seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--others", choices=("truth", "mean"), default="mean",
                    help="the parameters not learned: the participant's own or the population mean")
    ap.add_argument("--centre", choices=("population", "truth"), default="population",
                    help="centre of the parameter prior (its spread is the population's)")
    ap.add_argument("--noisy-learning", action="store_true", help="expected_learning = False")
    ap.add_argument("--resample-below", type=float, default=FilterSettings().resample_below,
                    help="resample when the ESS falls below this fraction of N")
    add_coadapt_arguments(ap)
    ap.add_argument("--quiet", action="store_true", help="print only the RMSE and coverage")
    args = ap.parse_args()

    true = load_preset(args.preset).params
    pooled = mean_model(list(POPULATION))
    prior = prior_from(args)
    if args.centre == "truth":
        prior = dataclasses.replace(prior, log_mean=tuple(np.log(true.as_array()[:len(PARAM_NAMES)])))
    mapping, trials, truth = record(args.preset, args.seed, args.trials)
    settings, co = settings_from(args, resample_below=args.resample_below)
    base = true if args.others == "truth" else pooled.params
    f = CoadaptiveFilter(base, pooled.w_hat0(mapping.W), mapping.phi, mapping.W, mapping.C, prior,
                         settings, dataclasses.replace(co, expected_learning=not args.noisy_learning),
                         seed=args.filter_seed)
    print("true     " + " ".join(f"{n} {v:.3g}" for n, v in zip(PARAM_NAMES, true.as_array())))
    rows = []
    for k, tr in enumerate(trials):
        e = f.update(k, *tr)
        rows.append((e.fme_mean, e.fme_lo, e.fme_hi))
        if not args.quiet and (k in SHOWN or k == len(trials) - 1):
            print(f"{k + 1:4d} FME {truth[k]:.3f} est {e.fme_mean:.3f} [{e.fme_lo:.3f}, {e.fme_hi:.3f}] "
                  f"res {e.resampled:2d} | " + " ".join(
                      f"{n} {m:.3g} [{lo:.3g}, {hi:.3g}]" for n, m, lo, hi, in
                      zip(PARAM_NAMES, e.params_mean, e.params_lo, e.params_hi) if n in args.learn),
                  flush=True)
    rmse, coverage = score(truth, *np.array(rows).T)
    print(f"RMSE {rmse:.4f}, coverage of the 90 % band {coverage:.3f}")


if __name__ == "__main__":
    main()
