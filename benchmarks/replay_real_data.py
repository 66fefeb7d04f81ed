"""Replay the real session in ../shared/data through the particle filter and plot its FME
estimate (docs/replay_real_data.png).

The file's C and Phi are the mapping; C is not exactly W Phi, so W = C pinv(Phi) and the FME
keeps the part of C outside the synergies (it cannot fall below ||C - W Phi|| / ||C||, 0.53 on
this file). The filter assumes the participant's own published fit (preset kamboj2024-s01,
this file is that participant) unless --model names another. The glove reports whole degrees
(steps of 0.0175 rad), so the angle noise SD is set to --sigma-rad (default 0.01 rad: the
quantisation, 0.005 rad, plus slack for the model's misfit). No ground truth exists for real
data: the script prints the estimate per block beside the reach error, a model-free measure.

    python benchmarks/replay_real_data.py [--data ../shared/data/kamboj2024_subject01.mat]
        [--model kamboj2024-s01] [--particles 2000] [--sigma-rad 0.01] [--out replay_real_data.png]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from core.filter import FilterSettings, ParticleFilter
from core.game import reach_error
from hardware.public_mat import read_public_mat
from sessions.resources import load_preset

ROOT = Path(__file__).resolve().parents[1]


def load(path):
    """The file's mapping and its trials in order: (C, Phi, [(t, q (T x n), x (T x 2), target)])."""
    d = read_public_mat(path)
    return d.C, d.phi, [(t.t, t.q, t.x, t.target) for t in d.trials]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "kamboj2024_subject01.mat"))
    ap.add_argument("--model", default="kamboj2024-s01")
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--sigma-rad", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="replay_real_data.png", help="figure (default: in the current folder)")
    args = ap.parse_args()

    C, phi, trials = load(args.data)
    W = C @ np.linalg.pinv(phi)
    preset = load_preset(args.model)
    settings = FilterSettings(n_particles=args.particles, sigma_rad=args.sigma_rad, prior="preset")
    pf = ParticleFilter(preset.params, preset.w_hat0(W), phi, W, C, settings, seed=args.seed)
    floor = np.linalg.norm(C - W @ phi, 2) / np.linalg.norm(C, 2)
    t0 = time.perf_counter()
    ests = [pf.update(k, *tr) for k, tr in enumerate(trials)]
    wall = time.perf_counter() - t0
    samples = sum(len(tr[0]) for tr in trials)
    mean = np.array([e.fme_mean for e in ests])
    lo = np.array([e.fme_lo for e in ests])
    hi = np.array([e.fme_hi for e in ests])
    re = np.array([reach_error(t - t[0], x, target) for t, _, x, target in trials])
    print(f"{len(trials)} trials, {samples} samples filtered in {wall:.1f} s ({samples / wall:.0f} samples/s), "
          f"N = {args.particles}, model {preset.name}, sigma_rad {args.sigma_rad}")
    print(f"FME floor (C outside the synergies) {floor:.3f}; estimate trial 1 {mean[0]:.3f} "
          f"[{lo[0]:.3f}, {hi[0]:.3f}], trial {len(trials)} {mean[-1]:.3f} [{lo[-1]:.3f}, {hi[-1]:.3f}]")
    print("block  FME mean  band width  RE median  resampled/trial  recovered")
    for b in range(len(trials) // 60):
        sl = slice(60 * b, 60 * b + 60)
        print(f"{b + 1:>5}  {mean[sl].mean():>8.3f}  {np.mean(hi[sl] - lo[sl]):>10.3f}  {np.median(re[sl]):>9.3f}"
              f"  {np.mean([e.resampled for e in ests[sl]]):>15.1f}  {sum(e.recovered for e in ests[sl]):>9}")
    print(f"final W_hat estimate {np.round(ests[-1].w_hat_mean, 3).tolist()}; W = {np.round(W, 3).tolist()}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(1, len(trials) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.fill_between(k, lo, hi, color="C0", alpha=0.3, label="90 % band")
    ax.plot(k, mean, color="C0", label="FME estimate (mean)")
    ax.axhline(floor, color="gray", ls=":", label="floor: C outside the synergies")
    ax2 = ax.twinx()
    ax2.plot(k, np.convolve(re, np.ones(20) / 20, mode="same"), color="C3", lw=0.8, alpha=0.7)
    ax2.set_ylabel("reach error, 20-trial mean (units)", color="C3")
    ax.set_xlabel("trial")
    ax.set_ylabel("FME")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"Real data (kamboj2024 subject 01), filter model {preset.name}, N = {args.particles}",
                 fontsize=9)
    ax.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
