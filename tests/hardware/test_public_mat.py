"""The one reader of the public Kamboj et al. .mat data, on a small file written here and on
the real file (compared with scipy's own reading) when it is present."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.io as sio

from hardware.errors import MatDataError
from hardware.public_mat import read_public_mat
from tests.conftest import DATA


def write_small_mat(path, n=3, blocks=2, per_block=2, bad_trial=False):
    rng = np.random.default_rng(0)
    C, phi = rng.standard_normal((2, n)), rng.standard_normal((4, n))
    grid = np.empty((blocks, per_block), dtype=object)
    for b in range(blocks):
        for j in range(per_block):
            T = 4 + b + j
            grid[b, j] = {"time": np.arange(T) * 0.01 + 5.0, "q": rng.standard_normal((n, T)),
                          "x": rng.standard_normal((2, T)), "startPt": [2.5, 2.5], "endPt": [0.5, 4.5]}
    if bad_trial:
        grid[1, 1]["time"] = np.arange(3) * 0.01
    sio.savemat(path, {"data_save": {"C": C, "Phi": phi, "data_all": grid}})
    return C, phi, grid


def test_a_small_file_is_read_block_by_block_with_samples_in_rows(tmp_path):
    C, phi, grid = write_small_mat(tmp_path / "s.mat")
    p = read_public_mat(tmp_path / "s.mat")
    np.testing.assert_allclose(p.C, C)
    np.testing.assert_allclose(p.W() @ phi, C @ np.linalg.pinv(phi) @ phi)
    assert [(t.block, t.index, len(t.t)) for t in p.trials] == [(0, 0, 4), (0, 1, 5), (1, 0, 5), (1, 1, 6)]
    np.testing.assert_allclose(p.trials[3].q, grid[1, 1]["q"].T)
    np.testing.assert_allclose(p.trials[2].x, grid[1, 0]["x"].T)
    np.testing.assert_allclose(p.trials[0].t, grid[0, 0]["time"])  # as recorded, not shifted
    np.testing.assert_allclose(p.trials[0].target, [0.5, 4.5])
    assert p.all_q().shape == (20, 3)


def test_what_is_not_that_data_is_one_error_naming_the_file(tmp_path):
    write_small_mat(tmp_path / "bad.mat", bad_trial=True)
    with pytest.raises(MatDataError, match="bad.mat: block 2, trial 2 has 3 time stamps but 6 joint"):
        read_public_mat(tmp_path / "bad.mat")
    sio.savemat(tmp_path / "other.mat", {"something": np.ones(3)})
    with pytest.raises(MatDataError, match="other.mat is not the Kamboj et al. data"):
        read_public_mat(tmp_path / "other.mat")
    with pytest.raises(MatDataError, match="does not exist"):
        read_public_mat(tmp_path / "none.mat")


@pytest.mark.skipif(not DATA.exists(), reason=f"real data not found at {DATA}")
def test_the_real_file_matches_scipys_reading(real_session):
    p = read_public_mat(DATA)
    grid = real_session.data_all
    assert len(p.trials) == grid.size == 480 and p.n_joints == 19
    for t in (p.trials[0], p.trials[61], p.trials[-1]):
        raw = grid[t.block, t.index]
        np.testing.assert_array_equal(t.q, np.asarray(raw.q, float).T)
        np.testing.assert_array_equal(t.t, np.asarray(raw.time, float))
