"""How well the particle filter tracks the true FME in simulated sessions.

1. The `default` participant, the filter assuming the same preset: over SEEDS x 480 trials,
   RMSE between the filter's FME mean and the true FME (acceptance: <= 0.05) and the fraction
   of trials whose true FME lies inside the filter's 90 % band (acceptance: >= 0.80).
2. The participant drawn from each `kamboj2024-sNN` preset while the filter assumes their mean
   model (the arithmetic mean of the six published fits): RMSE and coverage per preset.

Each session is a full `SessionRunner` run (filter in its worker thread, as in `simulate`).

    python benchmarks/filter_accuracy.py [--seeds 5] [--trials 480] [--particles 1000]
                                         [--trial-drift 0.003] [--presets] [--out filter_accuracy.png]
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from core.filter import FilterSettings
from core.model import HMLParams
from sessions.config import resolve
from sessions.estimation import ParticleFilterEstimator
from sessions.resources import load_preset, preset_names
from sessions.events import TrialFinished
from sessions.simulate import build_simulated


def mean_model(names):
    """A preset whose HML parameters are the mean of the named presets' (W_hat(0) of the first)."""
    presets = [load_preset(n) for n in names]
    params = HMLParams.from_array(np.mean([p.params.as_array() for p in presets], axis=0))
    return replace(presets[0], name="kamboj2024-mean", params=params,
                   provenance="mean of " + ", ".join(names))


def run_session(model: str, seed: int, trials: int, filter_preset, settings: FilterSettings):
    """(true FME, FME mean, lo, hi) per trial of one simulated session, and its wall time."""
    config = resolve({"session.seed": seed, "session.model": model,
                      "protocol.blocks": max(1, trials // 60), "protocol.trials_per_block": min(60, trials)})
    est = ParticleFilterEstimator(filter_preset, settings)
    truth = []
    session = build_simulated(config, None, estimator=est,
                              subscribers=((TrialFinished, lambda e: truth.append(e.true_fme)),))
    t0 = time.perf_counter()
    session.runner.run()
    wall = time.perf_counter() - t0
    rows = session.runner.estimates
    cols = [np.array([r[c] for r in rows]) for c in ("fme_mean", "fme_lo", "fme_hi")]
    return (np.array(truth), *cols), wall


def score(truth, mean, lo, hi):
    return float(np.sqrt(np.mean((mean - truth) ** 2))), float(np.mean((truth >= lo) & (truth <= hi)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--particles", type=int, default=FilterSettings().n_particles)
    ap.add_argument("--trial-drift", type=float, default=FilterSettings().trial_drift)
    ap.add_argument("--presets", action="store_true", help="also part 2 (the kamboj2024 presets)")
    ap.add_argument("--out", default="filter_accuracy.png", help="figure (default: in the current folder)")
    args = ap.parse_args()

    default = load_preset("default")
    settings = FilterSettings(n_particles=args.particles, trial_drift=args.trial_drift)
    runs = []
    for seed in range(1, args.seeds + 1):
        (truth, mean, lo, hi), wall = run_session("default", seed, args.trials, default, settings)
        rmse, cov = score(truth, mean, lo, hi)
        runs.append((truth, mean, lo, hi))
        blocks = ((truth >= lo) & (truth <= hi))[: len(truth) // 60 * 60].reshape(-1, 60).mean(axis=1)
        print(f"default seed {seed}: RMSE {rmse:.4f}, coverage {cov:.3f} (per block "
              f"{' '.join(f'{c:.2f}' for c in blocks)}), mean band width {np.mean(hi - lo):.3f}, "
              f"bias of the last 60 trials {np.mean((mean - truth)[-60:]):+.3f}, session wall time {wall:.1f} s",
              flush=True)
    allv = [np.concatenate([r[i] for r in runs]) for i in range(4)]
    rmse, cov = score(*allv)
    ok = rmse <= 0.05 and cov >= 0.80
    print(f"default, {args.seeds} seeds x {args.trials} trials, N = {args.particles}: RMSE {rmse:.4f} "
          f"(<= 0.05), coverage {cov:.3f} (>= 0.80): {'criteria met' if ok else 'CRITERIA NOT MET'}")

    if args.presets:
        names = [n for n in preset_names() if n.startswith("kamboj2024-s")]
        pooled = mean_model(names)
        for name in names:
            (truth, mean, lo, hi), _ = run_session(name, 1, args.trials, pooled, settings)
            r, c = score(truth, mean, lo, hi)
            print(f"participant {name}, filter {pooled.name}: RMSE {r:.4f}, coverage {c:.3f}, "
                  f"true FME {truth[0]:.3f} -> {truth[-1]:.3f}", flush=True)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth, mean, lo, hi = runs[0]
    k = np.arange(1, len(truth) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.fill_between(k, lo, hi, color="C0", alpha=0.3, label="filter 90 % band")
    ax.plot(k, mean, color="C0", label="filter FME mean")
    ax.plot(k, truth, color="k", lw=1, ls="--", label="true FME")
    ax.set_xlabel("trial")
    ax.set_ylabel("FME")
    ax.set_title(f"default participant, seed 1, N = {args.particles}: RMSE {score(*runs[0])[0]:.3f}, "
                 f"coverage {score(*runs[0])[1]:.2f}", fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
