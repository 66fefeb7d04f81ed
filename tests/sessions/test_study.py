"""Batch studies: the grid, the figures computed from the runs, the files, the command."""
import csv

import numpy as np
import pytest

from console.cli import main
from core.errors import ConfigError
from sessions.study import (RunSpec, build_specs, mean_ci, real_mapping, run_one, run_study,
                            summarize, trials_to_fme_threshold, write_outputs)
from tests.conftest import DATA


def test_trials_to_threshold_is_the_first_trial_below_it():
    fme = np.array([0.9, 0.5, 0.21, 0.19, 0.25, 0.1])
    assert trials_to_fme_threshold(fme, 0.2) == 4.0  # 1-based, the first one below (not the last)
    assert trials_to_fme_threshold(fme, 0.05) != trials_to_fme_threshold(fme, 0.05)  # NaN: never


def test_mean_ci_is_the_t_interval():
    values = np.array([[1.0, 10.0], [2.0, 10.0], [4.0, 13.0]])
    mean, half = mean_ci(values)
    np.testing.assert_allclose(mean, [7 / 3, 11.0])
    sd = np.array([np.std([1, 2, 4], ddof=1), np.std([10, 10, 13], ddof=1)])
    np.testing.assert_allclose(half, 4.302652729911275 * sd / np.sqrt(3))  # t(0.975, 2)


def test_the_grid_expands_horizons_and_taus_for_snmpc_only():
    specs = build_specs(["random", "snmpc"], runs=3, trials=60, horizons=(3, 4), taus=(0.1, 0.2),
                        snmpc_settings={"samples": 8})
    assert len(specs) == 3 + 2 * 2 * 3
    groups = sorted({s.group for s in specs})
    assert groups == ["random", "snmpc P=3 tau=0.1 samples=8", "snmpc P=3 tau=0.2 samples=8",
                      "snmpc P=4 tau=0.1 samples=8", "snmpc P=4 tau=0.2 samples=8"]
    assert {s.seed for s in specs} == {1, 2, 3}
    snmpc = next(s for s in specs if s.curriculum == "snmpc")
    assert snmpc.curriculum_settings() == {"samples": 8, "horizon": 3, "tau": 0.1, "model": "default"}
    assert next(s for s in specs if s.curriculum == "random").curriculum_settings() == {}
    mismatch = build_specs(["snmpc"], 1, 60, model="kamboj2024-s01", planner_model="default")[0]
    assert mismatch.group == "snmpc P=4 planner=default"
    assert mismatch.curriculum_settings()["model"] == "default"
    with pytest.raises(ConfigError, match="--runs"):
        build_specs(["random"], 0, 60)


def test_a_small_study_writes_its_files_and_figures(tmp_path):
    specs = build_specs(["random", "heuristic"], runs=2, trials=8)
    results = run_study(specs, workers=2, progress=False)
    assert [r.status for r in results] == ["completed"] * 4
    paths, rows = write_outputs(results, tmp_path / "study", threshold=0.5)
    with open(paths["runs"]) as fh:
        runs = list(csv.DictReader(fh))
    assert len(runs) == 4 and [r["group"] for r in runs] == ["random"] * 2 + ["heuristic"] * 2
    for r, res in zip(runs, results):
        fme = np.array([float(r[f"fme_{k}"]) for k in range(1, 9)])
        np.testing.assert_allclose(fme, res.fme, rtol=1e-5)
        expected = trials_to_fme_threshold(fme, 0.5)
        got = float(r["trials_to_fme_0.5"]) if r["trials_to_fme_0.5"] not in ("", "nan") else np.nan
        assert got == expected or (np.isnan(got) and np.isnan(expected))
    assert [row["group"] for row in rows] == ["random", "heuristic"]
    random_curve = np.mean([res.fme for res in results[:2]], axis=0)
    assert rows[0]["final_fme_mean"] == pytest.approx(random_curve[-1])
    assert rows[0]["fallbacks"] == 0 and rows[0]["runs"] == 2
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert paths["summary"].read_text().splitlines()[0].startswith("group,runs,reached")


def test_runs_repeat_for_a_seed_whatever_thread_runs_them():
    specs = [RunSpec("snmpc", 3, 5, horizon=2, estimator=False, settings=(("samples", 4),))] * 2
    a, b = run_study(specs, workers=2, progress=False)
    np.testing.assert_array_equal(a.fme, b.fme)
    c = run_one(RunSpec("snmpc", 4, 5, horizon=2, estimator=False, settings=(("samples", 4),)))
    assert not np.array_equal(a.fme, c.fme)


def test_the_real_calibration_runs_a_19_joint_participant():
    if not DATA.exists():
        pytest.skip(f"real data not found at {DATA}")
    m = real_mapping(DATA)
    assert m.phi.shape == (4, 19) and m.C.shape == (2, 19)
    np.testing.assert_allclose(m.W, [[-0.91, -0.20, 0.03, 0.02], [-0.07, 0.93, 0.05, 0.04]], atol=0.01)
    np.testing.assert_allclose(m.cursor(m.q_mean), [2.5, 2.5])
    r = run_one(RunSpec("random", 1, 4, model="kamboj2024-s01", calibration=str(DATA)), m)
    assert r.status == "completed" and len(r.fme) == 4 and 0.5 < r.fme[-1] <= 1.05


def test_a_missing_calibration_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        real_mapping(tmp_path / "nope.mat")


def test_the_study_command(tmp_path, capsys):
    out = tmp_path / "st"
    assert main(["study", "--curricula", "random", "--runs", "1", "--trials", "4", "--out", str(out),
                 "--quiet"]) == 0
    assert (out / "runs.csv").exists() and (out / "fme.png").exists()
    assert "random" in capsys.readouterr().out
    assert main(["study", "--horizons", "4,x", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--horizons must be a comma-separated list" in err[0]
    assert main(["study", "--curricula", "random", "--model", "nobody", "--runs", "1", "--out", str(out)]) == 2
    assert "unknown model preset 'nobody'" in capsys.readouterr().err
