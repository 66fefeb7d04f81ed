"""Running many independent tasks on Dask (the ``cluster`` extra) or on local threads.

``study`` (many simulated sessions) and ``fit`` (many model evaluations per generation) both
reduce to "apply a function to a list of task specs and collect the results in order". This
module does that on

- a Dask cluster: a :class:`distributed.LocalCluster` of worker processes on this machine by
  default (one single-threaded worker per core, or ``workers``), or an existing cluster given
  by its scheduler ``ADDRESS`` (for example one started by dask-jobqueue on a SLURM cluster,
  ``tcp://10.0.0.5:8786``); the workers need this package installed at the same version;
- local threads (:class:`ThreadExecutor`), without Dask: the numba kernels release the GIL, so
  threads use every core for the fit, the study and leverage.

Both show the same tqdm progress bar (:func:`progress_bar`) on stderr when asked to.

Reproducibility: a task's randomness must come from its spec, never from which worker runs it
or when. :func:`task_seed` derives a task's seed from (base seed, task index, ...), so the
results for a seed are the same whatever the number of workers or the order of completion;
results are always returned in the order of the specs. Functions and arguments travel with
Dask's own serialization (cloudpickle); nothing here pickles by itself.
"""
from __future__ import annotations

import concurrent.futures as cf
import os
import sys
from typing import Callable, Sequence

import numpy as np

from core.errors import ConsoleError
from sessions.analysis.extras import require


class DistributedError(ConsoleError):
    """The Dask cluster cannot be reached or a worker was lost; the message says what to check."""


def task_seed(seed: int, *index: int) -> int:
    """A 32-bit seed for task ``index`` of a job seeded with ``seed`` (numpy SeedSequence),
    independent of the worker that runs it. Distinct indices give independent streams."""
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *[int(i) for i in index]]).generate_state(1)[0])


def progress_bar(total: int, desc: str, enabled: bool = True, unit: str = "task"):
    """The one progress bar of the commands (tqdm on stderr), or None when not ``enabled``."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=True, dynamic_ncols=True)


class ThreadExecutor:
    """Tasks on ``workers`` threads of this process (0 = one per core)."""

    kind = "threads"

    def __init__(self, workers: int = 0, progress: bool = False):
        self.workers = workers or os.cpu_count() or 1
        self.progress = progress
        self._pool = cf.ThreadPoolExecutor(self.workers, thread_name_prefix="task")

    def share(self, obj):
        """Data every task reads (passed as is in-process)."""
        return obj

    def map(self, fn: Callable, *iterables: Sequence, desc: str = "", on_result=None,
            progress: bool | None = None) -> list:
        """``[fn(*args) for args in zip(*iterables)]``, in parallel, in the given order.

        ``on_result(index, result)`` is called as each task finishes (in completion order).
        """
        args = list(zip(*iterables))
        futures = {self._pool.submit(fn, *a): i for i, a in enumerate(args)}
        return _collect(futures, len(args), cf.as_completed(futures), desc, on_result,
                        self.progress if progress is None else progress)

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)

    def describe(self) -> str:
        return f"{self.workers} local thread(s)"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DaskExecutor:
    """Tasks on a Dask cluster: a new LocalCluster of ``workers`` single-threaded worker
    processes (0 = one per core), or the running cluster at ``scheduler`` (an address such as
    ``tcp://host:8786``). ``processes=False`` runs the local workers as threads (tests)."""

    kind = "dask"

    def __init__(self, scheduler: str | None = None, workers: int = 0, progress: bool = False,
                 processes: bool = True, what: str = "running on Dask", timeout: str = "20s"):
        distributed = require("distributed", "cluster", what)
        self.progress = progress
        self._cluster = None
        try:
            if scheduler:
                self.client = distributed.Client(scheduler, timeout=timeout)
            else:
                n = workers or os.cpu_count() or 1
                self._cluster = distributed.LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=":0",
                    silence_logs=40)
                self.client = distributed.Client(self._cluster)
        except (OSError, TimeoutError) as exc:
            target = f"the scheduler at {scheduler}" if scheduler else "a local Dask cluster"
            raise DistributedError(f"cannot connect to {target} ({exc}); check the address and that "
                                   "the scheduler is running (dask scheduler / dask-jobqueue)") from None
        self.scheduler = scheduler

    @property
    def workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def share(self, obj):
        """Send data every task reads to every worker once; pass the returned future to map."""
        return self.client.scatter(obj, broadcast=True, hash=False)

    def map(self, fn: Callable, *iterables: Sequence, desc: str = "", on_result=None,
            progress: bool | None = None) -> list:
        """``[fn(*args) for args in zip(*iterables)]`` on the cluster, results in the given order.

        Items of an iterable may be futures from :meth:`share`. A task's exception is raised
        here (the remaining tasks are cancelled).
        """
        from distributed import as_completed

        args = list(zip(*iterables))
        if not args:
            return []
        futures = [self.client.submit(fn, *a, pure=False) for a in args]
        try:
            return _collect({f: i for i, f in enumerate(futures)}, len(args), as_completed(futures), desc,
                            on_result, self.progress if progress is None else progress)
        except BaseException:
            self.client.cancel(futures)
            raise

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def describe(self) -> str:
        where = f"scheduler {self.scheduler}" if self.scheduler else "a local Dask cluster"
        return f"{self.workers} Dask worker(s) on {where}"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _collect(futures: dict, total: int, completed, desc, on_result, progress) -> list:
    results = [None] * total
    bar = progress_bar(total, desc, progress)
    try:
        for fut in completed:
            i = futures[fut]
            results[i] = fut.result()
            if on_result is not None:
                on_result(i, results[i])
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return results


def make_executor(scheduler: str | None = None, workers: int = 0, dask: bool = True,
                  progress: bool = False, what: str = "running on Dask"):
    """The executor for a command's options: Dask when ``dask`` or a ``scheduler`` is given
    (MissingExtraError if the cluster extra is absent), else local threads."""
    if scheduler or dask:
        return DaskExecutor(scheduler, workers, progress=progress, what=what)
    return ThreadExecutor(workers, progress=progress)


def map_tasks(fn: Callable, specs: Sequence, *, seed: int | None = None, scheduler: str | None = None,
              workers: int = 0, dask: bool = True, progress: bool = True, desc: str = "") -> list:
    """Apply ``fn`` to every spec on a fresh executor and return the results in order.

    With ``seed``, ``fn(spec, task_seed(seed, i))`` is called for the i-th spec, so each task's
    randomness depends on (seed, i) only; without it, ``fn(spec)``.
    """
    with make_executor(scheduler, workers, dask, progress) as ex:
        if seed is None:
            return ex.map(fn, specs, desc=desc)
        return ex.map(fn, specs, [task_seed(seed, i) for i in range(len(specs))], desc=desc)
