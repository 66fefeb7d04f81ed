"""Shared fixtures: the real participant's data and small synthetic mappings."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "kamboj2024_subject01.mat"


@pytest.fixture(scope="session")
def real_session():
    """The public Kamboj 2024 participant (skips when ../shared/data is absent)."""
    if not DATA.exists():
        pytest.skip(f"real data not found at {DATA} (the shared/ folder beside the checkout)")
    import scipy.io as sio

    return sio.loadmat(DATA, squeeze_me=True, struct_as_record=False)["data_save"]


def orthogonal_phi(n: int, seed: int = 0, norms=(1.5, 2.0, 2.5, 3.0)) -> np.ndarray:
    """A 4 x n Phi with orthogonal rows of the given norms."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, 4)))
    return q.T * np.asarray(norms)[:, None]


@pytest.fixture
def synthetic_mapping():
    """(C, Phi, W) for 20 joints with C = W Phi exactly."""
    phi = orthogonal_phi(20)
    W = np.array([[-0.9, -0.2, 0.03, 0.02], [-0.07, 0.93, 0.05, 0.04]])
    return W @ phi, phi, W
