"""Wall time of the quick start's main job, as a new user runs it (issue 15: under one minute).

    python bench/bench_quickstart.py [--repeat N]

Runs ``rail-cosim quickstart`` in a fresh subprocess (interpreter start and imports included)
twice per repetition, side by side: once with an empty dist/ (the FMUs and SSPs are built, as
on a fresh clone) and once with the dist/ it left (reused, stamp up to date). Prints the median
of each with the CPU time of the child and the machine's load beside it. Run from the clone.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchutil import cpu_share, load  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _once(dist: Path, out: Path) -> tuple[float, float]:
    """(wall s, child CPU s) of one quickstart run."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cosim", "quickstart", "--dist", str(dist), "--out", str(out), "--json"],
                   cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   env={**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    fresh, reused = [], []
    with tempfile.TemporaryDirectory(prefix="bench-qs-") as tmp:
        for k in range(args.repeat):
            dist = Path(tmp) / f"dist{k}"
            fresh.append(_once(dist, Path(tmp) / f"out{k}a"))
            reused.append(_once(dist, Path(tmp) / f"out{k}b"))
            shutil.rmtree(dist, ignore_errors=True)
    share = cpu_share()
    for name, rows in (("fresh dist/ (build + run)", fresh), ("dist/ reused", reused)):
        wall = statistics.median(r[0] for r in rows)
        cpu = statistics.median(r[1] for r in rows)
        print(f"quickstart, {name:<26s}: {wall:6.1f} s wall, {cpu:6.1f} s CPU (target: under 60 s on 2 cores)")
    print(f"{load()}; one busy process gets {share:.2f} CPU s per wall s now")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
