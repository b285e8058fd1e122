"""Where study cases run: Dask LocalCluster, an existing scheduler, or serially."""
import pytest

from cosim.errors import ConfigurationError
from cosim.studies import engine
from cosim.studies.ride import RideCase, ride_case


def _square_or_fail(x):
    if x < 0:
        raise ValueError(f"negative input {x}")
    return x * x


def test_failing_case_keeps_the_others_and_names_itself():
    rep = engine.run_cases(_square_or_fail, [1, -2, 3], labels=["a", "b", "c"], scheduler="serial")
    assert rep.values == [1, None, 9]
    assert rep.failures == [{"case": 1, "label": "b", "error": rep.outcomes[1].error, "worker": "this process"}]
    assert "ValueError: negative input -2" in rep.outcomes[1].error


def test_local_cluster_gives_the_serial_results_in_case_order():
    """Deterministic cases: the same values however they were scheduled (2-worker LocalCluster)."""
    cases = [RideCase(v, "monolithic", None, 5, seed, stop=5.5, settle_s=0.5)   # >= 4 s after the 10 m fade-in
             for v, seed in ((30.0, 1), (60.0, 2), (90.0, 1))]
    serial = engine.run_cases(ride_case, cases, scheduler="serial")
    calls = []
    dask = engine.run_cases(ride_case, cases, workers=2, progress=calls.append)
    assert not serial.failures and not dask.failures
    assert [v["metrics"] for v in dask.values] == [v["metrics"] for v in serial.values]
    assert serial.values[0]["metrics"] != serial.values[2]["metrics"]       # the cases do differ
    assert len(calls) == 3 and "LocalCluster with 2 worker" in dask.where
    # a failing case on the cluster is reported the same way as in this process
    rep = engine.run_cases(_square_or_fail, [2, -1], workers=2)
    assert rep.values == [4, None] and "negative input -1" in rep.failures[0]["error"]
    assert rep.failures[0]["worker"].startswith("tcp://127.0.0.1:")       # which worker ran it


def test_unreachable_scheduler_is_a_clear_error_before_any_case(monkeypatch):
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1)
    ran = []
    with pytest.raises(ConfigurationError, match=r"--scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler"):
        engine.run_cases(ran.append, [1, 2], scheduler="tcp://127.0.0.1:9")
    assert ran == []


@pytest.mark.parametrize("scheduler, workers, match", [
    ("localhost", None, "--scheduler 'localhost' is invalid"),
    (None, 0, "--workers 0 is invalid"),
    (None, 2.5, "--workers 2.5 is invalid"),
])
def test_malformed_scheduler_or_workers(scheduler, workers, match):
    with pytest.raises(ConfigurationError, match=match):
        engine.run_cases(abs, [1], scheduler=scheduler, workers=workers)


def test_session_reuses_one_cluster_for_several_batches():
    with engine.session(workers=2):
        a = engine.run_cases(_square_or_fail, [1, 2])
        b = engine.run_cases(_square_or_fail, [3])
    assert a.values == [1, 4] and b.values == [9] and a.where == b.where
    with engine.session("serial"):
        assert engine.run_cases(_square_or_fail, [5]).where.startswith("serial")


def test_workers_do_not_inherit_fmu_resource_folders(tmp_path, monkeypatch):
    """An FMU's resources/ (pythonfmu puts it on sys.path) would shadow the installed cosim in
    spawned workers; other folders holding a cosim package (an installed copy) must stay."""
    fmu_res, other = tmp_path / "fmu" / "resources", tmp_path / "site"
    for d in (fmu_res / "cosim", other / "cosim"):
        d.mkdir(parents=True)
        (d / "__init__.py").write_text("")
    (fmu_res / "slavemodule.txt").write_text("slave.py")
    monkeypatch.setattr("sys.path", [str(fmu_res), str(other)] + __import__("sys").path)
    import sys
    with engine._clean_sys_path():
        assert str(fmu_res) not in sys.path and str(other) in sys.path
    assert sys.path[0] == str(fmu_res)          # restored afterwards


def test_existing_scheduler_by_address():
    """--scheduler ADDRESS: cases go to a cluster started elsewhere (here a LocalCluster of its own)."""
    import logging
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster:
        rep = engine.run_cases(_square_or_fail, [3, -1, 4], scheduler=cluster.scheduler_address)
        assert rep.values == [9, None, 16] and rep.failures[0]["case"] == 1
        assert rep.where == f"Dask scheduler {cluster.scheduler_address} with 1 workers"
        assert len(cluster.scheduler.workers) == 1          # the cluster outlives the study
