"""The `default` participant learns in the paper's simulated regime (2 of the benchmark's 10
seeds here; benchmarks/fme_curve.py measures all 10 and draws docs/fme_default.png)."""
import numpy as np
import pytest

from sessions.config import resolve
from sessions.simulate import run_without_file


@pytest.mark.slow
def test_default_starts_misaligned_and_crosses_fme_02_in_the_papers_window():
    runs = [run_without_file(resolve({"session.seed": s, "estimator.enabled": False})) for s in (1, 2)]
    assert all(0.9 <= r["fme0"] <= 1.5 for r in runs)  # sqrt 2 at calibration, less after familiarization
    fme = np.mean([r["fme"] for r in runs], axis=0)
    assert len(fme) == 480
    assert all(len(r["fallback"]) == 480 and not r["fallback"].any() for r in runs)  # random never falls back
    cross = int(np.flatnonzero(fme < 0.2)[0]) + 1
    assert 200 <= cross <= 450
    durations = np.concatenate([r["duration"] for r in runs]).reshape(2, 8, 60)
    medians = np.median(durations, axis=(0, 2))
    assert medians.min() >= 1.0 and medians.max() <= 6.0
    sot = np.array([r["sot"] for r in runs])
    assert np.median(sot[:, -60:]) < np.median(sot[:, :60])
