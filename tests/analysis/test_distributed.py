"""The Dask / thread execution layer: order, seeds, errors, and a study that gives the same
results on 1 and 2 Dask workers as on threads."""
import numpy as np
import pytest

from console.cli import main
from sessions.distributed import ThreadExecutor, map_tasks, task_seed


def _draw(spec, seed):
    return spec, np.random.default_rng(seed).standard_normal(4)


def _boom(x):
    if x == 3:
        raise ValueError("task 3 failed")
    return x


def test_task_seeds_depend_on_seed_and_index_only():
    assert task_seed(1, 0) == task_seed(1, 0)
    seeds = {task_seed(1, i) for i in range(1000)} | {task_seed(2, i) for i in range(1000)}
    assert len(seeds) == 2000 and all(0 <= s < 2 ** 32 for s in seeds)
    assert task_seed(1, 2, 3) != task_seed(1, 3, 2)
    assert task_seed(1, 5) == int(np.random.SeedSequence([1, 5]).generate_state(1)[0])


def test_threads_return_results_in_spec_order_and_report_each():
    seen = []
    with ThreadExecutor(3) as ex:
        out = ex.map(lambda a, b: a * b, range(20), range(20), on_result=lambda i, r: seen.append((i, r)))
    assert out == [i * i for i in range(20)]
    assert sorted(seen) == [(i, i * i) for i in range(20)]


def test_map_tasks_gives_the_same_draws_on_threads_and_on_dask_whatever_the_workers():
    pytest.importorskip("distributed", reason="the cluster extra (dask[distributed]) is not installed")
    from sessions.distributed import DaskExecutor

    specs = list(range(12))
    ref = map_tasks(_draw, specs, seed=9, dask=False, workers=1, progress=False)
    seeds = [task_seed(9, i) for i in range(12)]
    for n in (1, 2):
        with DaskExecutor(workers=n, processes=False) as ex:
            got = ex.map(_draw, specs, seeds)
            assert ex.workers == n
        assert [g[0] for g in got] == specs
        for (_, a), (_, b) in zip(ref, got):
            np.testing.assert_array_equal(a, b)
    with DaskExecutor(workers=2, processes=False) as ex, pytest.raises(ValueError, match="task 3 failed"):
        ex.map(_boom, range(6))


def test_a_study_is_identical_on_one_and_two_dask_workers():
    distributed = pytest.importorskip("distributed", reason="the cluster extra (dask[distributed]) is not installed")
    from sessions.study import build_specs, run_study

    specs = build_specs(["random", "heuristic"], runs=2, trials=5)
    threads = run_study(specs, workers=2, progress=False)
    for n in (1, 2):
        # an existing cluster given by its address, as --scheduler does
        with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=False,
                                      dashboard_address=":0") as cluster:
            got = run_study(specs, progress=False, scheduler=cluster.scheduler_address)
        assert [r.spec for r in got] == specs
        for a, b in zip(threads, got):
            np.testing.assert_array_equal(a.fme, b.fme)
            assert a.status == b.status == "completed"


def test_dask_options_without_the_cluster_extra_are_one_line(monkeypatch, tmp_path, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)
    assert main(["study", "--curricula", "random", "--runs", "1", "--trials", "2", "--dask",
                 "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (
        "curriculum-console: error: study on Dask needs the cluster extra: pip install curriculum-console[cluster]")


def test_an_unreachable_scheduler_is_one_clear_error():
    pytest.importorskip("distributed", reason="the cluster extra (dask[distributed]) is not installed")
    from sessions.distributed import DaskExecutor, DistributedError

    with pytest.raises(DistributedError, match="cannot connect to the scheduler at tcp://127.0.0.1:1"):
        DaskExecutor(scheduler="tcp://127.0.0.1:1", timeout="1s")
