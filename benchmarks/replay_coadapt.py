"""Replay the real session in ../shared/data through the fixed and the co-adapted filter; plot
both FME estimates beside the reach error and the co-adapted gamma posterior
(docs/replay_coadapt.png).

The fixed filter is the one of benchmarks/replay_real_data.py (model kamboj2024-s01, this
participant's own published fit, its W_hat(0) as the prior centre). The co-adapted filter
starts from the same W_hat prior but from the population prior over the parameters (the
spread of the six published fits), the parameters it does not learn at the population's mean.
No ground truth exists for real data; the reach error (RE) is the model-free measure the
estimate should follow. Acceptance: the block means of the co-adapted FME estimate do not rise
from block to block, and their Spearman correlation with the block means of RE is >= 0.8.

    python benchmarks/replay_coadapt.py [--data ../shared/data/kamboj2024_subject01.mat]
        [--particles 4000] [--sigma-rad 0.01] [tuning and prior options, --help] [--out replay_coadapt.png]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from core.filter import ParticleFilter
from core.filter.coadapt import PARAM_NAMES, CoadaptiveFilter
from core.game import reach_error
from sessions.config import POPULATION
from sessions.resources import load_preset

from coadapt_accuracy import add_coadapt_arguments, prior_from, settings_from  # noqa: E402  (benchmarks/ is on sys.path)
from filter_accuracy import mean_model  # noqa: E402
from replay_real_data import ROOT, load  # noqa: E402


def block_means(v, size=60):
    return np.array([v[i:i + size].mean() for i in range(0, len(v) // size * size, size)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "kamboj2024_subject01.mat"))
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--sigma-rad", type=float, default=0.01)
    ap.add_argument("--prior", default="preset", help='W_hat(0) prior of both filters: "preset" or "rotation"')
    add_coadapt_arguments(ap)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="replay_coadapt.png", help="figure (default: in the current folder)")
    args = ap.parse_args()

    C, phi, trials = load(args.data)
    W = C @ np.linalg.pinv(phi)
    own = load_preset("kamboj2024-s01")
    pooled = mean_model(list(POPULATION))
    settings, co_settings = settings_from(args, sigma_rad=args.sigma_rad, prior=args.prior)
    prior = prior_from(args)
    filters = {
        "fixed (own fit s01)": ParticleFilter(own.params, own.w_hat0(W), phi, W, C, settings, seed=args.seed),
        "co-adapted (population)": CoadaptiveFilter(pooled.params, own.w_hat0(W), phi, W, C,
                                                    prior, settings, co_settings,
                                                    seed=args.seed),
    }
    re = np.array([reach_error(t - t[0], x, target) for t, _, x, target in trials])
    re_blocks = block_means(re)
    samples = sum(len(tr[0]) for tr in trials)
    results = {}
    for name, f in filters.items():
        t0 = time.perf_counter()
        ests = [f.update(k, *tr) for k, tr in enumerate(trials)]
        wall = time.perf_counter() - t0
        mean = np.array([e.fme_mean for e in ests])
        fb = block_means(mean)
        rho = stats.spearmanr(fb, re_blocks).statistic
        falls = bool(np.all(np.diff(fb) <= 0))
        results[name] = (ests, mean)
        print(f"{name}: {samples / wall:.0f} samples/s; block means of the FME estimate "
              f"{' '.join(f'{v:.3f}' for v in fb)}; never rising: {falls}; Spearman with block RE {rho:.3f}")
    print(f"block means of RE {' '.join(f'{v:.3f}' for v in re_blocks)}")
    co = results["co-adapted (population)"][0]
    g = PARAM_NAMES.index("gamma")
    for name in PARAM_NAMES:
        a = PARAM_NAMES.index(name)
        print(f"  {name}: final posterior mean {co[-1].params_mean[a]:.4g} "
              f"[{co[-1].params_lo[a]:.4g}, {co[-1].params_hi[a]:.4g}] (published fit {own.params.as_array()[a]:.4g})")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(1, len(trials) + 1)
    fig, (ax, axg) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, height_ratios=(3, 2))
    for (name, (ests, mean)), color in zip(results.items(), ("C7", "C0")):
        ax.fill_between(k, [e.fme_lo for e in ests], [e.fme_hi for e in ests], color=color, alpha=0.25)
        ax.plot(k, mean, color=color, label=f"FME estimate, {name}")
    ax2 = ax.twinx()
    ax2.plot(k, np.convolve(re, np.ones(20) / 20, mode="same"), color="C3", lw=0.8, alpha=0.7)
    ax2.set_ylabel("reach error, 20-trial mean (units)", color="C3")
    ax.set_ylabel("FME (90 % bands shaded)")
    ax.set_ylim(0, 1.05)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(f"Real data (kamboj2024 subject 01), N = {args.particles}", fontsize=9)
    axg.fill_between(k, [e.params_lo[g] for e in co], [e.params_hi[g] for e in co], color="C0", alpha=0.25,
                     label="90 % band")
    axg.plot(k, [e.params_mean[g] for e in co], color="C0", label="posterior mean of gamma")
    axg.axhline(own.params.gamma, color="k", ls="--", lw=0.8, label="published fit (s01)")
    axg.set_yscale("log")
    axg.set_xlabel("trial")
    axg.set_ylabel("gamma")
    axg.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
