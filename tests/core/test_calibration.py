"""Calibration: PCA mapping against an independent SVD, and every degenerate input."""
import numpy as np
import pytest

from core.calibration import CENTRE, calibrate, reaches
from core.errors import CalibrationError
from core.game import WINDOW
from sessions.resources import load_postures


def record(postures: dict, n=120, tremor=0.01, seed=0):
    rng = np.random.default_rng(seed)
    samples, labels = [], []
    for name, q in postures.items():
        samples.append(np.asarray(q) + tremor * rng.standard_normal((n, len(q))))
        labels += [name] * n
    return np.vstack(samples), labels


@pytest.fixture(scope="module")
def asl():
    return load_postures("asl")


def test_mapping_matches_an_independent_svd(asl):
    samples, labels = record(asl)
    m = calibrate(samples, labels)
    centred = samples - samples.mean(0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    lam = sv ** 2 / (len(samples) - 1)
    np.testing.assert_allclose(m.eigenvalues[:6], lam[:6], rtol=1e-9)
    for k in range(4):  # rows of Phi are the leading PCs, up to sign, scaled by sqrt(lambda)/unit
        row = m.phi[k] / np.linalg.norm(m.phi[k])
        assert abs(row @ vt[k]) == pytest.approx(1.0, abs=1e-9)
        assert np.linalg.norm(m.phi[k]) == pytest.approx(np.sqrt(lam[k]) / m.unit, rel=1e-9)
    np.testing.assert_allclose(m.C, m.phi[1:3], atol=1e-12)  # C: the 2nd and 3rd components
    np.testing.assert_allclose(m.C, m.W @ m.phi, atol=1e-12)
    assert m.explained == pytest.approx(lam[:4].sum() / lam.sum(), rel=1e-9)


def test_window_is_centred_on_the_mean_posture_and_spans_one_sd_each_side(asl):
    samples, labels = record(asl, seed=3)
    m = calibrate(samples, labels)
    np.testing.assert_allclose(m.cursor(m.q_mean), CENTRE, atol=1e-12)
    x = m.cursor(samples)
    np.testing.assert_allclose(x.mean(0), CENTRE, atol=1e-9)
    rms_sd = np.sqrt(np.mean(x.var(axis=0, ddof=1)))
    assert rms_sd == pytest.approx(WINDOW / 2, rel=1e-9)


def test_nan_samples_name_the_posture(asl):
    samples, labels = record(asl)
    samples[labels.index("B") + 5, 3] = np.nan
    with pytest.raises(CalibrationError, match="B") as info:
        calibrate(samples, labels)
    assert info.value.postures == ("B",)


def test_too_few_samples_name_the_posture(asl):
    samples, labels = record(asl)
    first = labels.index("C")
    keep = np.r_[0:first + 10, first + 120:len(labels)]
    with pytest.raises(CalibrationError, match="too few samples for C") as info:
        calibrate(samples[keep], [labels[i] for i in keep])
    assert info.value.postures == ("C",)


def test_a_posture_not_held_is_named(asl):
    samples, labels = record(asl)
    rng = np.random.default_rng(9)
    idx = [i for i, lab in enumerate(labels) if lab == "D"]
    samples[idx] += 0.4 * rng.standard_normal((len(idx), samples.shape[1]))
    with pytest.raises(CalibrationError, match="not held") as info:
        calibrate(samples, labels)
    assert info.value.postures == ("D",)


def test_flat_data_ask_for_every_posture_again(asl):
    flat = {name: asl["A"] for name in ["A", "B", "C", "D", "E", "F"]}
    samples, labels = record(flat, tremor=0.0)
    with pytest.raises(CalibrationError, match="flat or rank-deficient") as info:
        calibrate(samples, labels)
    assert info.value.postures == ("B", "C", "D", "E", "F")  # all repeat A


def test_rank_deficient_data_name_the_repeated_postures(asl):
    postures = {"A": asl["A"], "B": asl["B"], "C": asl["C"], "A again": asl["A"], "B again": asl["B"]}
    samples, labels = record(postures, tremor=1e-4)
    with pytest.raises(CalibrationError) as info:
        calibrate(samples, labels)
    assert info.value.postures == ("A again", "B again")


def test_unreachable_targets_name_the_posture_nearest_them():
    # the 3rd component (the cursor's y axis) varies only through one joint's small range,
    # while x spans widely: y cannot reach the targets 2 units above and below the centre
    rng = np.random.default_rng(0)
    base = np.zeros(20)
    postures = {}
    for i, name in enumerate(["P1", "P2", "P3", "P4", "P5", "P6", "P7"]):
        q = base.copy()
        q[0] = [0.0, 1.2, -1.2, 0.6, -0.6, 0.3, -0.3][i]  # PC1
        q[1] = [0.5, -0.5, 0.0, 0.3, -0.3, 0.0, 0.1][i] * 1.5  # PC2: x
        q[2] = [0.0, 0.0, 0.2, -0.2, 0.0, 0.05, 0.0][i]  # PC3: y
        q[3] = [0.0, 0.1, 0.0, 0.0, -0.1, 0.0, 0.05][i]
        postures[name] = q + 0.001 * rng.standard_normal(20)
    samples, labels = record(postures, tremor=0.002)
    with pytest.raises(CalibrationError, match="outside the range") as info:
        calibrate(samples, labels)
    assert len(info.value.postures) >= 1
    assert set(info.value.postures) <= set(postures)


def test_too_few_postures():
    samples, labels = record({"A": np.zeros(20), "B": np.ones(20)})
    with pytest.raises(CalibrationError, match="at least 5"):
        calibrate(samples, labels)


def test_reaches_agrees_with_a_linear_program():
    # the independent answer: scipy's HiGHS on the feasibility problem C q = point, lo <= q <= hi
    from scipy.optimize import linprog

    rng = np.random.default_rng(5)
    cases = 0
    for trial in range(300):
        n = int(rng.integers(1, 8))
        C = rng.standard_normal((2, n))
        if trial % 5 == 0:  # every generator parallel: the image is a segment
            C = np.outer(rng.standard_normal(2), rng.standard_normal(n))
        if trial % 7 == 0:
            C[:, 0] = 0.0  # a joint that does not move the cursor
        lo = rng.uniform(-1, 0, n)
        hi = lo + rng.uniform(0, 1, n) * (rng.random(n) > 0.1)  # some joints never moved
        point = C @ rng.uniform(lo - 0.3, hi + 0.3)
        if trial % 3 == 0:
            point = point + rng.normal(0, 0.05, 2)  # off a flattened image, mostly
        lp = linprog(np.zeros(n), A_eq=C, b_eq=point, bounds=list(zip(lo, hi)), method="highs")
        assert reaches(C, lo, hi, point) == (lp.status == 0), (trial, C, lo, hi, point)
        cases += lp.status == 0
    assert 50 < cases < 250  # both answers were exercised


def test_reaches_on_hand_computed_boxes():
    C = np.array([[1.0, 0.0], [0.0, 2.0]])  # the box [0, 1] x [0, 1] maps to [0, 1] x [0, 2]
    assert reaches(C, [0, 0], [1, 1], [1.0, 2.0]) and reaches(C, [0, 0], [1, 1], [0.5, 0.1])
    assert not reaches(C, [0, 0], [1, 1], [1.01, 1.0]) and not reaches(C, [0, 0], [1, 1], [0.5, -0.01])
    line = np.array([[1.0, 1.0], [1.0, 1.0]])  # both joints move the cursor along x = y only
    assert reaches(line, [0, 0], [1, 1], [2.0, 2.0]) and not reaches(line, [0, 0], [1, 1], [2.1, 2.1])
    assert not reaches(line, [0, 0], [1, 1], [1.0, 1.1])
    assert reaches(np.zeros((2, 3)), [0] * 3, [1] * 3, [0, 0]) and not reaches(np.zeros((2, 3)), [0] * 3, [1] * 3, [0, 0.1])
