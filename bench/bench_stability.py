"""Side-by-side timings of the linear stability analysis (run: python bench/bench_stability.py).

Prints, measured on this machine (medians of ``--repeat`` interleaved runs, with the load
average beside them: the machine may be shared):

1. time of one critical-speed search / time of one eigenvalue computation of the same
   system, per vehicle (target: at most 40);
2. wall time of the full seed 000 sweep (12 parameters x 20 values, one batch) where the
   engine chooses (``workers=2``), next to the same batch forced serial and forced onto a
   2-worker LocalCluster (start-up included); target: at most 3 s;
3. wall time of ``rail-cosim sweep`` of 20 values (a new interpreter), next to the eigenvalue
   work alone (the same 20 searches in this process) and a bare interpreter start; target:
   at most 2 x (work + interpreter start).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from cosim import params
from cosim.reference import build_model
from cosim.reference.stability import critical_speed, eigenvalues
from cosim.studies.seed000 import run_sweeps
from cosim.studies.sweeps import SEARCH_KMH

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchutil import cpu, cpu_share, load  # noqa: E402

#: the libraries any eigenvalue code here starts with (eigen-solver, root finder)
LIBS = "import numpy, scipy.linalg, scipy.optimize"
CLI_SWEEP = ["sweep", "--vehicle", "power-bogie", "--param", "K_my", "--json", "--workers", "2",
             "--values", ",".join(f"{v:.6g}" for v in np.geomspace(1e4, 5e5, 20))]


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def _wall(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def ratio(vehicle: str, repeat: int = 5) -> None:
    model = build_model(params.load(vehicle))
    lo, hi = SEARCH_KMH[vehicle]
    cs = critical_speed(model, lo, hi)
    v = (cs.speed_kmh or hi) / 3.6
    t_eig = _best(lambda: eigenvalues(model, v), 5 * repeat)
    t_cs = _best(lambda: critical_speed(model, lo, hi), repeat)
    print(f"{vehicle:12s} eig {1e3 * t_eig:7.2f} ms   critical-speed search {1e3 * t_cs:8.1f} ms "
          f"({cs.evaluations} eigen-solves)   ratio {t_cs / t_eig:5.1f}  (target <= 40)")


def sweep_wall(n_values: int, repeat: int) -> None:
    runs = {"auto": [], "serial": [], "local": []}
    cpus = {k: [] for k in runs}
    where = ""
    for _ in range(repeat):     # interleaved: a change of load hits every variant alike
        for name in runs:
            t0, (c0, k0) = time.perf_counter(), cpu()
            res = run_sweeps(n_values, workers=2, scheduler=None if name == "auto" else name)
            runs[name].append(time.perf_counter() - t0)
            c1, k1 = cpu()
            cpus[name].append(c1 - c0 + k1 - k0)
            where = res["K_my"]["where"] if name == "auto" else where
    med = {k: statistics.median(v) for k, v in runs.items()}
    cm = {k: statistics.median(v) for k, v in cpus.items()}
    print(f"seed 000 sweep, 12 x {n_values} = {12 * n_values} critical speeds (median of {repeat}; {load()}; "
          f"one busy process gets {cpu_share():.2f} CPU s/s):")
    print(f"  wall: engine's choice {med['auto']:5.2f} s (target <= 3 s) | serial {med['serial']:5.2f} s | "
          f"2-worker LocalCluster incl. start-up {med['local']:5.2f} s")
    print(f"  CPU in all processes: engine's choice {cm['auto']:5.2f} s | serial {cm['serial']:5.2f} s | "
          f"LocalCluster {cm['local']:5.2f} s (on 2 free cores about {cm['local'] / 2:5.2f} s wall)")
    print(f"  chosen: {where}")


def cli_sweep(repeat: int) -> None:
    values = [float(v) for v in CLI_SWEEP[-1].split(",")]
    model_work, start, start_libs, cli = [], [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for v in values:
            critical_speed(build_model(params.load("power-bogie", overrides={"K_my": v})), *SEARCH_KMH["power-bogie"])
        model_work.append(time.perf_counter() - t0)
        start.append(_wall(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True)))
        start_libs.append(_wall(lambda: subprocess.run([sys.executable, "-c", LIBS], check=True)))
        cli.append(_wall(lambda: subprocess.run([sys.executable, "-m", "cosim", *CLI_SWEEP], check=True,
                                                stdout=subprocess.DEVNULL)))
    w, s, sl, c = (statistics.median(x) for x in (model_work, start, start_libs, cli))
    print(f"rail-cosim sweep of 20 values (median of {repeat}; {load()}):")
    print(f"  command {c:5.2f} s | eigenvalue work {w:5.2f} s + bare interpreter start {s:5.2f} s = {w + s:5.2f} s: "
          f"ratio {c / (w + s):4.2f} (target <= 2)")
    print(f"  with the start of an interpreter that has imported what the eigenvalue work needs "
          f"({LIBS[7:]}: {sl:5.2f} s): ratio {c / (w + sl):4.2f}")


if __name__ == "__main__":
    from cosim.cli import _one_blas_thread
    _one_blas_thread()      # as `rail-cosim` does: serial and worker runs on one BLAS thread each
    ap = argparse.ArgumentParser()
    ap.add_argument("--values", type=int, default=20, help="values per swept parameter")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions of the sweep timings")
    ap.add_argument("--skip-sweep", action="store_true")
    a = ap.parse_args()
    for vehicle in ("metro", "power-bogie"):
        ratio(vehicle)
    if not a.skip_sweep:
        sweep_wall(a.values, a.repeat)
        cli_sweep(a.repeat)
