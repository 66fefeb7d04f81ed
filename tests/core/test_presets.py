"""Model presets: the published fits copied correctly, and errors that name the key."""
import re
from pathlib import Path

import numpy as np
import pytest

from core.calibration import calibrate
from core.errors import ConfigError
from core.model import fme, misaligned_w_hat
from core.presets import parse_preset
from hardware.simulated import SimulatedParticipant
from sessions.resources import load_postures, load_preset, preset_names

SHARED_README = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "README.md"


def test_every_published_fit_matches_the_data_readme():
    if not SHARED_README.exists():
        pytest.skip("shared/data/README.md not found beside the checkout")
    rows = re.findall(r"^(s0\d)((?:\s+[\d.]+){6})\s*$", SHARED_README.read_text(), re.M)
    assert len(rows) == 6
    for name, values in rows:
        p = load_preset(f"kamboj2024-{name}").params
        expected = [float(v) for v in values.split()]
        assert [p.gamma, p.eta, p.mu, p.k_P, p.sigma_u, p.sigma_q] == expected
        assert (p.a, p.dt) == (10.0, 0.01)


def test_presets_record_provenance_and_their_initial_estimate():
    assert set(preset_names()) >= {"default", "near-zero", *(f"kamboj2024-s0{i}" for i in range(1, 7))}
    authors = 1e-4 * np.array([[0, 0, 1, 0], [0, 0, 0, 1]])
    for name in preset_names():
        preset = load_preset(name)
        assert len(preset.provenance) > 40
        if name != "default":  # the published fits and the old default start as the authors' code
            np.testing.assert_array_equal(preset.w_hat0(None), authors)
    default = load_preset("default")
    assert "s01" in default.provenance and default.initial.w_hat is None
    assert 0.9 <= default.initial.scale <= 1.5 and 0 < abs(default.initial.rotation_deg) <= 180


@pytest.mark.parametrize("theta,scale", [(60, 1.0), (90, 1.0), (-135, 0.7), (30, 1.3), (180, 0.0)])
def test_a_misaligned_start_has_the_fme_of_its_rotation(theta, scale):
    """W_hat(0) = s R(theta) W: the weight error (I - s R) W is a scaled rotation of W, so on
    orthogonal synergies of any norms the FME is |1 - s e^(i theta)| exactly."""
    rng = np.random.default_rng(4)
    phi = np.linalg.qr(rng.standard_normal((20, 4)))[0].T * np.array([[3.9], [2.9], [1.8], [1.3]])
    W = np.array([[0.0, 1, 0, 0], [0, 0, 1, 0]])
    C = W @ phi
    table = {"preset": {"name": "x", "provenance": "test"},
             "params": {"gamma": 0.1, "eta": 1, "mu": 1, "k_P": 1, "sigma_u": 1, "sigma_q": 1},
             "initial": {"rotation_deg": theta, "scale": scale}}
    w_hat0 = parse_preset(table).w_hat0(W)
    t = np.deg2rad(theta)
    np.testing.assert_allclose(w_hat0[:, 1:3], scale * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]),
                               atol=1e-15)
    expected = abs(1 - scale * np.exp(1j * t))
    assert fme(C, w_hat0, phi) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert parse_preset({**table, "initial": parse_preset(table).initial.as_table()}).initial == parse_preset(table).initial


def test_the_simulated_participant_starts_from_the_presets_rotation_of_its_own_mapping():
    preset = load_preset("default")
    participant = SimulatedParticipant(preset, load_postures(), seed=1)
    samples, labels = [], []
    rng = np.random.default_rng(2)
    for name, q in load_postures().items():
        samples.append(q + 0.012 * rng.standard_normal((60, len(q))))
        labels += [name] * 60
    mapping = calibrate(np.vstack(samples), labels)
    participant.set_mapping(mapping)
    w_hat, f = participant.truth()
    np.testing.assert_allclose(w_hat, preset.initial.scale * misaligned_w_hat(mapping.W, preset.initial.rotation_deg))
    t = np.deg2rad(preset.initial.rotation_deg)
    assert f == pytest.approx(abs(1 - preset.initial.scale * np.exp(1j * t)), rel=1e-6)


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(ConfigError, match="unknown model preset 'nobody'.*default"):
        load_preset("nobody")


def test_bad_preset_values_name_the_key():
    good = {"preset": {"name": "x", "provenance": "test"},
            "params": {"gamma": 0.1, "eta": 1, "mu": 1, "k_P": 1, "sigma_u": 1, "sigma_q": 1},
            "initial": {"w_hat": [[0, 0, 1e-4, 0], [0, 0, 0, 1e-4]]}}
    assert parse_preset(good).params.gamma == 0.1
    for mutate, key in [(lambda d: d["params"].pop("eta"), "params.eta"),
                        (lambda d: d["params"].update(mu="big"), "params.mu"),
                        (lambda d: d["params"].update(gamma=-1.0), "gamma"),
                        (lambda d: d["params"].update(kP=1.0), "params.kP"),
                        (lambda d: d["initial"].update(w_hat=[[0, 0]]), "initial.w_hat"),
                        (lambda d: d["initial"].update(w_hat=[["a", 0, 0, 0], [0, 0, 0, 0]]), "initial.w_hat"),
                        (lambda d: d["initial"].update(rotation_deg=30), "not both"),
                        (lambda d: d.update(initial={"rotation_deg": 200}), "initial.rotation_deg"),
                        (lambda d: d.update(initial={"rotation_deg": "90"}), "initial.rotation_deg"),
                        (lambda d: d.update(initial={"rotation_deg": 90, "scale": -1}), "initial.scale"),
                        (lambda d: d.update(initial={"scale": 1}), "initial.rotation_deg"),
                        (lambda d: d.update(initial={"rotation": 90}), "initial.rotation")]:
        bad = {k: dict(v) for k, v in good.items()}
        mutate(bad)
        with pytest.raises(ConfigError, match=re.escape(key)):
            parse_preset(bad, "my.toml")


def test_posture_library_has_distinct_20_joint_shapes():
    lib = load_postures()
    assert len(lib) == 16 and all(q.shape == (20,) for q in lib.values())
    means = np.array(list(lib.values()))
    dist = np.sqrt(((means[:, None] - means[None]) ** 2).mean(-1))
    assert dist[~np.eye(len(lib), dtype=bool)].min() > 0.05
