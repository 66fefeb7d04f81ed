"""The `default` preset under the random curriculum: true FME per trial, 10 seeds.

Checks the preset's acceptance criteria (issue 10): the true FME starts between 0.9 and 1.5,
the mean FME crosses 0.2 between trial 200 and trial 450 of 480, trials last 1 to 6 s (block
medians), and the median SoT of block 8 is below that of block 1. Prints the figures and draws
them (``--out``, default fme_default.png in the current folder; docs/fme_default.png is this
figure). The particle filter is off: it does not change what a random session does.

    python benchmarks/fme_curve.py [--seeds 10] [--model default] [--out fme_default.png]
"""
from __future__ import annotations

import argparse

import numpy as np

from sessions.config import resolve
from sessions.simulate import run_without_file


def run_seed(model: str, seed: int, trials: int = 480):
    """True FME, duration and SoT per trial of one simulated session (nothing written)."""
    config = resolve({"session.seed": seed, "session.model": model, "estimator.enabled": False,
                      "protocol.blocks": trials // 60, "protocol.trials_per_block": 60})
    rows = run_without_file(config)
    return rows["fme0"], rows["fme"], rows["duration"], rows["sot"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--model", default="default")
    ap.add_argument("--out", default="fme_default.png")
    args = ap.parse_args()
    runs = [run_seed(args.model, s) for s in range(1, args.seeds + 1)]
    fme0 = np.array([r[0] for r in runs])
    fme = np.array([r[1] for r in runs])
    dur = np.array([r[2] for r in runs])
    sot = np.array([r[3] for r in runs])
    mean = fme.mean(axis=0)
    below = np.flatnonzero(mean < 0.2)
    cross = int(below[0]) + 1 if len(below) else None
    block_dur = np.median(dur.reshape(len(runs), 8, 60), axis=(0, 2))
    sot1, sot8 = np.median(sot[:, :60]), np.median(sot[:, -60:])
    print(f"model {args.model}, {args.seeds} seeds: true FME at the start of training {fme0.min():.3f} to "
          f"{fme0.max():.3f}; mean FME crosses 0.2 at trial {cross}; final {mean[-1]:.3f}")
    print("median trial duration per block (s): " + " ".join(f"{d:.2f}" for d in block_dur))
    print(f"median SoT block 1 {sot1:.3f}, block 8 {sot8:.3f}")
    ok = cross is not None and 200 <= cross <= 450 and 0.9 <= fme0.min() and fme0.max() <= 1.5 and block_dur.min() >= 1 and block_dur.max() <= 6 and sot8 < sot1
    print("criteria met" if ok else "CRITERIA NOT MET")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=120)
    trials = np.arange(1, fme.shape[1] + 1)
    for f in fme:
        ax.plot(trials, f, color="0.75", lw=0.8)
    ax.plot(trials, mean, color="C0", lw=2, label=f"mean of {args.seeds} seeds")
    ax.axhline(0.2, color="C3", ls="--", lw=1, label="FME = 0.2")
    if cross:
        ax.axvline(cross, color="C3", lw=1)
        ax.annotate(f"crosses at trial {cross}", (cross, 0.2), xytext=(cross + 15, 0.55),
                    arrowprops=dict(arrowstyle="->"))
    for b in range(1, 8):
        ax.axvline(60 * b + 0.5, color="0.9", lw=0.6, zorder=0)
    ax.set(xlabel="trial", ylabel="true FME", ylim=(0, max(1.05, float(fme.max()) * 1.05)), xlim=(1, fme.shape[1]),
           title=f"'{args.model}' preset, random curriculum")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
