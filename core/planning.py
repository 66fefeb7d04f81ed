"""Monte Carlo tree search over target sequences for the SNMPC curriculum (paper Sec. 3.3).

A *sample* is one draw of the learner's state (cursor ``x`` and skill ``W_hat``) from the
belief. From every sample the search rolls the HML model in the synergy reduction
(:func:`core.rollout.synergy_trial`) through every admissible target sequence of length ``P``:
each trial may go to any of the 3 targets other than the one it starts from, so there are
``3**P`` sequences and ``3 + 9 + ... + 3**P`` trials per sample (a node shared by several
sequences -- a common prefix -- is rolled once).

After each simulated trial ``i`` the stage cost is::

    l_i = beta_W ||W_tilde_i|| + beta_RE RE_i + beta_SoT SoT_i,   W_tilde = W_hat - W

and a sequence's cost is ``sum_{i < P} l_i + beta_P l_P``. The skill norm is the weighted
spectral norm ``||W_tilde diag(sqrt(g))||_2`` with ``g`` = ``skill_weights``: ones give the
paper's ``||W_tilde||_2``, ``D / ||C||_2**2`` gives the FME itself.

Sample sharing: per sample, every prefix is rolled once and all the sequences that continue it
start from that same simulated state, so sequences are compared on the same draws while each
sequence's estimate stays the plain mean over ``M`` independent paths (unbiased). Seeds are
indexed by (sample, depth): ``seeds[m, d]`` drives every trial at depth ``d`` of sample ``m``.
Sharing a seed across sibling branches is a convention, not a variance reduction -- the same
noise moves the learner differently towards different targets, and we measured no smaller
spread of the Q differences than with independent seeds (tests/plugins/test_planning.py).

Everything here is deterministic for given seeds, whichever thread runs it: each rollout draws
its noise from its own :mod:`core.random` generator seeded with its seed.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from core.curriculum import admissible
from core.game import TARGETS, TIMEOUT_S
from core.model import fme_synergy
from core.rollout import synergy_trial

N_TARGETS = len(TARGETS)
N_BRANCH = N_TARGETS - 1  #: admissible next targets from any target
#: Index of each weight in the packed array the tree kernel takes.
BETA_W, BETA_RE, BETA_SOT, BETA_P = range(4)


@njit(cache=True, nogil=True)
def trial_metrics(xs, n, start, target, re_index):
    """RE and SoT of the simulated trial ``xs[:n]`` (rows of 2, game units, one per sample).

    RE (game units) is the distance to the target centre at sample ``min(n - 1, re_index)``
    (``re_index = TIMEOUT_S / dt``: the end of the movement or 2 s after it starts); SoT
    (dimensionless) the largest perpendicular distance from the start-to-target line over its
    length. The same definitions as :func:`core.game.reach_error` and
    :func:`core.game.straightness`, on uniformly sampled paths, in a form numba can compile.
    """
    k = min(n - 1, re_index)
    re = np.sqrt((xs[k, 0] - target[0]) ** 2 + (xs[k, 1] - target[1]) ** 2)
    l0 = target[0] - start[0]
    l1 = target[1] - start[1]
    length = np.sqrt(l0 * l0 + l1 * l1)
    perp = 0.0
    for i in range(n):
        d = abs((xs[i, 0] - start[0]) * l1 - (xs[i, 1] - start[1]) * l0)
        if d > perp:
            perp = d
    return re, perp / length / length


@njit(cache=True, nogil=True)
def stage_cost(w_hat, W, skill_weights, re, sot, betas):
    """``beta_W ||(W_hat - W) diag(sqrt(g))||_2 + beta_RE RE + beta_SoT SoT`` for one trial."""
    w_tilde = w_hat - W
    return (betas[BETA_W] * fme_synergy(w_tilde, skill_weights)
            + betas[BETA_RE] * re + betas[BETA_SOT] * sot)


@njit(cache=True, nogil=True)
def propagate(p, W, D, x, w_hat, targets, seeds, max_steps):
    """Roll every sample through the known target sequence ``targets`` (indices), in place.

    ``x`` (M x 2) and ``w_hat`` (M x 2 x 4) are the samples' cursor and skill; trial ``t`` of
    sample ``m`` uses seed ``seeds[m, t]``. Used for the trials whose targets are already fixed
    (the running trial when planning ahead, the history for the open-loop belief).
    """
    xs = np.empty((max_steps, 2))
    M = x.shape[0]
    for m in range(M):
        for t in range(targets.shape[0]):
            synergy_trial(p, W, D, x[m], w_hat[m], TARGETS[targets[t]], seeds[m, t], max_steps, xs)


@njit(cache=True, nogil=True)
def tree_costs(p, W, D, skill_weights, x0, w0, current, horizon, seeds, max_steps, betas,
               re_index, out):
    """Cost of every target sequence of length ``horizon`` from every sample, into ``out``.

    ``x0`` (M x 2), ``w0`` (M x 2 x 4): the samples at the start of the first planned trial,
    whose start target is ``current``. ``seeds`` (M x horizon): seed of each depth (see the
    module docstring). ``out`` (M x 3**horizon): ``out[m, s]`` is the
    cost of sequence ``s`` from sample ``m``, with ``s`` written in base 3 (most significant
    digit = first trial); digit ``c`` at a node starting from target ``t`` goes to the ``c``-th
    target of ``admissible(t)`` (ascending, ``t`` skipped). A trial that has not captured after
    ``max_steps`` samples ends there (its cost counts as it is).
    """
    M = x0.shape[0]
    n_seq = N_BRANCH ** horizon
    xs = np.empty((max_steps, 2))
    xb = np.empty((horizon + 1, 2))
    wb = np.empty((horizon + 1, 2, 4))
    cost = np.zeros(horizon + 1)
    tgt = np.empty(horizon + 1, dtype=np.int64)
    digits = np.empty(horizon, dtype=np.int64)
    prev = np.full(horizon, -1, dtype=np.int64)
    for m in range(M):
        xb[0] = x0[m]
        wb[0] = w0[m]
        tgt[0] = current
        prev[:] = -1
        for s in range(n_seq):
            rem = s
            for d in range(horizon - 1, -1, -1):
                digits[d] = rem % N_BRANCH
                rem //= N_BRANCH
            first = 0
            while first < horizon and digits[first] == prev[first]:
                first += 1
            for d in range(first, horizon):
                c = digits[d]
                nxt = c if c < tgt[d] else c + 1
                tgt[d + 1] = nxt
                xb[d + 1] = xb[d]
                wb[d + 1] = wb[d]
                n, _ = synergy_trial(p, W, D, xb[d + 1], wb[d + 1], TARGETS[nxt], seeds[m, d],
                                     max_steps, xs)
                re, sot = trial_metrics(xs, n, TARGETS[tgt[d]], TARGETS[nxt], re_index)
                weight = betas[BETA_P] if d == horizon - 1 else 1.0
                cost[d + 1] = cost[d] + weight * stage_cost(wb[d + 1], W, skill_weights, re, sot, betas)
                prev[d] = c
            out[m, s] = cost[horizon]


def re_index(dt: float) -> int:
    """Sample index at which RE is read: ``TIMEOUT_S`` after the trial starts (dt in s)."""
    return int(round(TIMEOUT_S / dt))


def sequences(current: int, horizon: int) -> np.ndarray:
    """The target sequences in the order of :func:`tree_costs` columns (3**horizon x horizon)."""
    out = np.empty((N_BRANCH ** horizon, horizon), dtype=np.int64)
    for s in range(N_BRANCH ** horizon):
        digits = np.base_repr(s, N_BRANCH).zfill(horizon) if horizon else ""
        t = current
        for d, ch in enumerate(digits):
            t = admissible(t)[int(ch)]
            out[s, d] = t
    return out


def q_values(costs: np.ndarray) -> np.ndarray:
    """Q of each first target from the per-sample sequence costs (M x 3**P).

    ``V(s)`` is the Monte Carlo mean over samples; ``Q(v) = min`` of ``V`` over the sequences
    that start with ``v`` -- the first stage cost plus the best expected remainder, the tree
    search of the paper over open-loop sequences. Returns 3 values in ``admissible`` order.
    """
    values = costs.mean(axis=0)
    return values.reshape(N_BRANCH, -1).min(axis=1)


def softmin(q: np.ndarray, tau: float) -> np.ndarray:
    """``p_i ∝ exp(-(q_i - min q) / tau)``; ``tau = 0`` is the greedy choice (ties share).

    ``tau`` has the units of the cost. Non-finite Q values get probability 0; if none is
    finite the choice is uniform.
    """
    q = np.asarray(q, dtype=float)
    ok = np.isfinite(q)
    if not ok.any():
        return np.full(len(q), 1.0 / len(q))
    z = np.where(ok, q - q[ok].min(), np.inf)
    if tau == 0:
        w = (z == 0).astype(float)
    else:
        w = np.exp(-z / tau)
    return w / w.sum()
