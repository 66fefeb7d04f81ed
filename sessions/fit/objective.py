"""The fit's three objectives (the paper's appendix): how far a parameter set's simulated
session is from the participant's, trial by trial.

For a parameter vector ``[gamma, eta, mu, k_P, sigma_u, sigma_q]`` (with ``a`` and ``dt``
fixed, W_hat(0) given) one evaluation simulates the participant's whole session with
:func:`core.fit_kernels.session_metrics`: every trial as long as the participant's, to the
same target from the same start, W_hat carried over. Where the participant's C is not exactly
W Phi (the public data), the cursor motion of the joint command outside the synergies is part
of the simulation (:func:`core.fit_kernels.residual_factor`), as in the joint-space model. Then

- ``f_RE  = || RE_model  - RE_data  ||_2`` over trials (game units),
- ``f_SoT = || SoT_model - SoT_data ||_2`` over trials (dimensionless),
- ``f_TE  = || TE ||_2`` over trials, TE of a trial being the Frobenius norm of the model's
  minus the participant's cursor path on the model's time grid (game units).

The data's RE and SoT are those recorded for the trial (computed with :mod:`core.game` on the
recorded samples); its path is resampled at the model's ``dt`` by linear interpolation of the
time stamps (repeated stamps dropped). Every model trial starts where the participant's did
(``carry_x=False``, the default: trials compare one by one) or, with ``carry_x``, where the
model's previous trial ended (the authors' session code). A model run that diverges scores :data:`PENALTY` on all
three. Randomness comes only from ``seed``: the trials' noise seeds are drawn from it with
numpy's SeedSequence, so an evaluation repeats exactly on any worker.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from core.fit_kernels import residual_factor, session_metrics
from core.game import TARGETS, TIMEOUT_S
from core.model import W_HAT_0_KAMBOJ, HMLParams
from sessions.analysis.data import Participant, unique_times

NAMES = ("gamma", "eta", "mu", "k_P", "sigma_u", "sigma_q")  #: the fitted parameters, in order
OBJECTIVES = ("f_RE", "f_SoT", "f_TE")
PENALTY = 1e6  #: objective value of a diverged simulation


@dataclass
class FitData:
    """One participant's session prepared for the kernel. Shapes: J trials, S resampled samples.

    ``W`` (2, 4) synergy weights and ``D`` (4,) squared synergy norms of the mapping; ``x0``,
    ``starts``, ``targets`` (J, 2) game units; ``n_samples`` and ``offsets`` (J,) into
    ``data_xs`` (S, 2), the participant's cursor at ``dt`` steps; ``re``/``sot`` (J,) the data's
    metrics; ``dt`` (s); ``re_sample``: the sample at the RE timeout.
    """

    name: str
    source: str
    W: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    starts: np.ndarray
    targets: np.ndarray
    n_samples: np.ndarray
    offsets: np.ndarray
    data_xs: np.ndarray
    re: np.ndarray
    sot: np.ndarray
    dt: float
    re_sample: int
    L: np.ndarray  #: (2, 2) cursor noise factor of the joint command outside the synergies

    @property
    def trials(self) -> int:
        return len(self.targets)

    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of the prepared arrays: which data a fit saw."""
        h = hashlib.sha256()
        for a in (self.W, self.D, self.L, self.x0, self.targets, self.n_samples, self.data_xs):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]


def prepare(p: Participant, dt: float = 0.01, timeout: float = TIMEOUT_S) -> FitData:
    """Resample a participant's trials at the model's step ``dt`` (s) for the fit."""
    xs, n, x0, starts, targets = [], [], [], [], []
    for tr in p.trials:
        t, x = unique_times(tr.t, tr.x)
        m = int(round((t[-1] - t[0]) / dt)) + 1 if len(t) > 1 else 1
        grid = t[0] + np.arange(m) * dt
        xs.append(np.column_stack([np.interp(grid, t, x[:, 0]), np.interp(grid, t, x[:, 1])]))
        n.append(m)
        x0.append(x[0])
        starts.append(TARGETS[tr.start])
        targets.append(TARGETS[tr.target])
    n = np.asarray(n, dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
    D = np.einsum("ij,ij->i", p.phi, p.phi)
    return FitData(p.name, str(p.source), np.ascontiguousarray(p.W, dtype=float), D, np.array(x0),
                   np.array(starts), np.array(targets), n, offsets, np.vstack(xs),
                   np.array([tr.re for tr in p.trials]), np.array([tr.sot for tr in p.trials]),
                   float(dt), int(np.floor(timeout / dt + 1e-9)), residual_factor(p.C, p.phi))


def kernel_params(values, a: float = 10.0, dt: float = 0.01) -> np.ndarray:
    """The kernel's packed parameter array from the 6 fitted values (validated by HMLParams)."""
    return HMLParams(*[float(v) for v in values], a=a, dt=dt).as_array()


def trial_seeds(seed: int, trials: int) -> np.ndarray:
    """Noise seeds of the trials of one evaluation, drawn from ``seed`` (SeedSequence)."""
    return np.random.SeedSequence(int(seed)).generate_state(trials).astype(np.int64)


def simulate(values, data: FitData, seed: int, a: float = 10.0, w_hat0=W_HAT_0_KAMBOJ,
             carry_x: bool = False) -> dict:
    """One simulated session: per-trial ``re``, ``sot``, ``te`` (NaN after a divergence),
    ``w_hat`` (J, 2, 4) after each trial, and ``completed`` (trials before any divergence)."""
    J = data.trials
    re, sot, te = (np.full(J, np.nan) for _ in range(3))
    w_hat = np.full((J, 2, 4), np.nan)
    done = session_metrics(kernel_params(values, a, data.dt), data.W, data.D,
                           np.ascontiguousarray(w_hat0, dtype=float), data.x0, data.starts, data.targets,
                           data.n_samples, data.offsets, data.data_xs, data.re_sample,
                           trial_seeds(seed, J), re, sot, te, w_hat, carry_x, data.L)
    return {"re": re, "sot": sot, "te": te, "w_hat": w_hat, "completed": int(done)}


def objectives(values, data: FitData, seed: int, a: float = 10.0, w_hat0=W_HAT_0_KAMBOJ,
               carry_x: bool = False) -> np.ndarray:
    """``[f_RE, f_SoT, f_TE]`` of one evaluation (PENALTY each if the simulation diverged)."""
    out = simulate(values, data, seed, a, w_hat0, carry_x)
    if out["completed"] < data.trials:
        return np.full(3, PENALTY)
    return np.array([np.linalg.norm(out["re"] - data.re), np.linalg.norm(out["sot"] - data.sot),
                     np.linalg.norm(out["te"])])


def mean_objectives(values, data: FitData, seeds, a: float = 10.0, w_hat0=W_HAT_0_KAMBOJ,
                    carry_x: bool = False) -> dict:
    """Mean and standard deviation of the objectives over evaluations with the given seeds."""
    F = np.array([objectives(values, data, s, a, w_hat0, carry_x) for s in seeds])
    return {"mean": F.mean(axis=0), "std": F.std(axis=0, ddof=1) if len(F) > 1 else np.zeros(3), "all": F}
