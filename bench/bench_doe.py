"""Dask speed-up of the seed 001 DOE by co-simulation (run: python bench/bench_doe.py).

The design of experiments of seed 001 (3 factors C_sy, K_sy, K_cpy at two levels = 8 tests,
at 15, 50 and 90 km/h, 10 s each on FRA class 5 track: 24 co-simulations of the metro
system, 8 FMUs each) is run in ONE process, side by side, ``--repeat`` times interleaved:

1. serially in this process (``--scheduler serial``: no Dask at all);
2. where the engine chooses with ``--workers 2`` (for this batch: a 2-worker LocalCluster),
   cluster start-up included in the wall time.

Printed: the median wall times with the load average beside them (the machine may be shared),
the speed-up (target >= 1.8 on 2 cores), what the parallel run lost against half the serial
time (start-up, imbalance, transfer), the engine's reason, and a check that both runs gave
identical Table 3 responses (deterministic seeds: scheduling must not matter).
``--stop``/``--speeds`` shrink the study for a quick look.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchutil import cpu, cpu_share, load  # noqa: E402


def _run(ssp, scheduler, workers, stop, speeds):
    from cosim.studies.doe import doe_study
    t0, (c0, k0) = time.perf_counter(), cpu()
    res = doe_study(["C_sy", "K_sy", "K_cpy"], speeds=speeds, engine="cosim", ssp=ssp, track_class=5, seed=1,
                    stop=stop, scheduler=scheduler, workers=workers)
    c1, k1 = cpu()
    return time.perf_counter() - t0, res, (c1 - c0, k1 - k0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ssp", default=str(ROOT / "dist" / "MetroVehicle.ssp"))
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--speeds", default="15,50,90")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="interleaved repetitions (medians are printed)")
    args = ap.parse_args(argv)
    if not Path(args.ssp).exists():
        print(f"error: {args.ssp} does not exist; run `python build_fmus.py` first", file=sys.stderr)
        return 2
    speeds = [float(v) for v in args.speeds.split(",")]
    n = 8 * len(speeds)
    walls = {"serial": [], "auto": []}
    cpus = {"serial": [], "auto": []}
    results = {}
    for k in range(args.repeat):
        order = ("serial", "auto") if k % 2 == 0 else ("auto", "serial")   # first run pays for cold caches
        for name in order:
            wall, res, (cpu, cpu_workers) = _run(args.ssp, "serial" if name == "serial" else None, args.workers,
                                                 args.stop, speeds)
            walls[name].append(wall)
            cpus[name].append(cpu + cpu_workers)
            results[name] = res
            print(f"  run {k + 1} {name:<6s} {wall:6.1f} s wall, CPU {cpu:6.1f} s here + {cpu_workers:6.1f} s in "
                  f"workers ({load()}; one process gets {cpu_share():.2f} CPU s/s), failures: {len(res['failures'])}",
                  flush=True)
    ws, wp = statistics.median(walls["serial"]), statistics.median(walls["auto"])
    rs, rp = results["serial"], results["auto"]
    same = [t["responses"] for t in rs["tests"]] == [t["responses"] for t in rp["tests"]]
    print(f"{n} co-simulations of {args.stop:g} s, median of {args.repeat} ({load()}):")
    print(f"  serial {ws:6.1f} s ({ws / n:.2f} s per case) | engine's choice, {args.workers} workers {wp:6.1f} s | "
          f"speed-up {ws / wp:.2f} (target >= 1.8 on {os.cpu_count()} cores)")
    print(f"  lost against serial / {args.workers}: {wp - ws / args.workers:5.1f} s (start-up, imbalance, transfer)")
    cs, cp = statistics.median(cpus["serial"]), statistics.median(cpus["auto"])
    print(f"  CPU: serial {cs:6.1f} s, parallel {cp:6.1f} s in all processes (+{100 * (cp / cs - 1):.0f} %: "
          f"the cluster's own cost); with {args.workers} free cores the parallel wall would be about "
          f"{cp / args.workers:.1f} s, a speed-up of {cs / (cp / args.workers):.2f}")
    print(f"  chosen: {rp['where']}")
    print(f"  identical Table 3 responses however scheduled: {same}")
    print(rp["table3_markdown"])
    return 0 if same else 1


if __name__ == "__main__":
    from cosim.cli import _one_blas_thread
    _one_blas_thread()      # as `rail-cosim` does: serial and worker runs on one BLAS thread each
    rc = main()
    sys.stdout.flush()
    os._exit(rc)    # pythonfmu 0.7.0 FMUs ran in this interpreter: skip its teardown (see cosim.cli.entry)
