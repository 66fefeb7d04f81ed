"""Confidence intervals of means: the one ``mean_ci`` of studies, leverage and the analysis."""
from __future__ import annotations

import warnings

import numpy as np


def mean_ci(values, level: float = 0.95):
    """Mean over the first axis and the half-width of its two-sided Student t interval at
    ``level``, ignoring NaN (each column counts its own finite values). For a 1-D sample two
    floats, else two arrays of the remaining shape. The mean is NaN where no value is finite,
    the half-width NaN where fewer than two are (an interval is undefined there)."""
    from scipy import stats

    values = np.asarray(values, dtype=float)
    finite = np.isfinite(values)
    n = finite.sum(axis=0)
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: NaN, as documented
        mean = np.nanmean(np.where(finite, values, np.nan), axis=0)
        sd = np.nanstd(np.where(finite, values, np.nan), axis=0, ddof=1)
        half = stats.t.ppf(0.5 + level / 2, np.maximum(n - 1, 1)) * sd / np.sqrt(n)
    half = np.where(n >= 2, half, np.nan)
    if values.ndim == 1:
        return float(mean), float(half)
    return mean, half
