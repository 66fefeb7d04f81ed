"""The one reader of the public Kamboj et al. (2024) participant data (``.mat``,
``../shared/data/kamboj2024_subject01.mat``): replay, analysis, export and studies use it.

The file holds a struct ``data_save`` with ``C`` (2 x n, game units per rad), ``Phi`` (4 x n)
and ``data_all`` (blocks x trials of structs with ``time`` (s from the trial's start), ``q``
(n x T, rad), ``x`` (2 x T, game units), ``startPt`` and ``endPt`` (target centres)). Here the
trials come block by block in order, samples in rows. Nothing else is interpreted: W, SoT, RE
and padding to the DK1's 20 joints are the callers' choices (documented where they are made).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hardware.errors import MatDataError


@dataclass(frozen=True)
class MatTrial:
    """One trial: ``block`` and ``index`` (within the block) 0-based; ``t`` (T,) s as recorded
    (from the trial's start, repeats and gaps kept); ``q`` (T, n) rad; ``x`` (T, 2) game
    units; ``start`` and ``target`` (2,) the target centres in game units."""

    block: int
    index: int
    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    start: np.ndarray
    target: np.ndarray


@dataclass(frozen=True)
class MatParticipant:
    """The file's mapping (``C`` (2, n), ``phi`` (4, n)) and its trials, block by block."""

    path: Path
    C: np.ndarray
    phi: np.ndarray
    trials: list[MatTrial] = field(default_factory=list)

    @property
    def n_joints(self) -> int:
        return self.phi.shape[1]

    def W(self) -> np.ndarray:
        """W = C Phi^+ (least squares: the file's C lies almost, not exactly, in Phi's row space)."""
        return self.C @ np.linalg.pinv(self.phi)

    def all_q(self) -> np.ndarray:
        """Every joint sample of every trial, (samples, n) rad."""
        return np.concatenate([t.q for t in self.trials]) if self.trials else np.zeros((0, self.n_joints))


def read_public_mat(path: str | Path) -> MatParticipant:
    """Read the public participant's ``.mat`` file; MatDataError (naming the file and what is
    wrong) when it is missing, not that data, or inconsistent."""
    from scipy.io import loadmat  # scipy.io is slow to import; only the users of the data need it

    path = Path(path)
    if not path.exists():
        raise MatDataError(f"{path} does not exist; give the path of kamboj2024_subject01.mat "
                           "(shared/data)")
    try:
        data = loadmat(path, squeeze_me=True, struct_as_record=False)["data_save"]
        C = np.asarray(data.C, dtype=float)
        phi = np.asarray(data.Phi, dtype=float)
        grid = np.atleast_2d(np.asarray(data.data_all, dtype=object))
    except (KeyError, AttributeError, ValueError, NotImplementedError, OSError) as exc:
        raise MatDataError(f"{path} is not the Kamboj et al. data (a struct data_save with C, Phi "
                           f"and data_all): {exc}") from None
    if phi.ndim != 2 or phi.shape[0] != 4 or C.shape != (2, phi.shape[1]):
        raise MatDataError(f"{path}: C {C.shape} and Phi {phi.shape} do not fit together")
    n = phi.shape[1]
    trials = []
    for b in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            tr = grid[b, j]
            try:
                t = np.atleast_1d(np.asarray(tr.time, dtype=float)).ravel()
                q = np.asarray(tr.q, dtype=float).reshape(n, -1).T
                x = np.asarray(tr.x, dtype=float).reshape(2, -1).T
                start = np.asarray(tr.startPt, dtype=float).ravel()
                target = np.asarray(tr.endPt, dtype=float).ravel()
            except (AttributeError, ValueError) as exc:
                raise MatDataError(f"{path}: block {b + 1}, trial {j + 1} is not a trial of the "
                                   f"Kamboj et al. data (time, q, x, startPt, endPt): {exc}") from None
            if not len(t) == len(q) == len(x):
                raise MatDataError(f"{path}: block {b + 1}, trial {j + 1} has {len(t)} time stamps "
                                   f"but {len(q)} joint and {len(x)} cursor samples")
            trials.append(MatTrial(b, j, t, q, x, start, target))
    return MatParticipant(path, C, phi, trials)
