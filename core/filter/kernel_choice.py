"""Which of the particle filter's two kernels runs a trial: the serial one or the parallel one.

Both give the same bits (:mod:`core.filter.kernels`); only the time differs. The parallel
kernel waits for its second thread twice per glove sample, so it pays only where that thread
gets a core at once: beside a busy thread or process, or on a VM whose second core is away for
a while, it is slower than one thread (docs/estimation.md, "Both cores").
"""
from __future__ import annotations

#: Once the choice is timed, the kernel that lost is timed again every this many trials (a core
#: that was busy may be free again, and the other way round).
RETRY_EVERY = 8


class KernelChoice:
    """The kernel of each trial. ``parallel_setting``: ``[estimator] parallel`` (already
    checked against the threading layer), honoured as given. Otherwise the serial kernel runs
    until :meth:`all_cores`; from then on each kernel is timed on a trial (the parallel one
    first; a kernel's first trial in this filter is not timed, so that one-time costs of a
    first call cannot decide the choice: loading the kernel, should it not have been made
    ready beforehand as ``simulate`` does), then the one that cost less per sample in its
    latest timed trial runs, the other every :data:`RETRY_EVERY` th trial.

    :meth:`all_cores` may be called from another thread than :meth:`parallel` and
    :meth:`took` (it only sets a flag, read at the next trial)."""

    def __init__(self, parallel_setting: bool):
        self.parallel_setting = parallel_setting
        self._all_cores = False
        self._cost: dict[bool, float] = {}  # seconds per sample of the latest timed trial, by kernel
        self._timed = 0  # trials timed since all_cores
        self._used: set[bool] = set()  # kernels that ran a trial already

    def all_cores(self) -> None:
        """Nothing else needs the cores any more: choose by time from the next trial on."""
        self._all_cores = True

    def parallel(self) -> bool:
        """True: the next trial runs on the parallel kernel."""
        if self.parallel_setting or not self._all_cores:
            return self.parallel_setting
        for kernel in (True, False):
            if kernel not in self._cost:
                return kernel
        faster = self._cost[True] <= self._cost[False]
        return (not faster) if self._timed % RETRY_EVERY == RETRY_EVERY - 1 else faster

    def took(self, parallel: bool, seconds: float, samples: int) -> None:
        """A trial of ``samples`` glove samples took ``seconds`` (wall) on that kernel."""
        if parallel not in self._used:
            self._used.add(parallel)
        elif self._all_cores and not self.parallel_setting and samples > 0:
            self._cost[parallel] = seconds / samples
            self._timed += 1
