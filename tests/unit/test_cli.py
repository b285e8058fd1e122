"""Command line: JSON keys scripts rely on, plots written, bad input refused before work."""
import json

import pytest

from cosim import cli


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_stability_json_keys_and_plot(capsys, tmp_path):
    png = tmp_path / "rl.png"
    rc, out, _ = run(capsys, "stability", "--vehicle", "power-bogie", "--json", "--plot", str(png))
    assert rc == 0
    rep = json.loads(out)
    for key in ("critical_speed_kmh", "hunting_frequency_hz", "hunting_wavelength_m", "critical_mode",
                "n_states", "parameters"):
        assert key in rep
    assert rep["n_states"] == 36
    assert rep["parameters"]["K_my"] == 1e5 and len(rep["parameters"]) > 60
    assert rep["hunting_wavelength_m"] == pytest.approx(rep["critical_speed_kmh"] / 3.6 / rep["hunting_frequency_hz"])
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_set_changes_the_result_and_is_echoed(capsys):
    rc, out, _ = run(capsys, "stability", "--vehicle", "power-bogie", "--json", "--set", "K_p=3e5")
    rep = json.loads(out)
    assert rep["parameters"]["K_p"] == 3e5
    _, out0, _ = run(capsys, "stability", "--vehicle", "power-bogie", "--json")
    assert rep["critical_speed_kmh"] != pytest.approx(json.loads(out0)["critical_speed_kmh"], rel=1e-3)


def test_sweep_json_keys_and_order(capsys):
    rc, out, _ = run(capsys, "sweep", "--vehicle", "power-bogie", "--param", "K_p",
                     "--values", "1e5,3e5,1e7", "--json", "--workers", "2")
    res = json.loads(out)
    assert rc == 0 and res["param"] == "K_p" and res["values"] == [1e5, 3e5, 1e7]
    assert len(res["critical_speed_kmh"]) == 3
    assert res["where"].startswith("serial, in this process (auto: 3 cases x ")    # no cluster for 3 searches
    # each entry equals a separate stability run with that value
    _, out1, _ = run(capsys, "stability", "--vehicle", "power-bogie", "--json", "--set", "K_p=3e5")
    assert res["critical_speed_kmh"][1] == pytest.approx(json.loads(out1)["critical_speed_kmh"], abs=1e-9)


@pytest.mark.parametrize("argv,needle", [
    (["stability", "--vehicle", "metro", "--set", "K_sy=-5"], "'K_sy'"),
    (["stability", "--vehicle", "metro", "--set", "Ksy=5"], "unknown parameter 'Ksy'"),
    (["stability", "--vehicle", "metro", "--set", "K_sy"], "NAME=VALUE"),
    (["sweep", "--vehicle", "power-bogie", "--param", "K_my", "--values", "1e4,-1"], "'K_my' = -1.0"),
    (["sweep", "--vehicle", "power-bogie", "--param", "K_xx", "--values", "1e4"], "unknown parameter 'K_xx'"),
    (["sweep", "--vehicle", "power-bogie", "--param", "K_my", "--values", "1e4,abc"], "comma-separated"),
    (["stability", "--vehicle", "metro", "--params", "/nonexistent.toml"], "/nonexistent.toml"),
])
def test_bad_input_is_a_clear_error(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and needle in err and out == ""


def test_summary_writes_json_and_root_locus(capsys, tmp_path):
    rc, out, _ = run(capsys, "summary", "--out", str(tmp_path))
    assert rc == 0
    data = json.loads((tmp_path / "summary.json").read_text())
    assert set(data) == {"metro", "power-bogie"}
    for vehicle in data:
        assert (tmp_path / f"root_locus_{vehicle}.png").stat().st_size > 10_000
        assert data[vehicle]["unstable_ranges_kmh"][0][0] == pytest.approx(data[vehicle]["critical_speed_kmh"], abs=0.2)


def test_a_sweep_does_not_load_the_fmi_stack():
    """`rail-cosim sweep` is eigenvalue work: its interpreter must not pay for importing FMPy and
    the master (bench/bench_stability.py: the command within 2 x the work + interpreter start)."""
    import subprocess
    import sys
    code = ("import sys, io, contextlib; from cosim import cli\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    rc = cli.main(['sweep', '--vehicle', 'power-bogie', '--param', 'K_my', '--values', '1e5', '--json'])\n"
            "print(rc, sorted(m for m in sys.modules if m.split('.')[0] in ('fmpy', 'dask', 'matplotlib') or m.startswith('cosim.master')))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "0 []", (p.stdout, p.stderr)


@pytest.mark.parametrize("env_threads, expected", [(None, 1), ("2", 2)])
def test_the_command_line_runs_one_blas_thread_unless_asked(env_threads, expected):
    """Small matrices: the entry point limits BLAS to one thread (forked Dask workers inherit
    it; with two, the DOE's cases took 10-20 % more CPU in a worker), unless the environment
    sets a thread count, which it leaves alone."""
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k not in cli.BLAS_THREAD_VARIABLES}
    if env_threads:
        env["OPENBLAS_NUM_THREADS"] = env_threads
    code = ("import numpy, cosim.cli as c; c._one_blas_thread(); from threadpoolctl import threadpool_info; "
            "print(max(d['num_threads'] for d in threadpool_info() if d['user_api'] == 'blas'))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    assert int(p.stdout.strip()) == min(expected, os.cpu_count() or 1)
