"""Co-adapted against fixed mean-model filter on participants who are not the filter's model.

For each participant preset (`default` and every `kamboj2024-sNN`) and seed, one simulated
session (random curriculum, 480 trials) is recorded once; both filters then filter the same
trials, starting from the population: the fixed filter assumes the mean model (arithmetic mean
of the six published fits, as benchmarks/filter_accuracy.py), the co-adapted one learns all six
parameters from the prior of their spread (sessions.estimation.population_prior). Printed per
preset: RMSE of the FME mean against the true FME (acceptance <= 0.05) and the fraction of
trials whose true FME lies in the 90 % band (acceptance >= 0.80), side by side; the co-adapted
filter's gamma posterior mean at trial 240 against the participant's gamma (acceptance: within
a factor 1.5) and whether its 90 % band then holds the true gamma; and the filters' speed (samples
per second at N particles on one core).
Both filters run at N = 4000 by default, the particle count docs/estimation.md asks for with
`coadapt = true` (at 1000 the co-adapted cloud degenerates). `--first-seed` lets two processes
share one preset's seeds.

    python benchmarks/coadapt_accuracy.py [--presets default,kamboj2024-s01,...] [--seeds 5]
        [--first-seed 1] [--trials 480] [--particles 4000] [tuning and prior options, --help]
        [--csv coadapt_accuracy.csv]
    python benchmarks/coadapt_accuracy.py --table a.csv,b.csv
"""
from __future__ import annotations

import argparse
import csv
import time

import numpy as np

from core.filter import FilterSettings, ParticleFilter
from core.filter.coadapt import PARAM_NAMES, PRIOR_SHRINK, CoadaptSettings, CoadaptiveFilter
from core.estimator import Estimator
from sessions.config import POPULATION, resolve
from sessions.events import TrialFinished
from sessions.estimation import population_prior
from sessions.resources import load_preset, preset_names
from sessions.simulate import build_simulated

from filter_accuracy import mean_model, score  # noqa: E402  (benchmarks/ is on sys.path)


class Recorder(Estimator):
    """An estimator that keeps every trial's samples (and estimates nothing)."""

    def __init__(self):
        self.trials = []

    def begin(self, mapping, seed):
        self.mapping = mapping

    def update(self, trial):
        self.trials.append((trial.t, trial.q, trial.x, trial.target))
        return {}

def record(model: str, seed: int, trials: int):
    """(mapping, [(t, q, x, target)], true FME per trial) of one simulated session."""
    return record_with_w_hat(model, seed, trials)[:3]


def record_with_w_hat(model: str, seed: int, trials: int):
    """:func:`record` and the participant's true W_hat (2 x 4) after each trial."""
    config = resolve({"session.seed": seed, "session.model": model, "estimator.enabled": False,
                      "protocol.blocks": max(1, trials // 60), "protocol.trials_per_block": min(60, trials)})
    rec = Recorder()
    truth, w_hats = [], []

    def on_trial(event):
        truth.append(event.true_fme)
        w_hats.append(np.array(event.true_w_hat))

    session = build_simulated(config, None, estimator=rec, subscribers=((TrialFinished, on_trial),))
    session.runner.run()
    return rec.mapping, rec.trials, np.array(truth), w_hats


def run_filter(f, trials):
    """Estimates per trial, and the filter's speed (samples per second)."""
    t0 = time.perf_counter()
    ests = [f.update(k, *tr) for k, tr in enumerate(trials)]
    wall = time.perf_counter() - t0
    return ests, sum(len(tr[0]) for tr in trials) / wall


def keep_rows(path, rows) -> list[dict]:
    """Write each row of the iterable ``rows`` to the CSV ``path`` as it comes (a killed run
    keeps the rows done; the columns are the first row's); returns them as a list."""
    done = []
    with open(path, "w", newline="") as fh:
        out = None
        for row in rows:
            if out is None:
                out = csv.DictWriter(fh, fieldnames=list(row))
                out.writeheader()
            done.append(row)
            out.writerow(row)
            fh.flush()
    print(f"wrote {path}")
    return done


def read_rows(paths: str) -> list[dict]:
    """The rows of the CSVs ``paths`` (comma-separated) as :func:`keep_rows` wrote them."""
    rows = []
    for path in paths.split(","):
        with open(path, newline="") as fh:
            rows += list(csv.DictReader(fh))
    return rows


def print_table(rows):
    """The per-preset table (means over seeds) of docs/estimation.md, from rows as written to the CSV."""
    print("\n| participant | fixed RMSE | fixed coverage | co-adapted RMSE | co-adapted coverage | "
          "true gamma | gamma at trial 240 (mean of seeds) | within x1.5 (seeds) | "
          "gamma's 90 % band at trial 240 holds it (seeds) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in dict.fromkeys(x["preset"] for x in rows):
        r = [x for x in rows if x["preset"] == name]
        mean = lambda key: np.mean([float(x[key]) for x in r])  # noqa: E731
        ratio = np.array([float(x["gamma_240"]) / float(x["gamma_true"]) for x in r])
        ok = np.sum((ratio <= 1.5) & (ratio >= 1 / 1.5))
        held = sum(float(x["gamma_240_lo"]) <= float(x["gamma_true"]) <= float(x["gamma_240_hi"]) for x in r)
        print(f"| {name} | {mean('rmse_fixed'):.3f} | {mean('coverage_fixed'):.2f} | "
              f"{mean('rmse_coadapt'):.3f} | {mean('coverage_coadapt'):.2f} | "
              f"{float(r[0]['gamma_true']):.4f} | {mean('gamma_240'):.4f} | {ok}/{len(r)} | {held}/{len(r)} |")


def add_coadapt_arguments(ap):
    """The co-adapted filter's tuning options, shared by the co-adaptation benchmarks
    (:func:`settings_from`), with the parameter prior's (:func:`add_prior_arguments`)."""
    co, st = CoadaptSettings(), FilterSettings()
    ap.add_argument("--learn", default=",".join(co.learn), help=f"parameters learned, of {','.join(PARAM_NAMES)}")
    ap.add_argument("--discount", type=float, default=co.discount)
    ap.add_argument("--spread-floor", type=float, default=co.spread_floor)
    ap.add_argument("--gauge-floor", type=float, default=co.gauge_floor)
    ap.add_argument("--outlier-prob", type=float, default=co.outlier_prob)
    ap.add_argument("--outlier-rad", type=float, default=co.outlier_rad)
    ap.add_argument("--start-trials", type=int, default=co.start_trials, help="trials of the tempered start (0: none)")
    ap.add_argument("--trial-drift", type=float, default=st.trial_drift,
                    help="SD of the random step of every W_hat entry per trial, the fixed filter's")
    ap.add_argument("--coadapt-drift", type=float, default=co.trial_drift, help="the same, the co-adapted filter's")
    ap.add_argument("--island-size", type=int, default=co.island_size,
                    help="particles per island of the co-adapted filter (0: one cloud of all)")
    ap.add_argument("--kp-gauge", action=argparse.BooleanOptionalAction, default=co.kp_gauge,
                    help="W_hat follows each move of k_P along the k_P gauge (coadapt_kp_gauge)")
    ap.add_argument("--lost-island-nats", type=float, default=co.lost_island_nats,
                    help="the lost-island test's threshold, nats (coadapt_lost_island_nats; 0: off)")
    ap.add_argument("--lost-island-trials", type=int, default=co.lost_island_trials,
                    help="its window, trials (coadapt_lost_island_trials)")
    add_prior_arguments(ap)


def settings_from(args, **filter_settings):
    """(FilterSettings, CoadaptSettings) of the options of :func:`add_coadapt_arguments`;
    filter_settings: further FilterSettings fields (n_particles from ``--particles``)."""
    settings = FilterSettings(n_particles=args.particles, trial_drift=args.trial_drift, **filter_settings)
    co = CoadaptSettings(learn=tuple(args.learn.split(",")), discount=args.discount, spread_floor=args.spread_floor,
                         gauge_floor=args.gauge_floor, outlier_prob=args.outlier_prob, outlier_rad=args.outlier_rad,
                         start_trials=args.start_trials, trial_drift=args.coadapt_drift,
                         island_size=args.island_size, kp_gauge=args.kp_gauge,
                         lost_island_nats=args.lost_island_nats, lost_island_trials=args.lost_island_trials)
    return settings, co


def add_prior_arguments(ap):
    """The parameter prior's options, shared by the co-adaptation benchmarks (:func:`prior_from`)."""
    ap.add_argument("--prior-shrink", type=float, default=PRIOR_SHRINK,
                    help="shrinkage of the parameter prior's correlation towards independence, "
                    "in (0, 1]; 1: independent log-normals")
    ap.add_argument("--prior-widen", type=float, default=1.0,
                    help="the parameter prior's SDs times this (the six fits' spread: 1)")
    ap.add_argument("--prior-gauge-sd", type=float, default=0.0,
                    help="raise the prior's SD along the gauge, given the rest, to this (log units; "
                    "0: as the fits give it, ParamPrior.widened_along_gauge)")


def prior_from(args):
    """The population prior the options of :func:`add_prior_arguments` ask for."""
    prior = population_prior(POPULATION, shrink=args.prior_shrink, widen=args.prior_widen)
    return prior.widened_along_gauge(args.prior_gauge_sd) if args.prior_gauge_sd > 0 else prior


def session_row(name, seed, n_trials, pooled, prior, settings, co_settings) -> dict:
    """Record one session of preset ``name`` and filter it with both filters; its CSV row,
    printed as well."""
    g = PARAM_NAMES.index("gamma")
    true_gamma = load_preset(name).params.gamma
    mapping, trials, truth = record(name, seed, n_trials)
    common = (pooled.w_hat0(mapping.W), mapping.phi, mapping.W, mapping.C)
    fixed, v_fixed = run_filter(ParticleFilter(pooled.params, *common, settings, seed), trials)
    co_filter = CoadaptiveFilter(pooled.params, *common, prior, settings, co_settings, seed)
    co, v_co = run_filter(co_filter, trials)
    row = {"preset": name, "seed": seed, "trials": len(truth)}
    for tag, ests in (("fixed", fixed), ("coadapt", co)):
        cols = [np.array([getattr(e, c) for e in ests]) for c in ("fme_mean", "fme_lo", "fme_hi")]
        row[f"rmse_{tag}"], row[f"coverage_{tag}"] = score(truth, *cols)
    k240 = min(239, len(co) - 1)
    row["gamma_true"] = true_gamma
    row["gamma_240"] = float(co[k240].params_mean[g])
    row["gamma_240_lo"] = float(co[k240].params_lo[g])
    row["gamma_240_hi"] = float(co[k240].params_hi[g])
    row["gamma_last"] = float(co[-1].params_mean[g])
    row["samples_per_s_fixed"], row["samples_per_s_coadapt"] = v_fixed, v_co
    row["islands_replaced"] = len(co_filter.replaced)
    print(f"{name} seed {seed}: fixed RMSE {row['rmse_fixed']:.4f} coverage {row['coverage_fixed']:.3f} | "
          f"co-adapted RMSE {row['rmse_coadapt']:.4f} coverage {row['coverage_coadapt']:.3f} | gamma "
          f"true {true_gamma:.4f}, at trial {k240 + 1} {row['gamma_240']:.4f} "
          f"[{row['gamma_240_lo']:.4f}, {row['gamma_240_hi']:.4f}], last {row['gamma_last']:.4f} | "
          f"speed {v_fixed:.0f} / {v_co:.0f} samples/s | islands replaced {row['islands_replaced']}", flush=True)
    return row


def main():
    names = ["default"] + [n for n in preset_names() if n.startswith("kamboj2024-s")]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default=",".join(names))
    ap.add_argument("--seeds", type=int, default=5, help="seeds per preset")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--particles", type=int, default=4000)
    add_coadapt_arguments(ap)
    ap.add_argument("--csv", default="coadapt_accuracy.csv", help="per-session rows (current folder)")
    ap.add_argument("--table", help="only print the table of these CSVs (comma-separated), "
                    "e.g. of two processes that shared the presets")
    args = ap.parse_args()
    if args.table:
        print_table(read_rows(args.table))
        return

    pooled = mean_model(list(POPULATION))
    prior = prior_from(args)
    settings, co_settings = settings_from(args)
    rows = keep_rows(args.csv, (session_row(name, seed, args.trials, pooled, prior, settings, co_settings)
                                for name in args.presets.split(",")
                                for seed in range(args.first_seed, args.first_seed + args.seeds)))
    print_table(rows)


if __name__ == "__main__":
    main()
