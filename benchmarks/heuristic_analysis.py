"""Why the performance heuristic is slower than random on ``default``: what it picks and what
its cost follows.

Runs the heuristic (the paper's rule, and the variants named by ``--variants``) and the random
curriculum on the simulated ``default`` participant (no filter: neither uses a belief), with
the same seeds, and prints for each:

- trials to FME 0.2 (mean and 95 % t interval);
- how the picks spread over the 12 target pairs (share of the most-played pair, entropy of the
  pair distribution in bits, uniform = log2 12 = 3.58; the three most played pairs, with the
  targets numbered as in core.game.TARGETS and the movement's length in game units);
- how well the movements excite the cursor plane: the smallest eigenvalue share of the sum of
  unit movement directions' outer products over the first 200 trials (0.5 = every direction
  equally, 0 = one axis only). The misaligned learner learns the part of its error along the
  directions it moves in, so a curriculum that keeps to one axis leaves the other unlearned;
- what the heuristic's pair cost follows: Spearman correlation, over the pairs at trial 200, of
  Cost_p with the pair's movement length (geometry) and with the true FME drop those trials
  produced (learning).

    python benchmarks/heuristic_analysis.py [--runs 10] [--variants window=20]
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy import stats

from core.game import TARGETS
from sessions.config import resolve
from sessions.events import TrialFinished
from sessions.simulate import build_simulated
from core.intervals import mean_ci
from sessions.study import trials_to_fme_threshold

PAIRS = [(a, b) for a in range(4) for b in range(4) if a != b]


def run(curriculum: str, settings: dict, seed: int, trials: int = 480):
    """Per trial: (start, target), the decision's pair costs, true FME before and after."""
    config = resolve({"session.seed": seed, "session.curriculum": curriculum,
                      "protocol.blocks": trials // 60, "protocol.trials_per_block": 60,
                      "curriculum": {"settings": settings}, "estimator.enabled": False})
    rows = {"pair": [], "fme": [], "re": [], "sot": []}

    def listen(event):
        summary = event.summary
        rows["pair"].append((summary.start, summary.target))
        rows["fme"].append(event.true_fme)
        rows["re"].append(summary.re)
        rows["sot"].append(summary.sot)

    session = build_simulated(config, None, subscribers=((TrialFinished, listen),))
    session.runner.run()
    return {k: np.array(v) for k, v in rows.items()}


def excitation(pairs, upto: int = 200) -> float:
    """Smallest eigenvalue share of sum_k u_k u_k^T, u_k the unit direction of trial k's move."""
    M = np.zeros((2, 2))
    for a, b in pairs[:upto]:
        u = TARGETS[b] - TARGETS[a]
        u = u / np.linalg.norm(u)
        M += np.outer(u, u)
    ev = np.linalg.eigvalsh(M)
    return float(ev[0] / ev.sum())


def pair_stats(r, upto: int = 200):
    """Share of each pair in the first ``upto`` trials, its heuristic cost at ``upto`` (the
    running mean of RE + 10 SoT), its movement length and the true FME drop it produced."""
    pairs = [tuple(p) for p in r["pair"][:upto]]
    fme_before = np.concatenate([[np.nan], r["fme"][:-1]])[:upto]
    out = []
    for p in PAIRS:
        idx = [k for k, q in enumerate(pairs) if q == p]
        cost = np.mean(r["re"][idx] + 10 * r["sot"][idx]) if idx else np.nan
        drop = np.nansum(fme_before[idx] - r["fme"][idx]) if idx else 0.0
        out.append((len(idx) / upto, cost, np.linalg.norm(TARGETS[p[1]] - TARGETS[p[0]]), drop))
    return np.array(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--variants", default="", help="heuristic settings to compare, e.g. window=20;window=5")
    args = ap.parse_args()
    groups = {"random": ("random", {}), "heuristic": ("heuristic", {})}
    for text in filter(None, args.variants.split(";")):
        settings = {k: float(v) if "." in v else int(v) for k, v in (item.split("=") for item in text.split(","))}
        groups[f"heuristic {text}"] = ("heuristic", settings)
    for label, (name, settings) in groups.items():
        runs = [run(name, settings, seed) for seed in range(1, args.runs + 1)]
        reached = np.array([trials_to_fme_threshold(r["fme"], 0.2) for r in runs])
        ok = reached[np.isfinite(reached)]
        mean, half = mean_ci(ok)
        shares = np.array([pair_stats(r)[:, 0] for r in runs])
        entropy = np.mean([-(s[s > 0] * np.log2(s[s > 0])).sum() for s in shares])
        exc = np.mean([excitation(r["pair"]) for r in runs])
        print(f"{label:<22} trials to FME 0.2: {mean:6.1f} +- {half:5.1f} ({len(ok)}/{len(runs)} reached); "
              f"top pair {shares.max(axis=1).mean():.0%} of trials 1-200, pair entropy {entropy:.2f} bits, "
              f"excitation {exc:.3f}")
        mean_share = shares.mean(axis=0)
        top = np.argsort(mean_share)[::-1][:3]
        print(f"{'':<22} most played pairs (start -> target, length): " + ", ".join(
            f"{PAIRS[i][0]}->{PAIRS[i][1]} ({np.linalg.norm(TARGETS[PAIRS[i][1]] - TARGETS[PAIRS[i][0]]):.1f}) "
            f"{mean_share[i]:.0%}" for i in top))
        if name == "heuristic":
            rho_len, rho_drop = [], []
            for r in runs:
                st = pair_stats(r)
                seen = np.isfinite(st[:, 1])
                rho_len.append(stats.spearmanr(st[seen, 1], st[seen, 2])[0])
                rho_drop.append(stats.spearmanr(st[seen, 1], st[seen, 3] / np.maximum(st[seen, 0], 1e-9))[0])
            print(f"{'':<22} Spearman of Cost_p at trial 200 with the pair's length {np.nanmean(rho_len):+.2f}, "
                  f"with its FME drop per trial {np.nanmean(rho_drop):+.2f}")


if __name__ == "__main__":
    main()
