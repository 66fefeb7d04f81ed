"""``fit`` end to end: presets written, read back and averaged; errors are one line."""
import tomllib

import numpy as np
import pytest

from console.cli import main
from sessions.analysis.data import load_session
from sessions.resources import load_preset
from tests.analysis.conftest import model_participant, write_participant

pytest.importorskip("pymoo", reason="the fit extra (pymoo) is not installed")

TINY = ["--runs", "1", "--generations", "3,3", "--population", "8,6", "--verify", "2", "--threads", "--quiet"]
S01 = [0.06638312, 3.17414901, 2.45812435, 1.30978218, 0.87637697, 0.13695541]
S02 = [0.00302845, 3.14480612, 3.30565657, 1.59646841, 1.01647669, 0.54508928]
NAMES = ("gamma", "eta", "mu", "k_P", "sigma_u", "sigma_q")


def test_a_session_file_round_trips_for_the_fit(tmp_path, synthetic_participant):
    path = write_participant(tmp_path / "p.h5", synthetic_participant)
    back = load_session(path)
    assert len(back.trials) == len(synthetic_participant.trials)
    for a, b in zip(back.trials, synthetic_participant.trials):
        np.testing.assert_allclose(a.x, b.x)
        np.testing.assert_allclose(a.t, b.t - b.t[0], atol=1e-12)
        assert (a.start, a.target, a.block) == (b.start, b.target, b.block)


def test_fit_writes_a_preset_that_loads_with_its_provenance(tmp_path, synthetic_participant, capsys):
    path = write_participant(tmp_path / "p.h5", synthetic_participant)
    out = tmp_path / "model.toml"
    assert main(["fit", str(path), "--out", str(out), "--compare", "kamboj2024-s01", *TINY]) == 0
    preset = load_preset(str(out))
    assert preset.name == "fit-synthetic" and "p.h5" in preset.provenance and "NSGA-II" in preset.provenance
    doc = tomllib.loads(out.read_text())
    lo = {"gamma": 0.0, "eta": 0.05, "mu": 0.05, "k_P": 0.05, "sigma_u": 0.0, "sigma_q": 0.0}
    hi = {"gamma": 0.5, "eta": 10.0, "mu": 10.0, "k_P": 15.0, "sigma_u": 3.0, "sigma_q": 1.0}
    for k in NAMES:
        assert lo[k] <= doc["params"][k] <= hi[k]
    assert set(doc["fit"]["objectives"]) == {"f_RE", "f_SoT", "f_TE"} and len(doc["fit"]["verify_seeds"]) == 2
    printed = capsys.readouterr().out
    assert "kamboj2024-s01 on the same seeds" in printed and f"f_RE {doc['fit']['objectives']['f_RE']:.4f}" in printed
    np.testing.assert_allclose(preset.w_hat0(None), [[0, 0, 1e-4, 0], [0, 0, 0, 1e-4]])


def test_several_files_give_their_fits_and_the_mean_model(tmp_path):
    a = write_participant(tmp_path / "a.h5", model_participant(6, seed=1), name="A")
    b = write_participant(tmp_path / "b.h5", model_participant(6, seed=2), name="B")
    out = tmp_path / "mean.toml"
    assert main(["fit", str(a), str(b), "--out", str(out), *TINY]) == 0
    pa, pb, pm = (load_preset(str(tmp_path / f)) for f in ("mean-A.toml", "mean-B.toml", "mean.toml"))
    for k in NAMES:
        assert getattr(pm.params, k) == pytest.approx((getattr(pa.params, k) + getattr(pb.params, k)) / 2)
    members = tomllib.loads(out.read_text())["fit"]["members"]
    assert [m["name"] for m in members] == ["A", "B"] and len(members[0]["mean_model_objectives"]) == 3


def test_mean_of_published_presets(tmp_path):
    out = tmp_path / "m.toml"
    assert main(["fit", "--mean-of", "kamboj2024-s01", "kamboj2024-s02", "--out", str(out)]) == 0
    m = load_preset(str(out))
    for k, x, y in zip(NAMES, S01, S02):
        assert getattr(m.params, k) == pytest.approx((x + y) / 2)
    assert "kamboj2024-s01, kamboj2024-s02" in m.provenance


def test_fit_repeats_for_a_seed_on_threads_and_on_dask(tmp_path, synthetic_participant):
    pytest.importorskip("distributed", reason="the cluster extra (dask[distributed]) is not installed")
    from sessions.fit.nsga import FitSettings
    from sessions.fit.run import fit_files

    path = write_participant(tmp_path / "p.h5", synthetic_participant)
    s = FitSettings(runs=1, seed=5).scaled(generations=(3, 3), population=(8, 6), resample_every=2, resamples=2)
    quiet = dict(verify=2, progress=False, log=lambda *a: None)
    threads = fit_files([path], tmp_path / "t.toml", s, workers=1, dask=False, **quiet)
    dask2 = fit_files([path], tmp_path / "d.toml", s, workers=2, dask=True, **quiet)
    np.testing.assert_array_equal(threads.fits[0].result.params, dask2.fits[0].result.params)
    np.testing.assert_array_equal(threads.fits[0].verified["all"], dask2.fits[0].verified["all"])
    assert "Dask" in dask2.executor


def test_fit_mistakes_are_one_line(tmp_path, capsys, synthetic_participant):
    path = write_participant(tmp_path / "p.h5", synthetic_participant)
    cases = [(["--out", str(tmp_path / "m.txt")], ".toml"),
             (["--out", str(tmp_path / "m.toml"), "--generations", "0,4"], "--generations"),
             (["--out", str(tmp_path / "m.toml"), "--bounds", "kp=0:1"], "--bounds names 'kp'"),
             (["--out", str(tmp_path / "no" / "m.toml")], "does not exist"),
             (["--out", str(tmp_path / "m.toml"), "--init", "kamboj2024-s01", "--bounds", "gamma=0.1:0.2"],
              "gamma outside the search box"),
             (["--out", str(tmp_path / "kept.toml")], "exists; choose another --out or pass --force")]
    (tmp_path / "kept.toml").write_text("# a preset of the lab's\n")
    for extra, text in cases:
        assert main(["fit", str(path), *extra, "--threads", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and text in err, err
    assert (tmp_path / "kept.toml").read_text() == "# a preset of the lab's\n"  # not overwritten
    assert main(["fit", "--out", str(tmp_path / "m.toml")]) == 2
    assert "needs session files" in capsys.readouterr().err
    assert main(["fit", str(path), "--out", str(tmp_path / "m.toml"), "--select", "compare", "--threads"]) == 2
    assert "--select compare needs --compare PRESET" in capsys.readouterr().err


def test_a_missing_fit_extra_is_one_clear_line(monkeypatch, tmp_path, capsys, synthetic_participant):
    import sys

    path = write_participant(tmp_path / "p.h5", synthetic_participant)
    monkeypatch.setitem(sys.modules, "pymoo", None)
    assert main(["fit", str(path), "--out", str(tmp_path / "m.toml"), "--threads"]) == 2
    assert capsys.readouterr().err.strip() == (
        "curriculum-console: error: fit needs the fit extra: pip install curriculum-console[fit]")
