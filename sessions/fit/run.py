"""``fit``: from participants' files to preset files, on Dask or local threads.

One file: that participant's fit is written to ``out``. Several files: every participant is fitted
on its own (``<out stem>-<participant>.toml`` beside ``out``) and ``out`` receives the population
mean model (the arithmetic mean of their parameters, as the paper's mean model). The chosen
parameters are then re-evaluated on ``verify`` fresh seeds (the same seeds for every parameter
set compared, e.g. a published preset given as ``compare``), and those means are what the
preset records and the command prints.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import ConfigError
from sessions.analysis.data import load_many
from sessions.analysis.extras import require
from sessions.distributed import make_executor, progress_bar, task_seed
from sessions.fit import nsga
from sessions.fit.objective import NAMES, FitData, mean_objectives, prepare
from sessions.fit.preset import fit_table, preset_document, write_preset

VERIFY_KEY = 7_777_777  #: task-index key of the verification seeds (apart from the GA's evaluations)


def verify_seeds(seed: int, n: int) -> list[int]:
    """The seeds on which chosen (and compared) parameters are evaluated: from (seed, VERIFY_KEY, r)."""
    return [task_seed(seed, VERIFY_KEY, r) for r in range(n)]


def _one_seed(data: FitData, values, seed: int, a: float, w_hat0, carry_x: bool) -> np.ndarray:
    return mean_objectives(values, data, [seed], a, np.asarray(w_hat0, dtype=float), carry_x)["mean"]


def evaluate_on_seeds(executor, data: FitData, values, seeds, a: float, w_hat0, carry_x: bool = False) -> dict:
    """Objectives of ``values`` on every seed (one task each); mean, SD and all rows."""
    shared = executor.share(data)
    n = len(seeds)
    F = np.array(executor.map(_one_seed, [shared] * n, [list(values)] * n, list(seeds), [a] * n,
                              [w_hat0] * n, [carry_x] * n, progress=False))
    return {"mean": F.mean(axis=0), "std": F.std(axis=0, ddof=1) if len(F) > 1 else np.zeros(3), "all": F}


@dataclass
class ParticipantFit:
    data: FitData
    result: nsga.FitResult
    verified: dict
    compared: dict | None
    path: Path | None = None
    mean_model: dict | None = None  #: the mean model's objectives on this participant (several files)
    paper_verified: dict | None = None  #: with --select compare: the paper's rule's choice, verified


@dataclass
class FitReport:
    fits: list = field(default_factory=list)
    mean_path: Path | None = None
    mean_params: np.ndarray | None = None
    executor: str = ""
    seeds: list = field(default_factory=list)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "participant"


def fit_files(paths, out, settings: nsga.FitSettings, *, verify: int = 10, scheduler: str | None = None,
              workers: int = 0, dask: bool | None = None, progress: bool = True, compare=None,
              name: str | None = None, log=print, rule: str = "paper", select_seeds: int = 5) -> FitReport:
    """Fit every participant of ``paths`` and write the preset(s); see the module docstring.

    ``dask`` None: Dask when the cluster extra is installed (a LocalCluster of ``workers``
    processes, or ``scheduler``), otherwise local threads with a note. ``compare``: a
    ModelPreset evaluated on the same verification seeds. ``rule``: "paper" (the appendix's
    selection) or "compare" (the least-f_RE front member no worse than ``compare`` on f_RE and
    f_SoT over ``select_seeds`` seeds, see :func:`sessions.fit.nsga.select_no_worse`).
    """
    require("pymoo", "fit", "fit")
    out = Path(out)
    if out.suffix != ".toml":
        raise ConfigError(f"--out {out} must end in .toml (a model preset)")
    if not out.parent.exists():
        raise ConfigError(f"folder {out.parent} does not exist; create it or choose another --out")
    if verify < 1 or select_seeds < 1:
        raise ConfigError("--verify and --select-seeds must be at least 1")
    if rule == "compare" and compare is None:
        raise ConfigError("--select compare needs --compare PRESET (the model to be no worse than)")
    participants = load_many(paths)
    datas = [prepare(p) for p in participants]
    if dask is None:
        try:
            import distributed  # noqa: F401
            dask = True
        except ImportError:
            dask = False
            if scheduler is None:
                log("note: the cluster extra is not installed, running on local threads "
                    "(pip install curriculum-console[cluster] for Dask)")
    seeds = verify_seeds(settings.seed, verify)
    report = FitReport(seeds=seeds)
    with make_executor(scheduler, workers, dask, progress=False, what="fit on Dask") as ex:
        report.executor = ex.describe()
        log(f"fitting {len(datas)} participant(s) on {report.executor}: {settings.describe()}")
        for data in datas:
            bar = progress_bar(nsga.total_generations(settings), f"fit {data.name}", progress, unit="gen")
            ref = [getattr(compare.params, k) for k in NAMES] if compare is not None else None
            try:
                result = nsga.fit(data, settings, ex, on_generation=(lambda g: bar.update(1)) if bar else None,
                                  rule=rule, reference=ref, select_seeds=select_seeds,
                                  reference_name=compare.name if compare is not None else "the reference")
            finally:
                if bar is not None:
                    bar.close()
            verified = evaluate_on_seeds(ex, data, result.params, seeds, settings.a, settings.w_hat0,
                                         settings.carry_x)
            compared = paper = None
            if compare is not None:
                compared = evaluate_on_seeds(ex, data, ref, seeds, compare.params.a, compare.w_hat0(data.W).tolist(),
                                             settings.carry_x)
            if result.rule != "paper":
                paper = evaluate_on_seeds(ex, data, result.paper_params, seeds, settings.a, settings.w_hat0,
                                          settings.carry_x)
            log(f"{data.name}: chosen by {result.note}")
            report.fits.append(ParticipantFit(data, result, verified, compared, paper_verified=paper))
        if len(datas) > 1:
            report.mean_params = nsga.mean_params([f.result.params for f in report.fits])
            for f in report.fits:
                f.mean_model = evaluate_on_seeds(ex, f.data, report.mean_params, seeds, settings.a,
                                                 settings.w_hat0, settings.carry_x)
    _write(report, out, settings, name)
    return report


def _write(report: FitReport, out: Path, settings: nsga.FitSettings, name: str | None):
    many = len(report.fits) > 1
    for f in report.fits:
        path = out.with_name(f"{out.stem}-{_slug(f.data.name)}.toml") if many else out
        preset_name = f"fit-{_slug(f.data.name)}" if many or not name else name
        v = f.verified["mean"]
        prov = (f"Fitted by curriculum-console fit with NSGA-II (pymoo) to {Path(f.data.source).name} "
                f"({f.data.trials} trials, data digest {f.data.digest()}): {settings.describe()}. "
                f"Chosen by {f.result.note}. On {len(report.seeds)} verification seeds: f_RE "
                f"{v[0]:.4g}, f_SoT {v[1]:.4g}, f_TE {v[2]:.4g}. a = {settings.a:g}, dt = 0.01 s, "
                f"W_hat(0) = {np.asarray(settings.w_hat0).tolist()}.")
        doc = preset_document(preset_name, f.result.params, description=f"HML fit of participant {f.data.name}",
                              provenance=prov, a=settings.a, w_hat0=settings.w_hat0,
                              fit_table=fit_table(v, f.verified["std"], report.seeds, [f.data.source],
                                                  f.data.digest(), settings.describe(), settings.seed))
        f.path = write_preset(path, doc, header=f"HML model fitted to {Path(f.data.source).name}; "
                                                 "see [preset].provenance and [fit].")
    if many:
        members = [{"name": f.data.name, "file": Path(f.data.source).name, "preset": f.path.name,
                    "params": [float(x) for x in f.result.params],
                    "mean_model_objectives": [float(x) for x in f.mean_model["mean"]]} for f in report.fits]
        prov = (f"Population mean model: arithmetic mean of the parameters of {len(report.fits)} "
                f"participants fitted by curriculum-console fit ({', '.join(f.path.name for f in report.fits)}); "
                f"{settings.describe()}.")
        doc = preset_document(name or "fit-mean", report.mean_params,
                              description=f"Mean HML model of {len(report.fits)} participants", provenance=prov,
                              a=settings.a, w_hat0=settings.w_hat0,
                              fit_table={"members": members, "settings": settings.describe(),
                                         "seed": int(settings.seed), "verify_seeds": list(report.seeds)})
        report.mean_path = write_preset(out, doc, header="Population mean HML model; see [preset].provenance.")


def mean_of_presets(preset_paths, out, name: str | None = None) -> Path:
    """Average existing presets' parameters into a mean model (they must share a, dt and W_hat(0))."""
    from sessions.resources import load_preset

    presets = [load_preset(str(p)) for p in preset_paths]
    if len(presets) < 2:
        raise ConfigError("--mean-of needs at least two presets")
    base = presets[0]
    for p in presets[1:]:
        if (p.params.a, p.params.dt, p.initial) != (base.params.a, base.params.dt, base.initial):
            raise ConfigError(f"preset {p.name} has another a, dt or W_hat(0) than {base.name}; "
                              "a mean model needs them equal")
    params = nsga.mean_params([[getattr(p.params, k) for k in NAMES] for p in presets])
    prov = (f"Population mean model: arithmetic mean of the parameters of the presets "
            f"{', '.join(p.name for p in presets)} (curriculum-console fit --mean-of).")
    doc = preset_document(name or "fit-mean", params, description=f"Mean HML model of {len(presets)} presets",
                          provenance=prov, a=base.params.a, dt=base.params.dt, initial=base.initial.as_table(),
                          fit_table={"members": [{"name": p.name, "params": [getattr(p.params, k) for k in NAMES]}
                                                 for p in presets]})
    return write_preset(out, doc, header="Population mean HML model; see [preset].provenance.")
