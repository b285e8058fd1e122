"""Study commands: JSON keys, bad input refused before any case, failed cases reported."""
import json

import pytest

from cosim import cli
from cosim.studies import ride


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_ride_monolithic_json_keys(capsys, tmp_path):
    rc, out, _ = run(capsys, "ride", "--engine", "monolithic", "--speeds", "15,90", "--stop", "6.5",
                     "--scheduler", "serial", "--out", str(tmp_path), "--json")
    assert rc == 0
    res = json.loads(out)
    assert [r["speed_kmh"] for r in res["speeds"]] == [15.0, 90.0]
    for k in ("std_acc_lateral", "std_stroke_lateral", "sperling_lateral", "sperling_vertical",
              "en12299_wd_lateral", "en12299_wb_vertical"):
        assert all(r[k] > 0 for r in res["speeds"]), k
    assert (tmp_path / "ride_time_histories.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, match", [
    (["ride", "--engine", "monolithic", "--track-class", "9"], "--track-class 9 is invalid; allowed: 1..6"),
    (["ride", "--engine", "monolithic", "--speeds", "15,fast"], "speeds"),
    (["ride", "--engine", "monolithic", "--stop", "3"], "--stop 3.0 s is too short"),
    (["ride", "--engine", "cosim", "--system", "nowhere/MetroVehicle.ssp"], "does not exist"),
    (["doe", "--engine", "monolithic", "--factors", "C_sy,K_nope"], "K_nope"),
    (["doe", "--engine", "monolithic", "--factors", "C_sy", "--levels", "C_sy=1e4:-5"], "C_sy"),
    (["doe", "--engine", "monolithic", "--scheduler", "bogus"], "--scheduler 'bogus' is invalid"),
    (["stability-map", "--vehicle", "metro", "--x", "K_sy=1e5:1e6:3", "--y", "K_sy=1e5:1e6:3"], "two different"),
    (["sweep", "--vehicle", "metro", "--param", "K_sy", "--values", "1e5", "--workers", "0"], "--workers 0"),
    (["track-psd", "--track-class", "0"], "--track-class 0 is invalid"),
])
def test_bad_input_is_refused_before_any_case(capsys, argv, match, monkeypatch):
    from cosim.studies import engine
    monkeypatch.setattr(engine, "_connect", lambda *a: pytest.fail("a cluster was started"))
    rc, _, err = run(capsys, *argv)
    assert rc == 2 and match in err, err


def test_unreachable_scheduler(capsys, monkeypatch):
    from cosim.studies import engine
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1)
    rc, _, err = run(capsys, "ride", "--engine", "monolithic", "--scheduler", "tcp://127.0.0.1:9")
    assert rc == 2 and "cannot reach the Dask scheduler" in err


def test_a_failing_case_keeps_the_others(capsys, monkeypatch, tmp_path):
    real = ride.ride_case

    def flaky(case):
        if case.speed_kmh == 50.0:
            raise RuntimeError("FMU 'bogie1' failed at t = 1.234 s in fmi2DoStep")
        return real(case)

    monkeypatch.setattr(ride, "ride_case", flaky)
    rc, out, err = run(capsys, "ride", "--engine", "monolithic", "--speeds", "15,50,90", "--stop", "6.5",
                       "--scheduler", "serial", "--out", str(tmp_path), "--json")
    res = json.loads(out)
    assert rc == 1 and "case 1 (monolithic 50 km/h) failed on this process" in err and "fmi2DoStep" in err
    assert "error" in res["speeds"][1] and res["speeds"][0]["std_acc_lateral"] > 0 and res["speeds"][2]["std_acc_lateral"] > 0
    assert json.loads((tmp_path / "ride.json").read_text())["failures"][0]["case"] == 1


def test_ride_flags_speeds_where_the_vehicle_is_linearly_unstable():
    """The flag agrees with the unstable speed ranges of the eigenvalue analysis (second path)."""
    from cosim import params
    from cosim.reference import build_model
    from cosim.reference.stability import unstable_ranges
    ranges = unstable_ranges(build_model(params.load("metro")), [10.0, 40.0, 80.0, 150.0])
    for v in (15.0, 50.0, 90.0):
        inside = any(a <= v <= b for a, b in ranges)
        flag = ride.linear_stability(ride.RideCase(v, "monolithic", None))
        assert flag["linearly_stable"] is (not inside), (v, ranges)
        assert (flag["max_growth_rate_1_per_s"] < 0) is flag["linearly_stable"]
