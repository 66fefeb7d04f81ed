"""``filters``: the paper's filter comparison (Appendix) - EKF, UKF and particle filter over
the same model, Monte Carlo runs of one trial with a perturbed initial state; prints the error
statistics and saves the figure of the final W_hat error distributions."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from core.errors import ConfigError


def add_parser(sub):
    p = sub.add_parser("filters", help="compare EKF, UKF and particle filter (consistency analysis)")
    p.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (default 100)")
    p.add_argument("--samples", type=int, default=300, help="samples of the trial at 100 Hz (default 300)")
    p.add_argument("--perturb", type=float, default=0.1,
                   help="SD of the initial W_hat perturbation per entry (default 0.1)")
    p.add_argument("--particles", type=int, default=1000, help="particle filter size (default 1000)")
    p.add_argument("--model", default="default", help="model preset of learner and filters (default: default)")
    p.add_argument("--warmup-trials", type=int, default=60,
                   help="trials the learner practises before the analysed one (default 60)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default="filter_comparison.png",
                   help="figure to write (.png; default filter_comparison.png in the current folder)")
    p.set_defaults(run=run)


def synthetic_mapping(seed: int):
    """The calibration the simulated participant produces: each posture of the library held
    with tremor (0.012 rad) and glove noise (0.003 rad), 80 samples each."""
    from core.calibration import calibrate
    from sessions.resources import load_postures

    rng = np.random.default_rng(seed)
    postures = load_postures()
    samples = np.vstack([q + np.hypot(0.012, 0.003) * rng.standard_normal((80, len(q)))
                         for q in postures.values()])
    labels = [name for name in postures for _ in range(80)]
    return calibrate(samples, labels)


def learner_after(preset, mapping, trials, seed):
    """The learner's W_hat after ``trials`` trials of random targets (synergy rollouts)."""
    from core.game import TARGETS
    from core.rollout import synergy_trial

    rng = np.random.default_rng(seed)
    w = preset.w_hat0(mapping.W)
    x = np.array([2.5, 2.5])
    xs = np.empty((3001, 2))
    p = preset.params.as_array()
    for k in range(trials):
        synergy_trial(p, mapping.W, mapping.D, x, w, TARGETS[rng.integers(4)], int(rng.integers(2**31)), 3001, xs)
    return w


def run(args) -> int:
    from core.filter.compare import FILTERS, consistency_analysis
    from sessions.resources import load_preset

    if args.runs < 1 or args.samples < 10 or args.particles < 2 or not args.perturb > 0:
        raise ConfigError("--runs >= 1, --samples >= 10, --particles >= 2 and --perturb > 0 are needed")
    out = Path(args.out)
    if not out.parent.exists():
        raise ConfigError(f"folder {out.parent} does not exist; create it or choose another --out")
    preset = load_preset(args.model)
    mapping = synthetic_mapping(args.seed)
    w_true = learner_after(preset, mapping, args.warmup_trials, args.seed)
    print(f"learner W_hat after {args.warmup_trials} trials: {np.round(w_true, 3).tolist()}", flush=True)
    res = consistency_analysis(preset.params, mapping, w_true, runs=args.runs, samples=args.samples,
                               perturb=args.perturb, particles=args.particles, seed=args.seed)
    print(f"{args.runs} runs of one {args.samples / 100:.1f} s trial, initial error "
          f"median {np.median(res.initial_error):.3f}")
    print(f"{'filter':<6} {'median |W err|':>15} {'IQR':>15} {'mean':>8} {'median FME err':>15} {'diverged':>9}")
    for name in FILTERS:
        e = res.w_error[name]
        ok = np.isfinite(e)
        q1, q2, q3 = np.percentile(e[ok], [25, 50, 75]) if ok.any() else (np.nan,) * 3
        print(f"{name:<6} {q2:>15.4f} {q1:>7.4f}-{q3:<7.4f} {np.mean(e[ok]):>8.4f} "
              f"{np.median(res.fme_error[name][ok]):>15.4f} {int((~ok).sum()):>9}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    finite = np.concatenate([res.w_error[k][np.isfinite(res.w_error[k])] for k in FILTERS])
    hi = float(np.percentile(finite, 99)) if len(finite) else 1.0
    bins = np.linspace(0, hi, 30)
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2), sharey=True)
    for ax, name, color in zip(axes, FILTERS, ("C3", "C1", "C0")):
        e = res.w_error[name]
        ax.hist(np.clip(e[np.isfinite(e)], 0, hi), bins=bins, color=color)
        ax.axvline(np.median(res.initial_error), color="k", ls="--", lw=1, label="initial error (median)")
        ax.set_title(f"({'abc'[FILTERS.index(name)]}) {name}: median {np.nanmedian(e):.3f}", fontsize=9)
        ax.set_xlabel("final ||W_hat error||_F")
    axes[0].set_ylabel(f"runs (of {args.runs})")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Final W_hat estimation error over {args.runs} Monte Carlo runs of one trial", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}", file=sys.stdout)
    return 0
