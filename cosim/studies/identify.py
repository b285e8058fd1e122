"""Identify the power bogie's unknowns from seed 000's own Table II.

Seed 000 gives no damper end stiffnesses, no conicity and no geometry, and prints a yaw-damper
damping (C_s = 25 300 N s/m) about a tenth of published high-speed yaw dampers. Its Table II
(critical speed against the motor's lateral stiffness K_my) is the paper's own result, so the
unknowns are chosen to reproduce it: a grid over (C_s, K_ds, lambda), each point scored by the
largest relative deviation from Table II's paper-model column and by whether it has Table II's
shape (highest at K_my = 2e5 N/m, lower at 3e5 than at 2e5).

    python -m cosim.studies.identify            # the grid, best first (markdown)

The fit is not unique (see docs/assumptions.md): several (C_s, lambda) pairs along a valley fit
within about 2 %.
"""
from __future__ import annotations

import itertools
import sys

from cosim import params as _params
from cosim.reference import build_model
from cosim.reference.stability import critical_speed
from cosim.studies.seed000 import TABLE_II
from cosim.studies.sweeps import SEARCH_KMH

#: the default grid of ``python -m cosim.studies.identify``: C_s (N s/m), K_ds (N/m per end), lambda (1)
GRID = {"C_s": (1.0e5, 1.75e5, 2.53e5, 3.5e5),
        "K_ds": (5.0e6, 7.5e6, 1.0e7),
        "lambda": (0.15, 0.20, 0.25, 0.28)}


def table_ii_fit(overrides: dict, variant: str | None = None) -> dict:
    """Critical speeds at Table II's K_my values for one candidate set, and its score.

    Parameters
    ----------
    overrides : dict
        ``{parameter: value}`` on top of the power-bogie set (SI units).
    variant : str, optional
        Parameter variant the overrides apply to (default: the built-in set).

    Returns
    -------
    dict
        ``speeds_kmh`` (list, Table II's order; None where stable up to 1000 km/h),
        ``max_dev_pct`` (largest |ours - paper| / paper, %), ``shape`` (highest at 2e5 N/m and
        lower at 3e5 than at 2e5, as Table II).
    """
    lo, hi = SEARCH_KMH["power-bogie"]
    base = {**_params.variant_values("power-bogie", variant), **overrides}
    speeds = []
    for k_my, _, _ in TABLE_II:
        pset = _params.load("power-bogie", overrides={**base, "K_my": k_my})
        speeds.append(critical_speed(build_model(pset), lo, hi).speed_kmh)
    if any(v is None for v in speeds):
        return {"speeds_kmh": speeds, "max_dev_pct": None, "shape": False}
    dev = max(abs(v - paper) / paper for v, (_, paper, _) in zip(speeds, TABLE_II))
    ks = [row[0] for row in TABLE_II]
    i2, i3 = ks.index(200000), ks.index(300000)
    shape = max(range(len(speeds)), key=speeds.__getitem__) == i2 and speeds[i3] < speeds[i2]
    return {"speeds_kmh": speeds, "max_dev_pct": 100 * dev, "shape": shape}


def identify(grid: dict | None = None) -> list[dict]:
    """Score every point of ``grid`` (``{parameter: values}``); rows sorted best first."""
    grid = grid or GRID
    names = list(grid)
    rows = []
    for combo in itertools.product(*(grid[n] for n in names)):
        cand = dict(zip(names, combo))
        rows.append({**cand, **table_ii_fit(cand)})
    return sorted(rows, key=lambda r: (not r["shape"], float("inf") if r["max_dev_pct"] is None
                                       else r["max_dev_pct"]))


def markdown(rows, n: int = 12) -> str:
    """The best ``n`` rows as a markdown table."""
    names = [k for k in rows[0] if k not in ("speeds_kmh", "max_dev_pct", "shape")]
    out = ["| " + " | ".join(names) + " | max dev vs Table II | Table II shape |",
           "|" + "---|" * (len(names) + 2)]
    for r in rows[:n]:
        dev = "stable" if r["max_dev_pct"] is None else f"{r['max_dev_pct']:.1f} %"
        out.append("| " + " | ".join(f"{r[k]:g}" for k in names) + f" | {dev} | {'yes' if r['shape'] else 'no'} |")
    return "\n".join(out)


if __name__ == "__main__":   # pragma: no cover - a documentation command
    sys.stdout.write(markdown(identify()) + "\n")
