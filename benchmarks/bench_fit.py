"""A scaled-down fit of the public participant, compared with the published s01 parameters.

Both selections are reported: the paper's rule (least f_RE, f_SoT below the runs' average) and
``--select compare`` (the least-f_RE front member no worse than s01 on f_RE and f_SoT over
``--select-seeds`` seeds shared with s01, seeds apart from the verification ones).

    python benchmarks/bench_fit.py [--runs 3] [--generations 20,20] [--population 40,24]
                                   [--workers 2] [--verify 20] [--threads] [--json out.json]
                                   [--figure docs/fit_s01.png]

Measures: the cost of one evaluation (480 trials of the model), the wall time of the fit on
Dask (or threads), the chosen parameters, and f_RE, f_SoT, f_TE of the fit and of
kamboj2024-s01 on the same ``--verify`` seeds (mean +- SD), plus how many members of each
run's final front beat s01 on both f_RE and f_SoT by their in-search estimates. The figure shows
per-trial RE and SoT (moving mean of 20 trials) of the data, the fit and s01 on one seed.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data" / "kamboj2024_subject01.mat"

from sessions.analysis.data import load_mat  # noqa: E402
from sessions.distributed import make_executor  # noqa: E402
from sessions.fit import nsga  # noqa: E402
from sessions.fit.objective import NAMES, objectives, prepare, simulate  # noqa: E402
from sessions.fit.run import evaluate_on_seeds, verify_seeds  # noqa: E402
from sessions.resources import load_preset  # noqa: E402


def pair(text):
    a = [int(v) for v in text.split(",")]
    return tuple(a * 2 if len(a) == 1 else a)


def figure(path, data, fitted, s01, seed, paper=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def smooth(v, w=20):
        return np.convolve(v, np.ones(w) / w, mode="valid")

    a, b = simulate(fitted, data, seed), simulate(s01, data, seed)
    c = simulate(paper, data, seed) if paper is not None else None
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), dpi=110)
    for ax, key, label in ((axes[0], "re", "RE (game units)"), (axes[1], "sot", "SoT")):
        trials = np.arange(20, data.trials + 1)
        ax.plot(trials, smooth(getattr(data, key)), color="k", lw=1.5, label="participant (data)")
        ax.plot(trials, smooth(a[key]), color="C0", lw=1.2, label="fit, --select compare")
        if c is not None:
            ax.plot(trials, smooth(c[key]), color="C2", lw=1.0, label="fit, the paper's rule")
        ax.plot(trials, smooth(b[key]), color="C3", lw=1.2, ls="--", label="kamboj2024-s01")
        ax.set(xlabel="trial", ylabel=label, title=f"{label}, moving mean of 20 trials")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--generations", default="20,20")
    ap.add_argument("--population", default="40,24")
    ap.add_argument("--resample-every", type=int, default=5)
    ap.add_argument("--resamples", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--verify", type=int, default=20)
    ap.add_argument("--select-seeds", type=int, default=5)
    ap.add_argument("--threads", action="store_true", help="local threads instead of a Dask LocalCluster")
    ap.add_argument("--bounds", action="append", metavar="NAME=LOW:HIGH", help="search range (repeatable)")
    ap.add_argument("--init", nargs="+", metavar="PRESET", help="warm start from these presets")
    ap.add_argument("--json", help="write the measured figures here")
    ap.add_argument("--figure", help="write the RE/SoT comparison figure here (.png)")
    args = ap.parse_args()
    if not DATA.exists():
        sys.exit(f"the public data is not at {DATA}")
    participant = load_mat(DATA)
    data = prepare(participant)
    s01_preset = load_preset("kamboj2024-s01")
    s01 = [getattr(s01_preset.params, k) for k in NAMES]

    t = time.perf_counter()
    objectives(s01, data, 0)
    cold = time.perf_counter() - t
    t = time.perf_counter()
    for s in range(5):
        objectives(s01, data, s)
    warm = (time.perf_counter() - t) / 5
    print(f"one evaluation ({data.trials} trials, {int(data.n_samples.sum())} model steps): "
          f"first {cold:.2f} s, then {warm * 1000:.0f} ms")

    from console.commands.fit import _bounds

    init = tuple(tuple(getattr(load_preset(n).params, k) for k in NAMES) for n in (args.init or []))
    settings = nsga.FitSettings(seed=args.seed, bounds=_bounds(args.bounds), init=init).scaled(
        generations=pair(args.generations), population=pair(args.population), runs=args.runs,
        resample_every=args.resample_every, resamples=args.resamples)
    print(settings.describe())
    seeds = verify_seeds(settings.seed, args.verify)
    with make_executor(None, args.workers, dask=not args.threads) as ex:
        print(f"executor: {ex.describe()}")
        t = time.perf_counter()
        result = nsga.fit(data, settings, ex, rule="compare", reference=s01, select_seeds=args.select_seeds)
        fit_wall = time.perf_counter() - t
        evals = sum(r.evaluations for r in result.runs)
        print(f"fit: {fit_wall:.0f} s wall, {evals} evaluations in the search "
              f"(+ the front re-estimated on {args.select_seeds} seeds for the 'compare' choice)")
        t = time.perf_counter()
        paper = evaluate_on_seeds(ex, data, result.paper_params, seeds, settings.a, settings.w_hat0, settings.carry_x)
        mine = (evaluate_on_seeds(ex, data, result.params, seeds, settings.a, settings.w_hat0, settings.carry_x)
                if result.rule == "compare" else paper)
        ref = evaluate_on_seeds(ex, data, s01, seeds, 10.0, s01_preset.w_hat0(data.W).tolist(), settings.carry_x)
        verify_wall = time.perf_counter() - t
    s01_est = ref["mean"]
    beating = [int(np.sum((r.front_F[:, 0] <= s01_est[0]) & (r.front_F[:, 1] <= s01_est[1]))) for r in result.runs]
    print("paper's rule: " + ", ".join(f"{k} {v:.6g}" for k, v in zip(NAMES, result.paper_params)))
    print("compare rule: " + ", ".join(f"{k} {v:.6g}" for k, v in zip(NAMES, result.params))
          + f" ({result.rule}: {result.note})")
    for label, v in (("paper's rule", paper), ("compare rule", mine), ("kamboj2024-s01", ref)):
        m, sd = v["mean"], v["std"]
        print(f"{label:<15} on {len(seeds)} seeds: f_RE {m[0]:.4f} +- {sd[0]:.4f}, f_SoT {m[1]:.4f} +- {sd[1]:.4f}, "
              f"f_TE {m[2]:.2f} +- {sd[2]:.2f}")
    diff = mine["all"] - ref["all"]  # paired: the same seeds
    d_mean, d_se = diff.mean(axis=0), diff.std(axis=0, ddof=1) / np.sqrt(len(diff))
    print("fit minus s01, paired over the seeds: " + ", ".join(
        f"{k} {m:+.4f} +- {e:.4f} (SE)" for k, m, e in zip(("f_RE", "f_SoT", "f_TE"), d_mean, d_se)))
    print(f"front members (in-search estimates) at least as good as s01 on f_RE and f_SoT, per run: {beating}")
    no_worse = bool(mine["mean"][0] <= ref["mean"][0] and mine["mean"][1] <= ref["mean"][1])
    paper_no_worse = bool(paper["mean"][0] <= ref["mean"][0] and paper["mean"][1] <= ref["mean"][1])
    print(f"no worse than s01 on f_RE and f_SoT: compare rule {no_worse}, paper's rule {paper_no_worse}")
    if args.figure:
        figure(args.figure, data, result.params, s01, seeds[0], result.paper_params)
        print(f"wrote {args.figure}")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "settings": settings.describe(), "executor": "threads" if args.threads else "dask",
            "workers": args.workers, "evaluation_s": warm, "fit_wall_s": fit_wall, "verify_wall_s": verify_wall,
            "evaluations": evals, "params": dict(zip(NAMES, map(float, result.params))),
            "paper_params": dict(zip(NAMES, map(float, result.paper_params))), "rule": result.rule,
            "note": result.note, "chosen_run": result.chosen_run, "seeds": seeds,
            "fit": {"mean": mine["mean"].tolist(), "std": mine["std"].tolist()},
            "paper": {"mean": paper["mean"].tolist(), "std": paper["std"].tolist()},
            "paper_no_worse": paper_no_worse, "paired_diff_mean": d_mean.tolist(), "paired_diff_se": d_se.tolist(),
            "fit_all": mine["all"].tolist(), "s01_all": ref["all"].tolist(),
            "s01": {"mean": ref["mean"].tolist(), "std": ref["std"].tolist()},
            "front_beating_s01": beating, "no_worse": no_worse,
            "fronts": [{"X": r.front_X.tolist(), "F": r.front_F.tolist()} for r in result.runs],
        }, indent=1))


if __name__ == "__main__":
    main()
