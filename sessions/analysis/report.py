"""``analyze``: every analysis of the paper over a set of sessions, written as CSV tables, two
figures (like the paper's Figures 3 and 4) and a Markdown report that links them.

Files in the output folder (all CSV with a header row):

| file | content |
| --- | --- |
| ``trials.csv`` | one row per trial: participant, group, trial, block, pair, sot, re |
| ``sot_curves.csv`` | per group and trial: mean SoT, 95 % t interval, n participants |
| ``fme_curves.csv`` | the same for FME (sessions that hold one) |
| ``thresholds.csv`` | trials to each SoT threshold per participant and target pair |
| ``table1.csv`` | the mixed-model contrasts (the paper's Table 1) |
| ``ucm_pairs.csv`` | per participant, phase and target pair: trials, mean V_UCM, V_ORT (rad^2 per DoF) and F_UCM over normalised time |
| ``ucm_totals.csv`` | per participant and phase: total F_UCM (mean over pairs and normalised time) |
| ``ucm_curves.csv`` | per group, phase and normalised time: mean F_UCM with its 95 % t interval |
| ``ucm_anova.csv`` | phase x group mixed ANOVA of the total F_UCM |
| ``figure3.png``, ``figure4.png``, ``report.md`` | figures and the report |
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.intervals import mean_ci
from sessions.analysis import stats, ucm
from sessions.analysis.data import Participant, block_count, load_many
from sessions.analysis.extras import AnalysisError, require


@dataclass
class AnalysisOptions:
    """``thresholds``: SoT thresholds; ``window``: trials of a pair averaged against them;
    ``grid``: points of normalised time in the UCM analysis (1001 = 0.1 % steps);
    ``min_trials``: fewest trials of a pair in a phase for the UCM; ``smooth``: trials in the
    moving mean of each participant's SoT before the Figure 3b curves (1 = raw); ``fme``: FME
    of Figure 3a, "auto" (filter estimate, else truth), "estimated" or "true"; ``count``: trials
    to a threshold as session trial numbers ("session") or the pair's own trials ("pair")."""

    thresholds: tuple = stats.THRESHOLDS
    window: int = stats.WINDOW
    grid: int = ucm.GRID
    min_trials: int = ucm.MIN_TRIALS
    smooth: int = 10
    fme: str = "auto"
    count: str = "session"


@dataclass
class AnalysisResult:
    """Everything ``analyze`` computed (pandas DataFrames) and the files it wrote."""

    participants: list
    trials: object
    sot_curves: object
    fme_curves: object
    thresholds: object
    table1: list
    ucm_pairs: object
    ucm_totals: object
    ucm_curves: object
    ucm_anova: list
    files: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def ucm_tables(participants: list[Participant], options: AnalysisOptions):
    """UCM per participant x phase x pair, per participant x phase (totals), and group curves."""
    import pandas as pd

    pair_rows, total_rows, curves = [], [], {}
    for p in participants:
        for phase in ucm.PHASES:
            per_pair = ucm.participant_ucm(p, phase, options.grid, options.min_trials)
            for pair, r in per_pair.items():
                pair_rows.append({"participant": p.name, "group": p.group, "phase": phase, "pair": pair,
                                  "n_trials": r.n_trials, "v_ucm": float(np.mean(r.v_ucm)),
                                  "v_ort": float(np.mean(r.v_ort)),
                                  "fraction": float(np.nanmean(r.fraction))})
            curve = ucm.participant_curve(per_pair)
            if curve is not None:
                curves.setdefault((p.group, phase), []).append(curve)
                total_rows.append({"participant": p.name, "group": p.group, "phase": phase,
                                   "pairs": len(per_pair), "total_fraction": float(np.nanmean(curve))})
    tau = np.linspace(0.0, 1.0, options.grid)
    curve_rows = []
    for (group, phase), cs in curves.items():
        arr = np.stack(cs)
        for i, t in enumerate(tau):
            mean, half = mean_ci(arr[:, i])
            curve_rows.append({"group": group, "phase": phase, "tau": t, "mean": mean,
                               "ci_lo": mean - half, "ci_hi": mean + half, "n": len(cs)})
    return pd.DataFrame(pair_rows), pd.DataFrame(total_rows), pd.DataFrame(curve_rows)


def analyze(participants: list[Participant], options: AnalysisOptions | None = None) -> AnalysisResult:
    """Compute every table of the analysis (nothing is written)."""
    import pandas as pd

    options = options or AnalysisOptions()
    notes = []
    frame = stats.trial_frame(participants)
    sot_curves = stats.curves(frame, "sot")
    fme_rows = [{"participant": p.name, "group": p.group, "trial": k + 1, "fme": v}
                for p in participants if p.fme is not None for k, v in enumerate(p.fme)]
    fme_curves = stats.curves(pd.DataFrame(fme_rows), "fme") if fme_rows else pd.DataFrame()
    th = stats.threshold_frame(frame, options.thresholds, options.window, options.count)
    groups = frame["group"].unique()
    table1 = stats.table1(frame, th) if len(groups) > 1 else []
    if len(groups) < 2:
        notes.append(f"only one group ({groups[0]}): no group contrasts")
    pairs, totals, ucm_curves = ucm_tables(participants, options)
    anova = []
    if len(totals) and totals["phase"].nunique() == 2:
        try:
            anova = ucm.mixed_anova(totals.rename(columns={"total_fraction": "value"}))
        except ValueError as exc:
            notes.append(f"UCM mixed ANOVA not computed: {exc}")
    else:
        blocks = block_count(participants)
        notes.append(f"UCM mixed ANOVA not computed: needs both phases (blocks 1-3 and 4-6); "
                     f"the sessions have {blocks} block(s)")
    return AnalysisResult(participants, frame, sot_curves, fme_curves, th, table1, pairs, totals,
                          ucm_curves, anova, notes=notes)


# -- figures ------------------------------------------------------------------------------------
def _colors(groups):
    return {g: f"C{i}" for i, g in enumerate(stats.group_order(groups))}


def _band(ax, x, cell, color, label):
    ax.plot(x, cell["mean"], color=color, lw=1.5, label=label)
    if cell["ci_lo"].notna().any():
        ax.fill_between(x, cell["ci_lo"], cell["ci_hi"], color=color, alpha=0.2, lw=0)


def _bar_ci(ax, k, i, n_groups, width, vals, color, label, alpha, capsize) -> float:
    """Bar ``i`` of ``n_groups`` in the cluster at x = ``k``: the mean of ``vals`` with its 95 %
    interval as an error bar (none when it is undefined). Returns the bar's x position."""
    xpos = k + (i - (n_groups - 1) / 2) * width
    mean, half = mean_ci(vals)
    ax.bar(xpos, mean, width * 0.9, color=color, alpha=alpha, label=label)
    if np.isfinite(half):
        ax.errorbar(xpos, mean, yerr=[[half], [half]], color="k", lw=1, capsize=capsize)
    return xpos


def figure3(result: AnalysisResult, path: Path, options: AnalysisOptions):
    """(a) FME per trial, (b) SoT per trial (moving mean of ``smooth`` trials per participant),
    (c) trials to the SoT thresholds: group means with 95 % intervals and every participant x pair."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame = result.trials
    colors = _colors(frame["group"].unique())
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), dpi=110)
    ax = axes[0]
    if len(result.fme_curves):
        for g, cell in result.fme_curves.groupby("group", sort=False):
            kinds = {p.fme_kind for p in result.participants if p.group == g and p.fme is not None}
            _band(ax, cell["trial"], cell, colors[g], f"{g} ({'/'.join(sorted(kinds))})")
        ax.axhline(0.2, color="0.4", ls="--", lw=0.8)
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no FME in these sessions", ha="center", transform=ax.transAxes)
    ax.set(title="(a) learning error", xlabel="trial", ylabel="FME")
    ax = axes[1]
    smoothed = frame.sort_values("trial").copy()
    smoothed["sot"] = smoothed.groupby("participant")["sot"].transform(
        lambda s: s.rolling(max(1, options.smooth), min_periods=1).mean())
    for g, cell in stats.curves(smoothed, "sot").groupby("group", sort=False):
        n = int(cell["n"].max())
        _band(ax, cell["trial"], cell, colors[g], f"{g} (n={n})")
    ax.set(title=f"(b) SoT, moving mean of {options.smooth} trials", xlabel="trial", ylabel="SoT")
    ax.legend(fontsize=8)
    ax = axes[2]
    th = result.thresholds
    groups = stats.group_order(th["group"].unique())
    width = 0.8 / max(1, len(groups))
    rng = np.random.default_rng(0)  # jitter of the scatter only
    for k, thr in enumerate(sorted(th["threshold"].unique())):
        for i, g in enumerate(groups):
            vals = th[(th["threshold"] == thr) & (th["group"] == g)]["trials"].dropna().to_numpy()
            if not len(vals):
                continue
            xpos = _bar_ci(ax, k, i, len(groups), width, vals, colors[g], g if k == 0 else None, 0.5, 2)
            ax.scatter(xpos + rng.uniform(-width / 4, width / 4, len(vals)), vals, s=6, color=colors[g])
    ax.set_xticks(range(th["threshold"].nunique()), [f"{t:g}" for t in sorted(th["threshold"].unique())])
    ax.set(title="(c) trials to SoT thresholds", xlabel="SoT threshold",
           ylabel="session trial" if options.count == "session" else "trials of the pair")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _fraction_limits(frame, floor: bool = False) -> tuple[float, float]:
    """y-limits for fractions: the data's range with a margin, inside [0, 1] (from 0 for bars)."""
    if frame is None or not len(frame):
        return 0.0, 1.0
    cols = [c for c in ("mean", "ci_lo", "ci_hi") if c in frame]
    v = frame[cols].to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    pad = max(0.02, 0.1 * (hi - lo))
    return (0.0 if floor and lo > 0.5 * hi else max(0.0, lo - pad)), min(1.0, hi + pad)


def figure4(result: AnalysisResult, path: Path):
    """(a, b) F_UCM over normalised time in phases 1 and 2; (c) total F_UCM per phase and group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = _colors(result.trials["group"].unique())
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), dpi=110)
    for ax, phase in zip(axes[:2], (1, 2)):
        cells = result.ucm_curves[result.ucm_curves["phase"] == phase] if len(result.ucm_curves) else []
        if len(cells):
            for g, cell in cells.groupby("group", sort=False):
                _band(ax, cell["tau"] * 100, cell, colors[g], f"{g} (n={int(cell['n'].iloc[0])})")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, f"no trials in phase {phase}", ha="center", transform=ax.transAxes)
        blocks = "1-3" if phase == 1 else "4-6"
        ax.set(title=f"({'ab'[phase - 1]}) phase {phase} (blocks {blocks})", xlabel="normalised time (%)",
               ylabel="V_UCM / (V_UCM + V_ORT)", ylim=_fraction_limits(result.ucm_curves))
    ax = axes[2]
    totals = result.ucm_totals
    if len(totals):
        groups = stats.group_order(totals["group"].unique())
        width = 0.8 / len(groups)
        for k, phase in enumerate((1, 2)):
            for i, g in enumerate(groups):
                vals = totals[(totals["phase"] == phase) & (totals["group"] == g)]["total_fraction"].to_numpy()
                if not len(vals):
                    continue
                _bar_ci(ax, k, i, len(groups), width, vals, colors[g], g if k == 0 else None, 0.6, 3)
        ax.set_xticks([0, 1], ["phase 1", "phase 2"])
        ax.set_xlim(-0.5, 1.5)
        ax.legend(fontsize=8)
    ax.set(title="(c) total fraction of V_UCM", ylabel="mean V_UCM fraction",
           ylim=_fraction_limits(result.ucm_totals.rename(columns={"total_fraction": "mean"}), floor=True))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# -- report -------------------------------------------------------------------------------------
def _fmt_p(p, name: str = "") -> str:
    """A p-value as the paper prints it; with ``name`` as "p = 0.0123" / "p < 0.0001"."""
    if p is None or not np.isfinite(p):
        return f"{name} n/a".strip()
    if p < 1e-4:
        return f"{name} < 0.0001" if name else "< 0.0001"
    return f"{name} = {p:.4f}" if name else f"{p:.4f}"


def _md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def report_markdown(result: AnalysisResult, options: AnalysisOptions, files: dict) -> str:
    parts = result.participants
    groups = stats.group_order({p.group for p in parts})
    out = ["# Session analysis", ""]
    rows = []
    for g in groups:
        ps = [p for p in parts if p.group == g]
        n_tr = [len(p.trials) for p in ps]
        rows.append([g, len(ps), f"{min(n_tr)}-{max(n_tr)}" if min(n_tr) != max(n_tr) else n_tr[0],
                     ", ".join(sorted({p.fme_kind or "none" for p in ps}))])
    out += ["## Inputs", "", _md_table(["group", "participants", "trials each", "FME"], rows), "",
            "Files: " + ", ".join(f"`{p.source.name}`" for p in parts), ""]
    if result.notes:
        out += ["Notes:", ""] + [f"- {n}" for n in result.notes] + [""]
    out += ["## Task performance (Figure 3)", "", f"![Figure 3]({files['figure3'].name})", "",
            "(a) FME per trial (the particle filter's estimate, or the simulated participant's truth); "
            f"(b) SoT per trial, moving mean of {options.smooth} trials per participant, group mean with "
            "95 % t interval; (c) " + ("session trial" if options.count == "session" else "number of the pair's own trials")
            + f" at which each participant's mean SoT over the last {options.window} trials of a target "
            "pair first falls below the threshold.", ""]
    th = result.thresholds
    rows = []
    for thr, cell in th.groupby("threshold"):
        row = [f"{thr:g}"]
        for g in groups:
            v = cell[cell["group"] == g]["trials"]
            m = v.mean()
            row.append(f"{m:.1f} ({v.notna().sum()}/{len(v)})" if np.isfinite(m) else f"never (0/{len(v)})")
        rows.append(row)
    out += ["Mean trials to each SoT threshold (pairs that reached it / all participant x pair cells):", "",
            _md_table(["SoT threshold"] + groups, rows), ""]
    if result.table1:
        pairs = list(dict.fromkeys(r["contrast"] for r in result.table1))
        rows = []
        for label in dict.fromkeys(r["label"] for r in result.table1):
            cells = {r["contrast"]: r for r in result.table1 if r["label"] == label}
            row = [label]
            for c in pairs:
                r = cells.get(c)
                row.append("n/a" if r is None else
                           f"{r['estimate']:+.4g}, {_fmt_p(r['p'], 'p')} (Bonferroni {_fmt_p(r['p_bonferroni'], 'p')})")
            rows.append(row)
        out += ["Linear mixed models, REML, random intercept per participant (the paper's Table 1): "
                "estimate of mean(A) - mean(B), two-tailed p and Bonferroni-adjusted p over the row's "
                "contrasts. Negative estimates mean A is lower.", "",
                _md_table(["response"] + pairs, rows), ""]
        notes = sorted({r["note"] for r in result.table1 if r["note"]})
        if notes:
            out += ["Model notes: " + "; ".join(notes), ""]
    out += ["## Uncontrolled manifold analysis (Figure 4)", "", f"![Figure 4]({files['figure4'].name})", "",
            f"Trials grouped by target pair, time-normalised on {options.grid} points, deviations from "
            "the mean projected on the null space of C and its complement, each variance divided by its "
            "degrees of freedom and the trial count; F_UCM = V_UCM / (V_UCM + V_ORT) averaged over "
            f"pairs (at least {options.min_trials} trials per pair and phase) per participant.", ""]
    tot = result.ucm_totals
    if len(tot):
        rows = []
        for g in groups:
            row = [g]
            for phase in (1, 2):
                v = tot[(tot["group"] == g) & (tot["phase"] == phase)]["total_fraction"].to_numpy()
                mean, half = mean_ci(v)
                row.append("n/a" if not len(v) else
                           f"{mean:.3f} [{mean - half:.3f}, {mean + half:.3f}] (n={len(v)})"
                           if np.isfinite(half) else f"{mean:.3f} (n={len(v)})")
            rows.append(row)
        out += ["Total fraction of V_UCM, mean [95 % CI]:", "",
                _md_table(["group", "phase 1", "phase 2"], rows), ""]
    if result.ucm_anova:
        rows = [[r["source"], f"F({r['df_num']}, {r['df_den']}) = {r['F']:.2f}", _fmt_p(r["p"])]
                for r in result.ucm_anova]
        out += ["Phase x group mixed ANOVA of the total fraction:", "",
                _md_table(["effect", "F", "p"], rows), ""]
    out += ["## Tables", ""] + [f"- `{p.name}`" for k, p in files.items() if p.suffix == ".csv"] + [""]
    return "\n".join(out)


def write_report(result: AnalysisResult, out_dir: str | Path, options: AnalysisOptions) -> dict:
    """Write every CSV, the two figures and ``report.md`` into ``out_dir``; returns their paths."""
    import pandas as pd

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    tables = {"trials": result.trials, "sot_curves": result.sot_curves, "fme_curves": result.fme_curves,
              "thresholds": result.thresholds, "table1": pd.DataFrame(result.table1),
              "ucm_pairs": result.ucm_pairs, "ucm_totals": result.ucm_totals,
              "ucm_curves": result.ucm_curves, "ucm_anova": pd.DataFrame(result.ucm_anova)}
    for name, df in tables.items():
        if df is None or not len(df):
            continue
        files[name] = out / f"{name}.csv"
        df.to_csv(files[name], index=False)
    files["figure3"], files["figure4"] = out / "figure3.png", out / "figure4.png"
    figure3(result, files["figure3"], options)
    figure4(result, files["figure4"])
    files["report"] = out / "report.md"
    files["report"].write_text(report_markdown(result, options, files), "utf-8")
    result.files = files
    return files


def run(paths, out_dir, options: AnalysisOptions | None = None) -> AnalysisResult:
    """Load ``paths`` (session files and/or the .mat data), analyse and write the report."""
    require("statsmodels", "stats", "analyze")
    require("pandas", "stats", "analyze")
    options = options or AnalysisOptions()
    if options.grid < 2 or options.window < 1 or options.min_trials < 2 or options.smooth < 1:
        raise AnalysisError("--grid must be >= 2, --window >= 1, --min-trials >= 2 and --smooth >= 1")
    if not options.thresholds or any(not 0 < t < math.inf for t in options.thresholds):
        raise AnalysisError("--thresholds must be positive numbers")
    duplicates: list[str] = []
    participants = load_many(paths, options.fme, duplicates)
    result = analyze(participants, options)
    result.notes[:0] = duplicates
    write_report(result, out_dir, options)
    return result
