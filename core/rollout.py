"""Whole trials of the HML model in the synergy reduction, for planning, estimation and fits.

A trial starts with ``s = d = 0`` (the authors' code resets the command and the velocity
filter; x and W_hat carry over) and runs until the capture rule of :mod:`core.game` holds or
``max_steps`` samples have passed. Randomness comes from ``seed`` alone, so a rollout repeats
exactly whichever thread runs it.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from core.game import CAPTURE_SAMPLES, CAPTURE_VARIANCE, HALF_SQUARE, captured
from core.model import synergy_step
from core.random import normal, seed_state


@njit(cache=True, nogil=True, inline="always")
def synergy_noise(state, sq_d, nu_u, nu_q):
    """Fill ``nu_u`` then ``nu_q`` (4 each) with N(0, diag(D)) draws, ``sq_d = sqrt(D)``, from
    the generator ``state`` (:mod:`core.random`): the synergy-space image ``Phi xi`` of
    standard normal joint noise."""
    for i in range(4):
        nu_u[i] = sq_d[i] * normal(state)
    for i in range(4):
        nu_q[i] = sq_d[i] * normal(state)


@njit(cache=True, nogil=True)
def synergy_trial(p, W, D, x, w_hat, target, seed, max_steps, xs_out):
    """Run one trial in place on ``x`` (2) and ``w_hat`` (2 x 4).

    ``xs_out`` (max_steps x 2) receives the cursor at each sample. Returns the number of
    samples written and whether the target was captured.

    The capture rule (:func:`core.game.captured`) is evaluated only once the last
    ``CAPTURE_SAMPLES`` samples are all inside the square (a running count), which is when it
    can hold: the same result as evaluating it at every sample.
    """
    state = np.empty(4, dtype=np.uint64)
    seed_state(seed, state)
    d = np.zeros(4)
    s = np.zeros(4)
    sq_d = np.sqrt(D)
    nu_u = np.empty(4)
    nu_q = np.empty(4)
    inside = 0  # consecutive samples inside the target square, up to this one
    for k in range(max_steps):
        xs_out[k, 0] = x[0]
        xs_out[k, 1] = x[1]
        if abs(x[0] - target[0]) > HALF_SQUARE or abs(x[1] - target[1]) > HALF_SQUARE:
            inside = 0
        else:
            inside += 1
            if inside >= CAPTURE_SAMPLES and captured(xs_out, k + 1, target, CAPTURE_SAMPLES,
                                                      CAPTURE_VARIANCE):
                return k + 1, True
        synergy_noise(state, sq_d, nu_u, nu_q)
        synergy_step(p, W, D, x, w_hat, d, s, target, nu_u, nu_q)
    return max_steps, False
