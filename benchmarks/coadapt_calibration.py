"""Is the co-adapted filter's band honest when the participant is drawn from its own prior?

The acceptance run (coadapt_accuracy.py) asks for 90 % band coverage of at least 0.80 for each
of seven fixed participants; a Bayesian band is calibrated only on average over the population
its prior describes, and six published fits are the tails of a six-dimensional log-normal as much
as its centre. This benchmark separates the two causes of a miss. It draws ``--participants``
virtual participants from exactly the priors the filter starts from: the six HML parameters from
the population prior (:func:`sessions.estimation.population_prior`, the defaults of
docs/estimation.md, or the options of :func:`coadapt_accuracy.add_coadapt_arguments`), and the
start ``W_hat(0) = s R(theta) W`` from the "rotation" prior (theta uniform in degrees, s uniform
in [0, ``prior_scale_max``]; without that prior's N(0, prior_std^2) offsets per entry, 0.02 by
default, which a preset's misaligned start cannot express). Each is written as a preset TOML in a temporary folder, simulated
(random curriculum, ``--trials`` trials), and filtered by the co-adapted filter (N =
``--particles``). If the filter is correct, the mean coverage over such participants is near
0.90; if it is far below, the band is too narrow by the filter's fault (Monte Carlo, the
approximations of its model), not the prior's.

Printed per participant: its parameters, the RMSE and coverage of the FME band, and whether
gamma's 90 % band at trial 240 holds the true gamma; then the mean coverage, the coverage of the
first and second half of the trials, and the fraction of gamma bands that hold.

    python benchmarks/coadapt_calibration.py [--participants 20] [--first 1] [--trials 480]
        [--particles 4000] [tuning and prior options, --help]
        [--csv coadapt_calibration.csv]
    python benchmarks/coadapt_calibration.py --table a.csv,b.csv
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from core.filter.coadapt import PARAM_NAMES, CoadaptiveFilter
from sessions.config import POPULATION

from coadapt_accuracy import (add_coadapt_arguments, keep_rows, prior_from, read_rows, record,  # noqa: E402
                              run_filter, settings_from)
from filter_accuracy import mean_model, score  # noqa: E402  (benchmarks/ is on sys.path)

PRESET = """[preset]
name = "drawn-{index}"
description = "A participant drawn from the co-adapted filter's priors (benchmarks/coadapt_calibration.py)"
provenance = "Drawn: parameters from the population prior, W_hat(0) = s R(theta) W from the rotation prior"

[params]
{params}
a = 10.0
dt = 0.01

[initial]
rotation_deg = {theta:.6f}
scale = {scale:.6f}

[sensor]
noise_rad = 0.003
"""


def draw(index: int, prior, scale_max: float) -> tuple[str, dict]:
    """Participant ``index``'s preset text and its drawn values (seeded by the index alone)."""
    rng = np.random.default_rng([20261224, index])
    theta = np.exp(prior.sample(1, rng)[0])
    rotation = rng.uniform(-180.0, 180.0)
    scale = rng.uniform(0.0, scale_max)
    values = dict(zip(PARAM_NAMES, map(float, theta)), rotation_deg=rotation, scale=scale)
    params = "\n".join(f"{n} = {v:.8g}" for n, v in zip(PARAM_NAMES, theta))
    return PRESET.format(index=index, params=params, theta=rotation, scale=scale), values


def participant_row(index, folder, pooled, prior, settings, co_settings, n_trials) -> dict:
    """Draw, simulate and filter participant ``index``; its CSV row, printed as well."""
    text, values = draw(index, prior, settings.prior_scale_max)
    path = Path(folder) / f"drawn-{index}.toml"
    path.write_text(text, encoding="utf-8")
    mapping, trials, truth = record(str(path), index, n_trials)
    f = CoadaptiveFilter(pooled.params, pooled.w_hat0(mapping.W), mapping.phi, mapping.W, mapping.C,
                         prior, settings, co_settings, seed=index)
    ests, speed = run_filter(f, trials)
    mean, lo, hi = (np.array([getattr(e, c) for e in ests]) for c in ("fme_mean", "fme_lo", "fme_hi"))
    half = len(truth) // 2
    inside = (truth >= lo) & (truth <= hi)
    g, k240 = PARAM_NAMES.index("gamma"), min(239, len(ests) - 1)
    row = dict(participant=index, **values, trials=len(truth))
    row["rmse"], row["coverage"] = score(truth, mean, lo, hi)
    row["coverage_first_half"] = float(inside[:half].mean())
    row["coverage_second_half"] = float(inside[half:].mean())
    row["fme_first"], row["fme_last"] = float(truth[0]), float(truth[-1])
    row["gamma_240"] = float(ests[k240].params_mean[g])
    row["gamma_band_holds"] = int(ests[k240].params_lo[g] <= values["gamma"] <= ests[k240].params_hi[g])
    row["samples_per_s"] = speed
    shown = " ".join(f"{n} {values[n]:.3g}" for n in PARAM_NAMES)
    print(f"participant {index}: {shown} theta {values['rotation_deg']:.0f} s {values['scale']:.2f} | "
          f"FME {row['fme_first']:.2f} -> {row['fme_last']:.2f} | RMSE {row['rmse']:.4f} coverage "
          f"{row['coverage']:.3f} ({row['coverage_first_half']:.2f}, {row['coverage_second_half']:.2f}) | "
          f"gamma at {k240 + 1} {row['gamma_240']:.4g}, band holds {bool(row['gamma_band_holds'])}",
          flush=True)
    return row


def print_summary(rows):
    """Means over the participants of rows as written to the CSV."""
    col = lambda key: np.array([float(r[key]) for r in rows])  # noqa: E731
    cov = col("coverage")
    print(f"\n{len(rows)} participants drawn from the filter's priors: mean coverage {cov.mean():.3f} "
          f"(median {np.median(cov):.3f}; {np.sum(cov >= 0.8)} of {len(rows)} at 0.80 or more), first half "
          f"{col('coverage_first_half').mean():.3f}, second half {col('coverage_second_half').mean():.3f}; "
          f"mean RMSE {col('rmse').mean():.4f}; gamma's band at trial 240 holds it for "
          f"{int(col('gamma_band_holds').sum())} of {len(rows)} (a calibrated filter: about 0.90 each)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=20)
    ap.add_argument("--first", type=int, default=1, help="index of the first participant drawn")
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--particles", type=int, default=4000)
    add_coadapt_arguments(ap)
    ap.add_argument("--csv", default="coadapt_calibration.csv", help="per-participant rows (current folder)")
    ap.add_argument("--table", help="only print the summary of these CSVs (comma-separated)")
    args = ap.parse_args()
    if args.table:
        print_summary(read_rows(args.table))
        return

    pooled, prior = mean_model(list(POPULATION)), prior_from(args)
    settings, co_settings = settings_from(args)
    with tempfile.TemporaryDirectory() as folder:
        rows = keep_rows(args.csv, (participant_row(index, folder, pooled, prior, settings, co_settings, args.trials)
                                    for index in range(args.first, args.first + args.participants)))
    print_summary(rows)


if __name__ == "__main__":
    main()
