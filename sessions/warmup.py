"""Compiling the numba kernels at start-up, never for the first time inside a trial.

The kernels are ``cache=True``: after the first run this mostly loads them from disk. The
surest way to touch every kernel a session uses (participant model, game rules, the estimator
and the curriculum's planner) is to run what a session runs: one tiny simulated session with
the same curriculum and estimator, on the virtual clock, without a file.
"""
from __future__ import annotations

import time
from collections.abc import Iterator

from core.errors import ConsoleError
from core.filter.particle import ready_parallel_kernel
from sessions import config as cfg
from sessions.config import SessionConfig
from sessions.estimation import make_estimator
from sessions.simulate import build_simulated

#: The tiny session: 1 trial after a short familiarization (calibration as configured).
WARMUP_OVERRIDES = {"protocol.blocks": 1, "protocol.trials_per_block": 1,
                    "protocol.familiarization_s": 0.5, "glove.realtime": False,
                    "glove.source": "simulated"}


def warm_up(config: SessionConfig, parallel_catch_up: bool = False) -> float:
    """Run the tiny session with ``config``'s curriculum, model and estimator; returns seconds.
    ``parallel_catch_up`` (``simulate``): also make the filter's parallel kernel ready for the
    session's catch-up (:func:`core.filter.particle.ready_parallel_kernel`; compiled once, about
    6 s on a first run, then loaded from the cache)."""
    t = time.perf_counter()
    tiny = cfg.resolve({**dict(cfg.flatten(config.data)), **WARMUP_OVERRIDES}, source="warm-up")
    build_simulated(tiny, None, estimator=make_estimator(tiny)).runner.run()
    if parallel_catch_up:
        ready_parallel_kernel()
    return time.perf_counter() - t


def warm_up_curriculum(name: str) -> float:
    """Warm up with the default configuration and curriculum ``name``."""
    return warm_up(cfg.resolve({"session.curriculum": name}, source="warm-up"))


def warm_up_curricula(names) -> Iterator[str]:
    """Warm up each curriculum of ``names`` in turn, yielding a progress line before each;
    returns (as the generator's value) ``(seconds, skipped)``, ``skipped`` holding "name: why"
    for curricula whose tiny session could not be built with default settings (they compile
    at first use). Anything but our own errors propagates: it is a bug to report."""
    t0 = time.perf_counter()
    skipped = []
    for name in names:
        yield f"Preparing the numerical kernels (numba) for curriculum '{name}'..."
        try:
            warm_up_curriculum(name)
        except ConsoleError as exc:
            skipped.append(f"{name}: {exc}")
    return time.perf_counter() - t0, skipped
