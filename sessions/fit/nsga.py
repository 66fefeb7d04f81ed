"""NSGA-II fits of the HML parameters (pymoo), with the paper's two phases and selection rule.

The appendix of the paper, and how it maps onto pymoo:

- Exploration: 250 generations of NSGA-II, population 256, SBX crossover (probability 0.9,
  eta 15), polynomial mutation (probability 0.17, eta 10); offspring per generation = population.
- Exploitation: starts from the exploration population reduced to 128 by non-dominated rank
  and crowding distance (pymoo's RankAndCrowding); 250 generations, population 128, SBX (0.9,
  eta 20), PM (0.1, eta 15). Every 5 generations the objectives of the non-dominated front are
  re-estimated as the mean of 3 fresh evaluations (the model is stochastic).
- Selection: each of several runs (10 in the paper) offers its front member with the least
  f_RE; of those, the ones with f_SoT below the average f_SoT of the offers qualify, and the one
  with the least f_RE among them is the fit (with a single run, its offer).

Reading of the operator probabilities: SBX's 0.9 is the probability that a mating crosses over
(pymoo ``SBX(prob=0.9)``, each variable then exchanged with pymoo's default 0.5); PM's 0.17 and
0.1 are per-variable mutation probabilities (0.17 is about 1/6, one of the 6 parameters per
offspring on average), pymoo ``PM(prob=1.0, prob_var=...)``.

Every evaluation's noise seed is :func:`sessions.distributed.task_seed` of (fit seed, run,
batch, individual), the GA's own randomness is pymoo's, seeded by (fit seed, run, phase), and
the batches are evaluated on an executor (Dask or threads): a fit repeats exactly for a seed
whatever the number of workers.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from core.model import W_HAT_0_KAMBOJ
from sessions.distributed import task_seed
from sessions.fit.objective import NAMES, FitData, objectives


@dataclass(frozen=True)
class PhaseSettings:
    """One NSGA-II phase: ``generations`` (pymoo n_gen, the initial population counts as the
    first), ``population`` (= offspring per generation), SBX probability/eta, PM per-variable
    probability/eta; every ``resample_every`` generations (0 = never) the front's objectives
    become the mean of ``resamples`` fresh evaluations."""

    generations: int
    population: int
    sbx_prob: float
    sbx_eta: float
    pm_prob: float
    pm_eta: float
    resample_every: int = 0
    resamples: int = 0


EXPLORATION = PhaseSettings(250, 256, 0.9, 15.0, 0.17, 10.0)
EXPLOITATION = PhaseSettings(250, 128, 0.9, 20.0, 0.1, 15.0, resample_every=5, resamples=3)

#: Search box of each parameter (lower, upper); it holds the published 2024 fits and the paper's mean model.
BOUNDS = {"gamma": (0.0, 0.5), "eta": (0.05, 10.0), "mu": (0.05, 10.0), "k_P": (0.05, 15.0),
          "sigma_u": (0.0, 3.0), "sigma_q": (0.0, 1.0)}


@dataclass(frozen=True)
class FitSettings:
    """Everything a fit depends on besides the data. ``a`` (1/s) and W_hat(0) are fixed as in
    the paper; ``runs`` independent NSGA-II runs feed the selection rule."""

    exploration: PhaseSettings = EXPLORATION
    exploitation: PhaseSettings = EXPLOITATION
    runs: int = 10
    bounds: tuple = tuple(BOUNDS[n] for n in NAMES)
    a: float = 10.0
    w_hat0: tuple = tuple(map(tuple, W_HAT_0_KAMBOJ))
    seed: int = 1
    carry_x: bool = False  #: model trials start where the model's previous one ended (else at the data's start)
    init: tuple = ()  #: parameter vectors (6 each) placed in every run's first population (warm start)

    def scaled(self, generations=None, population=None, runs=None, resample_every=None, resamples=None):
        """A copy with the phases' generations/populations (pairs) and the other counts replaced."""
        ex, ep = self.exploration, self.exploitation
        if generations is not None:
            ex, ep = replace(ex, generations=generations[0]), replace(ep, generations=generations[1])
        if population is not None:
            ex, ep = replace(ex, population=population[0]), replace(ep, population=population[1])
        if resample_every is not None:
            ep = replace(ep, resample_every=resample_every)
        if resamples is not None:
            ep = replace(ep, resamples=resamples)
        return replace(self, exploration=ex, exploitation=ep, runs=runs if runs is not None else self.runs)

    def describe(self) -> str:
        ex, ep = self.exploration, self.exploitation
        start = f"warm start from {len(self.init)} parameter set(s); " if self.init else ""
        return (f"{self.runs} run(s) of NSGA-II; {start}exploration {ex.generations} generations x population "
                f"{ex.population} (SBX {ex.sbx_prob:g}/eta {ex.sbx_eta:g}, PM {ex.pm_prob:g}/eta {ex.pm_eta:g}); "
                f"exploitation {ep.generations} x {ep.population} (SBX {ep.sbx_prob:g}/eta {ep.sbx_eta:g}, "
                f"PM {ep.pm_prob:g}/eta {ep.pm_eta:g}), front resampled {ep.resamples}x every "
                f"{ep.resample_every} generations; a = {self.a:g}; "
                f"{'cursor carried over between trials' if self.carry_x else 'trials start at the data cursor'}; "
                f"seed {self.seed}")


@dataclass
class FitRun:
    """One NSGA-II run: its final non-dominated front (X (m, 6), F (m, 3)), the final population,
    the number of model evaluations and the wall time (s)."""

    index: int
    front_X: np.ndarray
    front_F: np.ndarray
    pop_X: np.ndarray
    pop_F: np.ndarray
    evaluations: int
    wall_s: float
    archive_X: np.ndarray | None = None  #: every parameter set evaluated in the run (rows)
    archive_F: np.ndarray | None = None  #: their single-evaluation objectives

    def best_re(self) -> tuple[np.ndarray, np.ndarray]:
        """The front member with the least f_RE (this run's offer to the selection rule)."""
        k = int(np.argmin(self.front_F[:, 0]))
        return self.front_X[k], self.front_F[k]


@dataclass
class FitResult:
    """A participant's fit: the selected parameters and objectives, every run, and the offers."""

    data_name: str
    params: np.ndarray
    objectives: np.ndarray
    runs: list = field(default_factory=list)
    chosen_run: int = 0
    settings: FitSettings | None = None
    rule: str = "paper"  #: the selection that chose ``params`` ("paper" or "compare")
    paper_params: np.ndarray | None = None  #: what the paper's rule chose (= params for rule "paper")
    note: str = ""  #: how the choice was made, in words


def _evaluate_chunk(data: FitData, X: np.ndarray, seeds: list, a: float, w_hat0, carry_x: bool) -> np.ndarray:
    """Objectives of the rows of X with their seeds (one executor task)."""
    w = np.asarray(w_hat0, dtype=float)
    return np.array([objectives(x, data, s, a, w, carry_x) for x, s in zip(X, seeds)]).reshape(len(X), 3)


class BatchEvaluator:
    """Evaluates populations on an executor; seeds each evaluation from (seed, run, batch, row)."""

    def __init__(self, data: FitData, settings: FitSettings, executor, run: int, chunks: int = 0):
        self.settings, self.executor, self.run = settings, executor, run
        self.data = executor.share(data)
        self.batch = 0
        self.evaluations = 0
        self.chunks = chunks or max(1, 2 * getattr(executor, "workers", 1))
        self.archive_X: list[np.ndarray] = []
        self.archive_F: list[np.ndarray] = []

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        seeds = [task_seed(self.settings.seed, self.run, self.batch, i) for i in range(len(X))]
        self.batch += 1
        self.evaluations += len(X)
        parts = np.array_split(np.arange(len(X)), min(self.chunks, len(X)))
        out = self.executor.map(_evaluate_chunk, [self.data] * len(parts), [X[p] for p in parts],
                                [[seeds[i] for i in p] for p in parts], [self.settings.a] * len(parts),
                                [self.settings.w_hat0] * len(parts), [self.settings.carry_x] * len(parts),
                                progress=False)
        F = np.vstack(out)
        self.archive_X.append(X)
        self.archive_F.append(F)
        return F


def _problem(settings: FitSettings):
    from pymoo.core.problem import Problem

    lo, hi = np.array(settings.bounds, dtype=float).T
    return Problem(n_var=len(NAMES), n_obj=3, xl=lo, xu=hi)


def _algorithm(phase: PhaseSettings, sampling=None):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.sampling.rnd import FloatRandomSampling

    return NSGA2(pop_size=phase.population, n_offsprings=phase.population,
                 sampling=sampling if sampling is not None else FloatRandomSampling(),
                 crossover=SBX(prob=phase.sbx_prob, eta=phase.sbx_eta),
                 mutation=PM(prob=1.0, prob_var=phase.pm_prob, eta=phase.pm_eta),
                 eliminate_duplicates=True)


def _run_phase(problem, algorithm, phase: PhaseSettings, evaluate: BatchEvaluator, seed: int,
               on_generation=None):
    """Ask-and-tell loop of one phase; resamples the front as the phase says. Returns the final
    population."""
    from pymoo.core.evaluator import Evaluator
    from pymoo.problems.static import StaticProblem
    from pymoo.termination import get_termination

    algorithm.setup(problem, termination=get_termination("n_gen", phase.generations), seed=seed,
                    verbose=False)
    while algorithm.has_next():
        pop = algorithm.ask()
        F = pop.get("F")
        need = [i for i in range(len(pop)) if F[i] is None or np.size(F[i]) != 3]
        if need:
            new = evaluate(pop.get("X")[need])
            full = np.array([np.zeros(3) if i in need else F[i] for i in range(len(pop))], dtype=float)
            full[need] = new
            Evaluator().eval(StaticProblem(problem, F=full), pop, skip_already_evaluated=False)
        algorithm.tell(infills=pop)
        gen = algorithm.n_gen - 1  # generations completed
        if phase.resample_every and phase.resamples and gen % phase.resample_every == 0 and algorithm.has_next():
            front = np.flatnonzero(algorithm.pop.get("rank") == 0)
            X = algorithm.pop.get("X")[front]
            fresh = np.mean([evaluate(X) for _ in range(phase.resamples)], axis=0)
            for k, i in enumerate(front):
                algorithm.pop[i].set("F", fresh[k])
        if on_generation is not None:
            on_generation(algorithm.n_gen - 1)
    return algorithm.pop


def initial_population(settings: FitSettings, run: int):
    """None (pymoo's uniform random sampling) or, with ``settings.init``, those parameter vectors
    followed by uniform random ones in the box (seeded from (seed, run, 0)) up to the population."""
    if not settings.init:
        return None
    lo, hi = np.array(settings.bounds, dtype=float).T
    given = np.atleast_2d(np.asarray(settings.init, dtype=float))
    if given.shape[1] != len(NAMES) or np.any(given < lo) or np.any(given > hi):
        raise ValueError("warm-start parameters must be 6-vectors inside the search box")
    n = max(settings.exploration.population - len(given), 0)
    rng = np.random.default_rng(task_seed(settings.seed, run, 0))
    return np.vstack([given, lo + rng.random((n, len(NAMES))) * (hi - lo)])


def run_nsga2(data: FitData, settings: FitSettings, executor, run: int = 0, on_generation=None) -> FitRun:
    """One two-phase NSGA-II run on ``executor``; returns its final front."""
    from pymoo.algorithms.moo.nsga2 import RankAndCrowding
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    t0 = time.perf_counter()
    problem = _problem(settings)
    evaluate = BatchEvaluator(data, settings, executor, run)
    pop = _run_phase(problem, _algorithm(settings.exploration, initial_population(settings, run)),
                     settings.exploration, evaluate, task_seed(settings.seed, run, 1), on_generation)
    start = RankAndCrowding().do(problem, pop, n_survive=min(settings.exploitation.population, len(pop)),
                                 random_state=np.random.default_rng(task_seed(settings.seed, run, 3)))
    pop = _run_phase(problem, _algorithm(settings.exploitation, sampling=start), settings.exploitation,
                     evaluate, task_seed(settings.seed, run, 2), on_generation)
    X, F = pop.get("X"), pop.get("F").astype(float)
    front = NonDominatedSorting().do(F, only_non_dominated_front=True)
    return FitRun(run, X[front], F[front], X, F, evaluate.evaluations, time.perf_counter() - t0,
                  np.vstack(evaluate.archive_X), np.vstack(evaluate.archive_F))


def select(runs: list[FitRun]) -> tuple[int, np.ndarray, np.ndarray]:
    """The paper's rule: of the runs' least-f_RE front members, those with f_SoT below their
    average f_SoT qualify; the one with the least f_RE wins. Returns (run index, X, F)."""
    offers = [r.best_re() for r in runs]
    sot = np.array([f[1] for _, f in offers])
    qualified = [i for i in range(len(offers)) if sot[i] < sot.mean()] or list(range(len(offers)))
    best = min(qualified, key=lambda i: offers[i][1][0])
    return runs[best].index, offers[best][0], offers[best][1]


SELECT_KEY = 8_888_888  #: task-index key of the seeds that re-estimate fronts for --select compare


def evaluate_common(executor, data: FitData, X: np.ndarray, seeds: list, settings: FitSettings) -> np.ndarray:
    """Mean objectives of every row of X over the same ``seeds`` (common random numbers, so that
    the rows compare on equal noise); one task per chunk of (row, seed) pairs."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    rows = np.repeat(np.arange(len(X)), len(seeds))
    all_seeds = [seeds[k % len(seeds)] for k in range(len(rows))]
    shared = executor.share(data)
    chunks = np.array_split(np.arange(len(rows)), min(len(rows), max(1, 2 * getattr(executor, "workers", 1))))
    out = executor.map(_evaluate_chunk, [shared] * len(chunks), [X[rows[c]] for c in chunks],
                       [[all_seeds[i] for i in c] for c in chunks], [settings.a] * len(chunks),
                       [settings.w_hat0] * len(chunks), [settings.carry_x] * len(chunks), progress=False)
    return np.vstack(out).reshape(len(X), len(seeds), 3).mean(axis=1)


def select_no_worse(runs: list[FitRun], data: FitData, settings: FitSettings, executor, reference,
                    n_seeds: int = 5, max_candidates: int = 64):
    """The least-f_RE parameter set no worse than ``reference`` on f_RE and f_SoT, re-estimated
    on ``n_seeds`` fresh seeds shared by every candidate and the reference (common random
    numbers). Candidates: the runs' final fronts plus the ``max_candidates`` archived
    evaluations closest to the reference's corner (f_RE and f_SoT within one single-evaluation
    SD of the reference's mean, by in-search estimates). Returns (X, F, reference F) or None.
    The seeds come from (fit seed, SELECT_KEY, r), apart from the search's and the verification's.
    """
    seeds = [task_seed(settings.seed, SELECT_KEY, r) for r in range(n_seeds)]
    ref_all = np.array([_evaluate_chunk(data, np.asarray(reference, dtype=float)[None], [s], settings.a,
                                        settings.w_hat0, settings.carry_x)[0] for s in seeds])
    ref, sd = ref_all.mean(axis=0), (ref_all.std(axis=0, ddof=1) if n_seeds > 1 else np.zeros(3))
    pool = [np.vstack([r.front_X for r in runs])]
    if all(r.archive_X is not None for r in runs):
        AX = np.vstack([r.archive_X for r in runs])
        AF = np.vstack([r.archive_F for r in runs])
        excess = np.maximum(AF[:, 0] - ref[0], 0) / max(sd[0], 1e-12) + \
            np.maximum(AF[:, 1] - ref[1], 0) / max(sd[1], 1e-12)
        near = np.flatnonzero(excess <= 1.0)
        pool.append(AX[near[np.argsort(excess[near], kind="stable")][:max_candidates]])
    X = np.unique(np.vstack(pool), axis=0)
    F = evaluate_common(executor, data, X, seeds, settings)
    ok = np.flatnonzero((F[:, 0] <= ref[0]) & (F[:, 1] <= ref[1]))
    if not len(ok):
        return None
    k = ok[np.argmin(F[ok, 0])]
    return X[k], F[k], ref


def fit(data: FitData, settings: FitSettings, executor, on_generation=None, rule: str = "paper",
        reference=None, select_seeds: int = 5, reference_name: str = "the reference") -> FitResult:
    """``settings.runs`` NSGA-II runs one after another (each spreads its evaluations over the
    executor) and the selection.

    ``rule`` "paper": the appendix's rule (:func:`select`). "compare": the least-f_RE candidate
    (final fronts and archived evaluations near the reference) no worse than ``reference`` (6
    parameter values) on f_RE and f_SoT over shared seeds (:func:`select_no_worse`); if none is,
    the paper's choice stands and ``note`` says so.
    """
    if settings.runs < 1:
        raise ValueError("a fit needs at least one run")
    if rule not in ("paper", "compare") or (rule == "compare" and reference is None):
        raise ValueError("rule must be 'paper', or 'compare' with reference parameters")
    runs = [run_nsga2(data, settings, executor, r, on_generation) for r in range(settings.runs)]
    chosen, X, F = select(runs)
    result = FitResult(data.name, X, F, runs, chosen, settings, "paper", X.copy(),
                       f"the paper's rule: run {chosen + 1} of {settings.runs}'s least-f_RE front member "
                       "(f_SoT below the runs' average)")
    if rule == "compare":
        found = select_no_worse(runs, data, settings, executor, reference, select_seeds)
        if found is None:
            result.note += (f"; no candidate was no worse than {reference_name} on f_RE and f_SoT over "
                            f"{select_seeds} seeds, so the paper's choice stands")
        else:
            Xc, Fc, ref = found
            result.params, result.objectives, result.rule = Xc, Fc, "compare"
            result.chosen_run = next((r.index for r in runs if r.archive_X is not None
                                      and any(np.array_equal(Xc, x) for x in r.archive_X)), chosen)
            result.note = (f"the least-f_RE evaluated parameter set no worse than {reference_name} on f_RE and f_SoT "
                           f"over {select_seeds} shared seeds ({reference_name} {ref[0]:.4g} / {ref[1]:.4g}, chosen "
                           f"{Fc[0]:.4g} / {Fc[1]:.4g}); the paper's rule would have taken run {chosen + 1}'s "
                           "least-f_RE member")
    return result


def mean_params(param_sets) -> np.ndarray:
    """The population mean model: the arithmetic mean of the participants' parameter vectors."""
    arr = np.asarray(param_sets, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != len(NAMES) or not len(arr):
        raise ValueError("mean_params needs one 6-vector per participant")
    return arr.mean(axis=0)


def total_generations(settings: FitSettings) -> int:
    return settings.runs * (settings.exploration.generations + settings.exploitation.generations)


__all__ = ["PhaseSettings", "FitSettings", "FitRun", "FitResult", "EXPLORATION", "EXPLOITATION",
           "BOUNDS", "run_nsga2", "select", "fit", "mean_params"]
