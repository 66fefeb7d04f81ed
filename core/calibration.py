"""From calibration postures to the participant's joint-to-cursor mapping (paper Sec. 2).

Decisions where the paper is ambiguous (also in docs/calibration.md):

- The mean posture ``q_mean`` is the mean of all accepted calibration samples; it maps to the
  window centre (2.5, 2.5).
- PCA is the eigen-decomposition of the sample covariance (ddof = 1) of the centred samples;
  each component's sign is fixed so that its largest-magnitude entry is positive.
- The raw cursor axes are ``z_k = sqrt(lambda_k) pc_k^T (q - q_mean)`` for the 2nd and 3rd
  components (k = 2, 3), as in the paper; ``z_k`` has standard deviation ``lambda_k`` on the
  calibration data.
- "The window spans one standard deviation" is read as: the window reaches one standard
  deviation either side of the mean posture. With sd = RMS of the two axes' standard deviations
  one game unit is ``sd / 2.5`` (isotropic, so that distances mean the same on both axes). The
  literal reading (width = 1 SD) makes the mapping about twice as sensitive as the published
  participant's (C rows of 2 to 2.6 units/rad), which puts glove noise near the capture
  threshold; this reading matches the published scale.
- Phi holds the 4 leading components scaled exactly like C (``sqrt(lambda_k) pc_k / unit``),
  so ``C = W Phi`` holds exactly with ``W = [[0, 1, 0, 0], [0, 0, 1, 0]]``; the rows of Phi are
  orthogonal but not of unit length, as in the published data.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import CalibrationError
from core.game import TARGETS, WINDOW

N_SYNERGIES = 4
CENTRE = np.array([WINDOW / 2, WINDOW / 2])


@dataclass(frozen=True)
class CalibrationSettings:
    """Acceptance limits. min_samples: per posture; hold_tol_rad: RMS deviation (rad) from the
    posture's median above which it counts as not held; min_variance_ratio: smallest admissible
    lambda_4 / lambda_1 (below it the data are rank-deficient); distinct_tol_rad: two postures
    closer than this (RMS over joints, rad) are the same posture."""

    min_samples: int = 50
    hold_tol_rad: float = 0.12
    min_variance_ratio: float = 1e-4
    distinct_tol_rad: float = 0.05


@dataclass(frozen=True)
class Mapping:
    """A participant's mapping. Shapes: phi (4, n), W (2, 4), C (2, n) in game units per rad,
    q_mean (n,) rad, unit in raw-projection units per game unit, eigenvalues (n,) rad^2
    descending, explained = fraction of variance in the 4 synergies."""

    phi: np.ndarray
    W: np.ndarray
    C: np.ndarray
    q_mean: np.ndarray
    unit: float
    eigenvalues: np.ndarray
    explained: float

    def cursor(self, q: np.ndarray) -> np.ndarray:
        """Cursor position(s) in game units for joint angles ``q`` (n,) or (T, n)."""
        return (np.asarray(q) - self.q_mean) @ self.C.T + CENTRE

    @property
    def D(self) -> np.ndarray:
        """Squared row norms of Phi (the diagonal of Phi Phi^T)."""
        return np.einsum("ij,ij->i", self.phi, self.phi)


def _posture_groups(samples, labels):
    order = list(dict.fromkeys(labels))
    labels = np.asarray(labels)
    return order, {name: samples[labels == name] for name in order}


def hold_rms(samples: np.ndarray) -> float:
    """How still a posture was held: RMS (rad) of its samples (T, n) around their median."""
    return float(np.sqrt(np.mean((samples - np.median(samples, axis=0)) ** 2)))


def _check_postures(order, groups, settings):
    bad = [n for n in order if not np.all(np.isfinite(groups[n]))]
    if bad:
        raise CalibrationError(
            f"calibration samples of {', '.join(bad)} contain NaN or infinite joint angles "
            "(glove dropout?); check the glove and record these postures again", tuple(bad))
    few = [n for n in order if len(groups[n]) < settings.min_samples]
    if few:
        raise CalibrationError(
            f"too few samples for {', '.join(few)} (need {settings.min_samples} each); "
            "hold these postures longer", tuple(few))
    shaky = [n for n in order if hold_rms(groups[n]) > settings.hold_tol_rad]
    if shaky:
        raise CalibrationError(
            f"posture {', '.join(shaky)} was not held still (joint RMS above "
            f"{settings.hold_tol_rad} rad); record it again holding the hand steady", tuple(shaky))


def _duplicates(order, groups, settings):
    means = {n: groups[n].mean(axis=0) for n in order}
    dup = []
    for i, a in enumerate(order):
        for b in order[:i]:
            if np.sqrt(np.mean((means[a] - means[b]) ** 2)) < settings.distinct_tol_rad:
                dup.append(a)
                break
    return dup


def calibrate(samples: np.ndarray, labels, settings: CalibrationSettings = CalibrationSettings()) -> Mapping:
    """Compute the mapping from posture samples (T, n) in rad and a label per sample.

    Raises :class:`CalibrationError` naming the postures to redo when a posture has too few or
    non-finite samples, was not held, the data are flat or rank-deficient, or a target is out
    of the cursor range the postures reach.
    """
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 2 or len(labels) != len(samples):
        raise CalibrationError("calibration needs a (samples x joints) array and one label per sample")
    if samples.shape[1] < N_SYNERGIES + 1:
        raise CalibrationError(f"calibration needs at least {N_SYNERGIES + 1} joints, got {samples.shape[1]}")
    order, groups = _posture_groups(samples, labels)
    if len(order) < N_SYNERGIES + 1:
        raise CalibrationError(
            f"only {len(order)} postures recorded; at least {N_SYNERGIES + 1} distinct postures "
            "are needed for 4 synergies", tuple(order))
    _check_postures(order, groups, settings)

    q_mean = samples.mean(axis=0)
    eigenvalues, vectors = np.linalg.eigh(np.cov(samples - q_mean, rowvar=False))
    eigenvalues = np.clip(eigenvalues[::-1], 0.0, None)
    vectors = vectors[:, ::-1]
    if eigenvalues[0] <= 1e-12 or eigenvalues[N_SYNERGIES - 1] / eigenvalues[0] < settings.min_variance_ratio:
        dup = _duplicates(order, groups, settings)
        redo = tuple(dup) if dup else tuple(order)
        what = (f"{', '.join(dup)} repeat other postures" if dup
                else "the postures do not differ enough")
        raise CalibrationError(
            f"calibration data are flat or rank-deficient ({what}); form postures "
            f"{', '.join(redo)} again, distinctly", redo)
    pcs = vectors[:, :N_SYNERGIES].T.copy()
    for k in range(N_SYNERGIES):
        if pcs[k, np.argmax(np.abs(pcs[k]))] < 0:
            pcs[k] = -pcs[k]
    sd_axes = eigenvalues[1:3]  # sd of z_k = sqrt(l_k) pc_k^T (q - q_mean) is l_k
    unit = float(np.sqrt(np.mean(sd_axes ** 2)) / (WINDOW / 2))
    phi = np.sqrt(eigenvalues[:N_SYNERGIES])[:, None] * pcs / unit
    W = np.zeros((2, N_SYNERGIES))
    W[0, 1] = W[1, 2] = 1.0
    mapping = Mapping(phi=phi, W=W, C=W @ phi, q_mean=q_mean, unit=unit, eigenvalues=eigenvalues,
                      explained=float(eigenvalues[:N_SYNERGIES].sum() / eigenvalues.sum()))
    _check_reachable(mapping, samples, order, groups)
    return mapping


def reaches(C, lo, hi, point) -> bool:
    """Whether ``C q = point`` for some ``q`` with ``lo <= q <= hi`` (C: 2 x n; game units).

    The image of the box is a zonotope: the centre ``C (lo + hi) / 2`` plus the segments
    ``[-1, 1] g_i``, ``g_i = C[:, i] (hi_i - lo_i) / 2``. In the plane it is a convex polygon
    whose edges are parallel to the generators, so the point is inside exactly when, for every
    direction ``u`` perpendicular to a generator, ``|u . (point - centre)| <= sum_i |u . g_i|``;
    the generators' own directions are checked too, so that a polygon flattened to a segment
    (all generators parallel) is also bounded along it. Exact, a few microseconds, and it
    spares every session the import of scipy.optimize (about 0.5 s) that a linear program
    (the check before) needed.
    """
    C = np.asarray(C, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    gens = C * (hi - lo) / 2.0
    offset = np.asarray(point, dtype=float) - C @ ((lo + hi) / 2.0)
    gens = gens[:, np.linalg.norm(gens, axis=0) > 0]
    scale = 1e-9 * (1.0 + np.abs(gens).sum() + np.abs(offset).sum())  # round-off allowance
    if gens.shape[1] == 0:
        return bool(np.linalg.norm(offset) <= scale)
    directions = np.concatenate([np.stack([-gens[1], gens[0]]), gens], axis=1)
    directions /= np.linalg.norm(directions, axis=0)
    reach = np.abs(directions.T @ gens).sum(axis=1)
    return bool(np.all(np.abs(directions.T @ offset) <= reach + scale))


def _check_reachable(mapping, samples, order, groups):
    """Every target must be reachable with joint angles inside the range the calibration
    showed (each joint between its smallest and largest calibrated angle): a linear
    feasibility problem ``C (q - q_mean) + centre = target`` with box bounds on q (:func:`reaches`)."""
    lo, hi = samples.min(axis=0), samples.max(axis=0)
    mean_cursor = mapping.C @ mapping.q_mean
    outside = [target for target in TARGETS
               if not reaches(mapping.C, lo, hi, target - CENTRE + mean_cursor)]
    if outside:
        points = np.array([mapping.cursor(groups[n].mean(axis=0)) for n in order])
        redo = []
        for target in outside:
            name = order[int(np.argmin(np.linalg.norm(points - target, axis=1)))]
            if name not in redo:
                redo.append(name)
        where = ", ".join(f"({a:g}, {b:g})" for a, b in outside)
        raise CalibrationError(
            f"target(s) {where} are outside the range the postures reach; form {', '.join(redo)} "
            "again more fully", tuple(redo))
