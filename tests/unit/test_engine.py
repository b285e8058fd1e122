"""Where study cases run: this process or a LocalCluster (chosen per batch), an existing scheduler, serially."""
import json
import logging

import pytest

from cosim.errors import ConfigurationError, Interrupted
from cosim.studies import engine
from cosim.studies.sweeps import Case, _run as critical_speed_case


def _square_or_fail(x):
    if x < 0:
        raise ValueError(f"negative input {x}")
    return x * x


def _dear_square(x):
    """Declared expensive (so the engine picks a cluster), actually instant."""
    return _square_or_fail(x)


_dear_square.cost_s = 5.0


def _cheap_square(x):
    return _square_or_fail(x)


_cheap_square.cost_s = 0.001


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster started outside the engine: stands for an existing scheduler."""
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as c:
        yield c


@pytest.fixture
def no_new_cluster(monkeypatch):
    def refuse(workers):
        raise AssertionError("the engine started a LocalCluster for a batch it should run here")
    monkeypatch.setattr(engine, "_start_local", refuse)


def test_failing_case_keeps_the_others_and_names_itself():
    rep = engine.run_cases(_square_or_fail, [1, -2, 3], labels=["a", "b", "c"], scheduler="serial")
    assert rep.values == [1, None, 9]
    assert rep.failures == [{"case": 1, "label": "b", "error": rep.outcomes[1].error, "worker": "this process"}]
    assert "ValueError: negative input -2" in rep.outcomes[1].error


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


def test_choice_weighs_start_up_against_the_work():
    """Seed 000's numbers: a sweep of 20 searches of 12 ms stays here, its 240 go to a cluster, and
    so do 24 co-simulations of 2.5 s; a running cluster costs no start-up; one worker never starts one."""
    assert not engine.choose(20, 0.012, 2).parallel
    assert engine.choose(240, 0.012, 2).parallel and engine.choose(24, 2.5, 2).parallel
    assert not engine.choose(30, 0.012, 2).parallel and engine.choose(30, 0.012, 2, running=True).parallel
    assert not engine.choose(1000, 10.0, 1).parallel
    c = engine.choose(20, 0.012, 2)
    assert "20 cases x 12 ms estimated = 240 ms here" in c.reason and "2-worker cluster" in c.reason
    # cheap cases travel in groups of about TASK_WORK_S, at least 4 tasks per worker
    assert engine.chunk_size(240, 0.012, 2) == 9 and engine.chunk_size(40, 0.001, 2) == 5
    assert engine.chunk_size(24, 2.5, 2) == 1 and engine.chunk_size(5, None, 2) == 1


def test_cheap_batch_runs_here_without_a_cluster(no_new_cluster):
    rep = engine.run_cases(critical_speed_case, [Case("power-bogie", {"K_my": 2e5})] * 3, workers=2)
    assert rep.where.startswith("serial, in this process (auto: 3 cases x 15 ms estimated")
    assert {o.worker for o in rep.outcomes} == {"this process"} and not rep.failures
    # workers=1: never a cluster, whatever the cost
    rep = engine.run_cases(_dear_square, [1, 2], workers=1)
    assert rep.values == [1, 4] and rep.where.startswith("serial, in this process (one worker")


def test_without_an_estimate_the_first_case_is_measured_here(no_new_cluster):
    rep = engine.run_cases(_square_or_fail, [3, -1, 2], workers=2)
    assert rep.values == [9, None, 4] and rep.failures[0]["case"] == 1
    assert "measured (first case)" in rep.where and rep.outcomes[0].worker == "this process"


def test_one_cluster_serves_a_session(monkeypatch):
    """Started by the first batch worth it, reused by the next ones, closed at the end."""
    started = []
    real = engine._start_local
    monkeypatch.setattr(engine, "_start_local", lambda n: started.append(n) or real(n))
    with engine.session(workers=2):
        cheap = engine.run_cases(_cheap_square, [5])
        a = engine.run_cases(_dear_square, [1, 2, 3, 4])
        b = engine.run_cases(_dear_square, [4, -5])
        client = engine._OPEN[0].client
    assert cheap.where.startswith("serial") and cheap.values == [25]
    assert a.values == [1, 4, 9, 16] and b.values == [16, None] and "negative input -5" in b.failures[0]["error"]
    assert a.where.startswith("LocalCluster with 2 worker processes (auto:") and "the running" in b.where
    assert b.failures[0]["worker"].startswith("tcp://127.0.0.1:")          # which worker ran it
    assert started == [2] and client.status == "closed" and not engine._OPEN
    with engine.session("serial"):
        assert engine.run_cases(_dear_square, [5]).where.startswith("serial, in this process (--scheduler serial)")


def test_results_do_not_depend_on_where_the_cases_ran(cluster):
    """Serial, a LocalCluster (--scheduler local) and an existing scheduler give identical values:
    critical-speed searches of both vehicles and cheap cases grouped several per task."""
    searches = [Case("power-bogie", {"K_my": k}) for k in (1e4, 5e4, 2e5, 5e5)] + [Case("metro", {"K_sy": 5e5})]
    squares = list(range(-3, 37))               # 40 cheap cases: 8 tasks of 5, failures inside groups
    runs = {}
    for where in ("serial", "local", cluster.scheduler_address):
        calls = []
        with engine.session(where, workers=2):
            runs[where] = [engine.run_cases(fn, cases, progress=calls.append)
                           for fn, cases in ((critical_speed_case, searches), (_cheap_square, squares))]
        assert len(calls) == len(searches) + len(squares)
    serial = runs["serial"]
    assert not serial[0].failures and len({v["critical_speed_kmh"] for v in serial[0].values}) == 5   # they differ
    for where, reps in runs.items():
        assert reps[0].values == serial[0].values, where
        assert reps[1].values == [x * x if x >= 0 else None for x in squares]
        assert [f["case"] for f in reps[1].failures] == [0, 1, 2], where
    assert runs["local"][0].where == "LocalCluster with 2 worker processes (--scheduler local)"
    assert runs[cluster.scheduler_address][0].where.startswith(f"Dask scheduler {cluster.scheduler_address} with 2 workers")
    assert len(cluster.scheduler.workers) == 2          # the existing cluster outlives the study


def _square_until_interrupted(x):
    if x == 3:
        raise Interrupted(signal_name="SIGTERM")
    return x * x


def test_an_interrupt_carries_the_cases_finished_in_the_session():
    """A signal in the second batch of a session: both batches' finished cases travel with it
    (values, labels, batch numbers), nothing is swallowed, and the session is closed."""
    with pytest.raises(Interrupted) as info:
        with engine.session("serial"):
            engine.run_cases(_square_or_fail, [5, -1], labels=["p", "q"])
            engine.run_cases(_square_until_interrupted, [1, 2, 3, 4], labels=["a", "b", "c", "d"])
    finished = info.value.finished
    assert [(r["batch"], r["label"], r["value"]) for r in finished] == [(1, "p", 25), (1, "q", None), (2, "a", 1), (2, "b", 4)]
    assert "ValueError" in finished[1]["error"] and engine._OPEN == []


def test_the_command_line_keeps_a_study_s_finished_cases(tmp_path, monkeypatch, capsys):
    """`rail-cosim stability-map` stopped by a signal after two of four cases: exit 130, one line on
    stderr naming the file, and the two critical speeds on disk, equal to an uninterrupted run's."""
    from cosim import cli
    from cosim.studies import sweeps
    real, seen = sweeps._run, []

    def stop_at_third(case):
        seen.append(case)
        if len(seen) == 3:
            raise Interrupted(signal_name="SIGINT")
        return real(case)

    monkeypatch.setattr(sweeps, "_run", stop_at_third)
    out = tmp_path / "map"
    rc = cli.main(["stability-map", "--vehicle", "metro", "--x", "K_sy=4e5:6e5:2", "--y", "C_sy=4e4:6e4:2",
                   "--scheduler", "serial", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130 and len(err) == 1 and f"2 finished cases in {out / 'cases_partial.json'}" in err[0], err
    kept = json.loads((out / "cases_partial.json").read_text())
    assert kept["status"] == "interrupted" and kept["command"] == "stability-map" and kept["finished_cases"] == 2
    assert [c["label"] for c in kept["cases"]] == [c.label() for c in seen[:2]]
    assert [c["value"]["critical_speed_kmh"] for c in kept["cases"]] == \
        [real(c)["critical_speed_kmh"] for c in seen[:2]]


def test_cluster_workers_run_one_blas_thread():
    """Forked workers inherit the parent's BLAS pool (one thread per core here) whatever
    Dask's environment variables say; the engine's worker plugin sets one thread."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=2, user_api="blas"):      # the parent as a plain `python` starts
        assert _blas_threads(None) == 2                        # (this machine has 2 cores or more)
        with engine.session("local", 2):
            counts = engine.run_cases(_blas_threads, [0, 1]).values
    assert counts == [1, 1]


def _blas_threads(_):
    from threadpoolctl import threadpool_info
    return max(d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas")
