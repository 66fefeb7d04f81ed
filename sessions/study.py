"""Batch simulation studies: curricula x horizons x taus x seeds, as in the paper's Figs. 2b and 5.

Every run is one complete headless session (:class:`sessions.runner.SessionRunner` with the
simulated participant, on the virtual clock), so a study measures exactly what a session does:
the same game rules, the same plugins, the same estimator. Runs go in parallel over threads:
the participant, the particle filter and the planner are numba ``nogil`` kernels, so threads
use all the cores without pickling anything between processes.

Outputs (:func:`write_outputs`): ``runs.csv`` (one row per run: its settings, trials to the FME
threshold, decision timing, then the true FME after every trial), ``summary.csv`` (one row per
group: mean trials to the threshold with a 95 % t interval, the trial where the mean curve
crosses it) and ``fme.png`` (mean FME curves with 95 % t intervals, Fig. 2b of the paper).

Choices:

- "Trials to FME 0.2" of a run is the 1-based index of the first trial after which the
  participant's true FME is below the threshold; a run that never gets there counts as not
  reached (NaN) and the summary reports how many reached it.
- A curriculum that does not use a belief (random, heuristic) runs without the particle filter:
  the filter does not change what such a session does and costs most of its time.
- ``calibration = "synthetic"`` calibrates on the simulated participant's ASL postures, like
  ``simulate``; a path to the public ``.mat`` data uses that participant's C and Phi (19 joints),
  with W = C Phi^+ and the mean posture of the recorded session as the window centre.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.calibration import Mapping
from core.errors import ConfigError
from core.intervals import mean_ci
from hardware.simulated import SimulatedParticipant
from plugins import registry
from sessions.config import resolve
from sessions.estimation import make_estimator
from sessions.resources import load_preset
from sessions.events import DecisionMade, LogEntry, TrialFinished
from sessions.simulate import build_simulated, make_curriculum, make_glove

SYNTHETIC = "synthetic"
TRIALS_PER_BLOCK = 60
#: Decisions in a study wait for the planner however long it takes (the virtual clock does not
#: give it a trial's worth of time); late decisions would measure the machine, not the curriculum.
STUDY_DEADLINE_S = 3600.0


@dataclass(frozen=True)
class RunSpec:
    """One simulated session of a study.

    ``model``: the participant's preset; ``planner_model``: the preset the particle filter and
    the SNMPC planner assume ("" = the participant's own); ``horizon``/``tau``: SNMPC only;
    ``settings``: further curriculum settings; ``estimator``: run the particle filter.
    """

    curriculum: str
    seed: int
    trials: int
    model: str = "default"
    planner_model: str = ""
    calibration: str = SYNTHETIC
    horizon: int | None = None
    tau: float | None = None
    plan_ahead: bool = True
    estimator: bool = True
    settings: tuple = ()  # (key, value) pairs, hashable
    rotation_deg: float | None = None  #: a misalignment sweep's theta (``model`` is its preset)

    @property
    def group(self) -> str:
        """The label runs are grouped by (all but the seed)."""
        label = self.curriculum
        if self.rotation_deg is not None:
            label = f"theta={self.rotation_deg:g} {label}"
        if self.horizon is not None:
            label += f" P={self.horizon}"
        if self.tau is not None:
            label += f" tau={self.tau:g}"
        if self.planner_model and self.planner_model != self.model:
            label += f" planner={self.planner_model}"
        if not self.plan_ahead:
            label += " after-trial"
        label += "".join(f" {k}={v}" for k, v in self.settings)
        return label

    def curriculum_settings(self) -> dict:
        s = dict(self.settings)
        if self.curriculum == "snmpc":
            if self.horizon is not None:
                s["horizon"] = self.horizon
            if self.tau is not None:
                s["tau"] = self.tau
            s["model"] = self.planner_model or self.model
        if not self.plan_ahead:
            s["plan_ahead"] = False
        return s


@dataclass
class RunResult:
    """What one run produced: true FME after every trial; per-decision timing (ms) and
    fallback flags; wall time (s) and the session's final status."""

    spec: RunSpec
    fme: np.ndarray
    planning_ms: np.ndarray
    waited_ms: np.ndarray
    fallback: np.ndarray
    wall_s: float
    status: str
    events: list = field(default_factory=list)

    def trials_to(self, threshold: float) -> float:
        return trials_to_fme_threshold(self.fme, threshold)


def trials_to_fme_threshold(fme: np.ndarray, threshold: float) -> float:
    """1-based index of the first trial whose FME is below ``threshold``; NaN if none is (the
    analysis's SoT criterion is :func:`sessions.analysis.stats.trials_to_sot_threshold`)."""
    below = np.flatnonzero(np.asarray(fme) < threshold)
    return float(below[0] + 1) if len(below) else math.nan


def real_mapping(path: str | Path) -> Mapping:
    """C and Phi of the public Kamboj et al. participant (``.mat``) as a session mapping.

    W = C Phi^+ (least squares; the file's C lies almost in Phi's row space); the window centre
    is the mean of every recorded joint sample (the file does not hold the calibration data, so
    ``unit`` and ``eigenvalues`` are NaN).
    """
    from hardware.errors import MatDataError
    from hardware.public_mat import read_public_mat

    if not Path(path).exists():
        raise ConfigError(f"calibration file {path} does not exist; give the path of "
                          "kamboj2024_subject01.mat (shared/data) or 'synthetic'")
    try:
        data = read_public_mat(path)
    except MatDataError as exc:
        raise ConfigError(f"calibration: {exc}") from None
    C, phi, W, q = data.C, data.phi, data.W(), data.all_q()
    n = phi.shape[1]
    return Mapping(phi=phi, W=W, C=C, q_mean=q.mean(axis=0), unit=math.nan,
                   eigenvalues=np.full(n, math.nan), explained=math.nan)


def _config(spec: RunSpec):
    blocks = spec.trials // TRIALS_PER_BLOCK if spec.trials % TRIALS_PER_BLOCK == 0 else 1
    return resolve({
        "session.seed": spec.seed, "session.model": spec.model,
        "session.curriculum": spec.curriculum,
        "protocol.blocks": blocks, "protocol.trials_per_block": spec.trials // blocks,
        "protocol.decision_deadline_s": STUDY_DEADLINE_S,
        "curriculum": {"settings": spec.curriculum_settings()},
        "estimator": {"enabled": spec.estimator, "model": spec.planner_model or "session"},
    }, source=f"study run '{spec.group}' seed {spec.seed}")


def run_one(spec: RunSpec, mapping: Mapping | None = None) -> RunResult:
    """Run one session of the study (nothing is written) and collect its figures.

    ``mapping`` replaces calibration (the real participant's C and Phi); None calibrates on the
    simulated participant's postures.
    """
    config = _config(spec)
    uses_belief = registry.load(spec.curriculum).uses_belief
    estimator = make_estimator(config) if spec.estimator and uses_belief else None
    fme, planning, waited, fallback, events = [], [], [], [], []

    def on_decision(event):
        planning.append(event.planning_ms)
        waited.append(event.waited_ms)
        fallback.append(event.decision.fallback)

    participant = make_glove(config)
    if mapping is not None:  # the real participant's C and Phi instead of a calibration
        participant = SimulatedParticipant(participant.preset, {"mean": mapping.q_mean}, seed=spec.seed)
    session = build_simulated(config, None, estimator=estimator, source=participant, mapping=mapping,
                              subscribers=((TrialFinished, lambda e: fme.append(e.true_fme)),
                                           (DecisionMade, on_decision),
                                           (LogEntry, lambda e: events.append((e.t, e.kind, e.message)))))
    t0 = time.perf_counter()
    status = session.runner.run()
    return RunResult(spec, np.array(fme), np.array(planning), np.array(waited),
                     np.array(fallback, dtype=bool), time.perf_counter() - t0, status, events)


def run_study(specs: list[RunSpec], workers: int = 0, progress: bool = True,
              dask: bool = False, scheduler: str | None = None) -> list[RunResult]:
    """Run every spec, ``workers`` at a time (0 = one per core; local threads), results in
    the order given, with a progress bar on stderr when ``progress``.

    Configuration mistakes surface before anything runs: every spec's configuration and
    curriculum settings are checked first (ConfigError / PluginError).

    ``dask`` runs the sessions on a local Dask cluster of ``workers`` processes, ``scheduler``
    on the Dask cluster at that address (the ``cluster`` extra, :mod:`sessions.distributed`);
    a run depends on its spec alone, so the results are the same whatever runs them.
    """
    mappings = {}
    for spec in specs:
        make_curriculum(_config(spec))
        load_preset(spec.model)
        if spec.calibration != SYNTHETIC and spec.calibration not in mappings:
            mappings[spec.calibration] = real_mapping(spec.calibration)
    from sessions.distributed import make_executor

    with make_executor(scheduler, workers, dask=bool(dask or scheduler), progress=progress,
                       what="study on Dask") as ex:
        return ex.map(run_one, specs, [mappings.get(s.calibration) for s in specs], desc="study runs")


def build_specs(curricula, runs: int, trials: int, horizons=(4,), taus=(None,), model="default",
                planner_model="", calibration=SYNTHETIC, seed0: int = 1, plan_ahead=True,
                estimator=True, snmpc_settings: dict | None = None,
                rotation_deg: float | None = None) -> list[RunSpec]:
    """The study grid: every curriculum x (horizons x taus for SNMPC) x ``runs`` seeds.

    Seeds ``seed0 .. seed0 + runs - 1`` are shared by all groups, so group k's run with seed s
    faces the same participant noise at the start as every other group's. ``rotation_deg``
    labels the groups of one theta of a misalignment sweep (:func:`sweep_specs`).
    """
    if runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    if trials < 1:
        raise ConfigError(f"--trials must be at least 1, got {trials}")
    specs = []
    extra = tuple(sorted((snmpc_settings or {}).items()))
    for name in curricula:
        variants = [(h, t) for h in horizons for t in taus] if name == "snmpc" else [(None, None)]
        for horizon, tau in variants:
            for seed in range(seed0, seed0 + runs):
                specs.append(RunSpec(name, seed, trials, model, planner_model, calibration, horizon,
                                     tau, plan_ahead, estimator, extra if name == "snmpc" else (),
                                     rotation_deg))
    return specs


# -- the misalignment sweep ---------------------------------------------------------------------
def check_rotations(rotations) -> list[float]:
    """The sweep's thetas (degrees) as floats; ConfigError for one outside -180..180."""
    from core.presets import ROTATION_RANGE_DEG

    lo, hi = ROTATION_RANGE_DEG
    bad = [r for r in rotations if not (math.isfinite(r) and lo <= r <= hi)]
    if bad:
        raise ConfigError(f"--rotations must lie from {lo:g} to {hi:g} degrees, got "
                          f"{', '.join(f'{r:g}' for r in bad)}")
    if not rotations:
        raise ConfigError("--rotations is empty; give thetas in degrees, e.g. 0,30,60,90,120")
    return [float(r) for r in rotations]


def rotated_preset(model: str, rotation_deg: float, folder: str | Path) -> Path:
    """Write ``model`` with W_hat(0) = s R(rotation_deg) W into ``folder`` (s: the model's own
    scale if it starts misaligned, else 1); returns the preset file, read back before return."""
    from sessions.fit.preset import preset_document, write_preset

    preset = load_preset(model)
    scale = preset.initial.scale if preset.initial.w_hat is None else 1.0
    name = f"{preset.name}-rot{rotation_deg:g}"
    p = preset.params
    doc = preset_document(name, [p.gamma, p.eta, p.mu, p.k_P, p.sigma_u, p.sigma_q],
                          description=f"{preset.name} starting misaligned by {rotation_deg:g} degrees",
                          provenance=f"{preset.name} with [initial] rotation_deg = {rotation_deg:g}, "
                                     f"scale = {scale:g} (curriculum-console study --rotations); "
                                     f"{preset.name}: {preset.provenance}",
                          a=p.a, dt=p.dt, initial={"rotation_deg": float(rotation_deg), "scale": float(scale)})
    doc["sensor"]["noise_rad"] = preset.sensor_noise_rad
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return write_preset(folder / f"{name}.toml", doc, header=f"Derived preset of a misalignment sweep: {name}.")


@dataclass(frozen=True)
class SweepPoint:
    """One theta of the sweep: its preset file, the learner's FME at the start, and the oracle
    bound's summary rows (:func:`sessions.leverage.summary_rows`; empty without oracle)."""

    rotation_deg: float
    preset: Path
    fme_start: float
    oracle_rows: tuple = ()


def sweep_table(points: list[SweepPoint], results: list[RunResult], threshold: float) -> list[dict]:
    """One row per theta: the learner's FME at the start, the oracle bound's gain over its
    random reference, and per curriculum group of the study its mean trials to the threshold
    (95 % t half-width) and its gain against the study's random group at that theta."""
    from sessions.leverage import oracle_gain

    rows = []
    summary = {row["group"]: row for row in summarize(results, threshold)}
    for pt in points:
        prefix = f"theta={pt.rotation_deg:g} "
        mine = {g[len(prefix):]: row for g, row in summary.items() if g.startswith(prefix)}
        base = mine.get("random", {}).get("trials_to_threshold_mean", math.nan)
        row = {"theta_deg": pt.rotation_deg, "fme_start": pt.fme_start,
               "oracle_gain": oracle_gain(list(pt.oracle_rows)) if pt.oracle_rows else math.nan}
        for group, s in mine.items():
            row[f"{group} trials"] = s["trials_to_threshold_mean"]
            row[f"{group} ci95"] = s["trials_to_threshold_ci95"]
            row[f"{group} reached"] = s["reached"]
            if group != "random":
                row[f"{group} gain"] = 1 - s["trials_to_threshold_mean"] / base
        rows.append(row)
    return rows


def write_sweep(rows: list[dict], out_dir: str | Path, title: str = "") -> dict[str, Path]:
    """sweep.csv (one row per theta) and sweep.png (gain against random per theta: the oracle
    bound and each curriculum of the study)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    paths = {"sweep": out / "sweep.csv", "sweep_plot": out / "sweep.png"}
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with open(paths["sweep"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    theta = [row["theta_deg"] for row in rows]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=120)
    if any(math.isfinite(row["oracle_gain"]) for row in rows):
        ax.plot(theta, [100 * row["oracle_gain"] for row in rows], "k--o", lw=1.4, label="oracle bound")
    for i, key in enumerate(k for k in keys if k.endswith(" gain") and k != "oracle_gain"):
        ax.plot(theta, [100 * row.get(key, math.nan) for row in rows], "-o", color=f"C{i}",
                label=key[:-len(" gain")])
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set(xlabel="misalignment theta of W_hat(0) (degrees)", ylabel="fewer trials than random (%)",
           title=title or "When do curricula matter?")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(paths["sweep_plot"])
    plt.close(fig)
    return paths


# -- outputs ------------------------------------------------------------------------------------
def groups(results: list[RunResult]) -> dict[str, list[RunResult]]:
    out: dict[str, list[RunResult]] = {}
    for r in results:
        out.setdefault(r.spec.group, []).append(r)
    return out


def summarize(results: list[RunResult], threshold: float = 0.2) -> list[dict]:
    """One row per group: runs, how many reached the threshold, mean trials to it (over the
    runs that reached it) with its 95 % half-width, the mean curve's crossing, final FME, and
    the decision timing (median planning ms, share of decisions waited < 1 ms, fallbacks)."""
    rows = []
    for label, rs in groups(results).items():
        reached = np.array([r.trials_to(threshold) for r in rs])
        ok = reached[np.isfinite(reached)]
        mean, half = mean_ci(ok)
        n = min(len(r.fme) for r in rs)
        curve = np.mean([r.fme[:n] for r in rs], axis=0)
        planning = np.concatenate([r.planning_ms for r in rs])
        waited = np.concatenate([r.waited_ms for r in rs])
        rows.append({
            "group": label, "runs": len(rs), "reached": len(ok),
            "trials_to_threshold_mean": mean, "trials_to_threshold_ci95": half,
            "mean_curve_crossing": trials_to_fme_threshold(curve, threshold),
            "final_fme_mean": float(curve[-1]) if n else math.nan,
            "planning_ms_median": float(np.nanmedian(planning)) if np.isfinite(planning).any() else math.nan,
            "waited_under_1ms_share": float(np.mean(waited < 1.0)) if len(waited) else math.nan,
            "fallbacks": int(sum(r.fallback.sum() for r in rs)),
        })
    return rows


def write_outputs(results: list[RunResult], out_dir: str | Path, threshold: float = 0.2,
                  title: str = "") -> tuple[dict[str, Path], list[dict]]:
    """Write runs.csv, summary.csv and fme.png into ``out_dir`` (created); returns their paths
    and the summary rows."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"runs": out / "runs.csv", "summary": out / "summary.csv", "plot": out / "fme.png"}
    n_trials = max(len(r.fme) for r in results)
    with open(paths["runs"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["group", "curriculum", "horizon", "tau", "model", "planner_model", "calibration",
                    "plan_ahead", "seed", "status", "trials", f"trials_to_fme_{threshold:g}",
                    "final_fme", "planning_ms_median", "waited_ms_max", "fallbacks", "wall_s"]
                   + [f"fme_{k}" for k in range(1, n_trials + 1)])
        for r in results:
            s = r.spec
            w.writerow([s.group, s.curriculum, s.horizon if s.horizon is not None else "",
                        s.tau if s.tau is not None else "", s.model, s.planner_model or s.model,
                        s.calibration, s.plan_ahead, s.seed, r.status, len(r.fme),
                        r.trials_to(threshold), r.fme[-1] if len(r.fme) else "",
                        np.nanmedian(r.planning_ms) if np.isfinite(r.planning_ms).any() else "",
                        r.waited_ms.max() if len(r.waited_ms) else "", int(r.fallback.sum()),
                        round(r.wall_s, 2)] + [f"{v:.6g}" for v in r.fme])
    rows = summarize(results, threshold)
    with open(paths["summary"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_fme(results, paths["plot"], threshold, title)
    return paths, rows


def plot_fme(results: list[RunResult], path: str | Path, threshold: float = 0.2, title: str = ""):
    """Mean true FME per trial of each group with its 95 % t interval (the paper's Fig. 2b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=120)
    for i, (label, rs) in enumerate(groups(results).items()):
        n = min(len(r.fme) for r in rs)
        mean, half = mean_ci(np.array([r.fme[:n] for r in rs]))
        trials = np.arange(1, n + 1)
        ax.plot(trials, mean, color=f"C{i}", lw=1.6, label=f"{label} (n={len(rs)})")
        if np.isfinite(half).all():
            ax.fill_between(trials, mean - half, mean + half, color=f"C{i}", alpha=0.18, lw=0)
    ax.axhline(threshold, color="0.3", ls="--", lw=0.9)
    ax.set(xlabel="trial", ylabel="true FME", ylim=(0, 1.05), title=title or "FME, mean and 95 % CI")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
