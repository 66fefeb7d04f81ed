"""Model presets: the published fits copied correctly, and errors that name the key."""
import re
from pathlib import Path

import numpy as np
import pytest

from core.errors import ConfigError
from core.presets import parse_preset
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


def test_presets_record_provenance_and_the_authors_initial_estimate():
    assert set(preset_names()) >= {"default", *(f"kamboj2024-s0{i}" for i in range(1, 7))}
    for name in preset_names():
        preset = load_preset(name)
        assert len(preset.provenance) > 40
        np.testing.assert_array_equal(preset.w_hat0, 1e-4 * np.array([[0, 0, 1, 0], [0, 0, 0, 1]]))
    assert "s01" in load_preset("default").provenance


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
                        (lambda d: d["initial"].update(w_hat=[[0, 0]]), "initial.w_hat")]:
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
