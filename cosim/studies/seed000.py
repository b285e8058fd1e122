"""Seed 000 reproduced: Table II, Figs. 3-8 (12 parameter sweeps) and its qualitative claims.

``reproduce(out_dir)`` writes ``table_ii.md``, ``claims.md``, ``fig3.png`` .. ``fig8.png``,
``sweeps.png`` and ``seed000.json`` and returns the same content as a dict.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.studies.engine import summary
from cosim.studies.sweeps import SEED000_SWEEPS, sweep, sweeps

#: Seed 000 Table II: K_my (N/m), critical speed of the paper's model, of SIMPACK (km/h)
TABLE_II = [
    (10000, 397.54, 415.26), (25000, 401.14, 418.37), (50000, 407.40, 423.51),
    (100000, 420.96, 438.90), (200000, 452.10, 481.13), (300000, 307.78, 325.66),
    (400000, 291.26, 307.50), (500000, 286.58, 301.75),
]

#: Seed 000 Figs. 3-8: figure -> the two parameters of its panels (a), (b)
FIGURES = {3: ("K_mx", "K_my"), 4: ("C_mx", "C_my"), 5: ("K_gx", "K_gy"),
           6: ("C_gx", "C_gy"), 7: ("K_p", "K_pphi"), 8: ("C_p", "C_pphi")}

#: The seed's qualitative statements about each sweep (sec. V), and the trend they assert.
CLAIMS = [
    ("3a", "K_mx", "CV gradually increases with K_mx", "increasing"),
    ("3b", "K_my", "CV first increases, then decreases, then stabilises (an optimum K_my)", "interior_max"),
    ("4a", "C_mx", "CV slightly increases; weak influence", "weak_increasing"),
    ("4b", "C_my", "CV first increases then decreases (an optimum C_my)", "interior_max"),
    ("5a", "K_gx", "CV gradually increases with K_gx", "increasing"),
    ("5b", "K_gy", "CV increases and then levels off", "increasing_plateau"),
    ("6a", "C_gx", "CV slightly increases with C_gx", "weak_increasing"),
    ("6b", "C_gy", "C_gy has almost no effect", "flat"),
    ("7a", "K_p", "CV first increases, then decreases, then stabilises (an optimum K_p)", "interior_max"),
    ("7b", "K_pphi", "CV increases then levels off; overall change not significant", "weak_increasing"),
    ("8a", "C_p", "CV increases with C_p", "increasing"),
    ("8b", "C_pphi", "CV almost unchanged", "flat"),
]


def _trend(values) -> dict:
    v = np.asarray([np.nan if x is None else x for x in values], float)
    finite = v[np.isfinite(v)]
    if finite.size < 3:
        return {"range_kmh": None, "rel_change": None, "description": "no critical speed in the search range"}
    lo, hi, mean = finite.min(), finite.max(), finite.mean()
    d = np.diff(finite)
    imax = int(np.argmax(finite))
    return {
        "first_kmh": float(finite[0]), "last_kmh": float(finite[-1]),
        "min_kmh": float(lo), "max_kmh": float(hi),
        "rel_change": float((hi - lo) / mean),
        "increasing_share": float(np.mean(d > -1e-6 * mean)),
        "interior_max": bool(0 < imax < finite.size - 1 and hi > max(finite[0], finite[-1]) * 1.01),
        "late_share": float(abs(finite[-1] - finite[len(finite) * 3 // 4]) / max(hi - lo, 1e-9)),
    }


def _verdict(kind: str, t: dict) -> bool:
    if t.get("rel_change") is None:
        return False
    up = t["last_kmh"] > t["first_kmh"] and t["increasing_share"] >= 0.7
    return {
        "increasing": up and t["rel_change"] > 0.02,
        "weak_increasing": t["last_kmh"] >= t["first_kmh"] and t["rel_change"] < 0.10,
        "increasing_plateau": up and t["late_share"] < 0.25,
        "interior_max": t["interior_max"],
        "flat": t["rel_change"] < 0.02,
    }[kind]


def _describe(t: dict) -> str:
    if t.get("rel_change") is None:
        return t["description"]
    shape = "peaks inside the range" if t["interior_max"] else (
        "rises" if t["last_kmh"] > t["first_kmh"] else "falls")
    return (f"{t['first_kmh']:.0f} -> {t['last_kmh']:.0f} km/h (min {t['min_kmh']:.0f}, max {t['max_kmh']:.0f}; "
            f"spread {100 * t['rel_change']:.1f} %), {shape}")


def table_ii(workers=None, progress=None, kinematics: str = "consistent") -> list[dict]:
    """Critical speed for Table II's K_my values: paper model, SIMPACK, ours, deviations."""
    return _table_ii(workers, progress, kinematics)[0]


def _table_ii(workers=None, progress=None, kinematics: str = "consistent") -> tuple[list[dict], str]:
    ks = [row[0] for row in TABLE_II]
    res = sweep("power-bogie", "K_my", ks, workers=workers, progress=progress, kinematics=kinematics)
    ours = res["critical_speed_kmh"]
    out = []
    for (k, paper, simpack), v in zip(TABLE_II, ours):
        out.append({"K_my": k, "paper_kmh": paper, "simpack_kmh": simpack, "ours_kmh": v,
                    "dev_vs_paper_pct": None if v is None else 100 * (v - paper) / paper,
                    "dev_vs_simpack_pct": None if v is None else 100 * (v - simpack) / simpack})
    return out, res["where"]


#: speed at which Table II's modes are compared, km/h (between the two branches' critical speeds)
MODES_AT_KMH = 400.0


def _lateral_pair(model, V: float):
    """The two least damped modes between 3 and 12 Hz: (motor-lateral branch, hunting branch),
    the lower frequency first (the anti-phase motor mode, damping about 0.15, comes third)."""
    from cosim.reference.stability import modes
    low = [m for m in modes(model, V) if 3.0 < m.frequency_hz < 12.0]
    pair = sorted(low, key=lambda m: m.damping_ratio)[:2]
    return sorted(pair, key=lambda m: m.frequency_hz)


def table_ii_modes(speed_kmh: float = MODES_AT_KMH, kinematics: str = "consistent") -> dict:
    """Why Table II has its shape: the two lateral branches at one speed for each K_my.

    Returns ``speed_kmh`` and ``rows``: per K_my the frequency (Hz), damping ratio
    (-Re/|s|) and the motor's share of the modal kinetic energy of the motor-lateral branch
    (``motor_*``) and of the hunting branch (``hunting_*``), and ``motor_alone_hz``, the
    motor's lateral frequency on its suspension and coupling with everything else held,
    ``sqrt((2 K_my + K_p) / M_m) / 2 pi``.
    """
    import math
    from cosim import params as _params
    from cosim.studies.sweeps import model_for
    rows = []
    for k, _, _ in TABLE_II:
        pset = _params.load("power-bogie", overrides={"K_my": k})
        motor, hunting = _lateral_pair(model_for(pset, kinematics), speed_kmh / 3.6)
        rows.append({"K_my": k, "motor_alone_hz": math.sqrt((2 * k + pset["K_p"]) / pset["M_m"]) / (2 * math.pi),
                     **{f"{name}_{key}": val for name, m in (("motor", motor), ("hunting", hunting))
                        for key, val in (("hz", m.frequency_hz), ("damping", m.damping_ratio),
                                         ("motor_share", m.participation.get("motor.y", 0.0)))}})
    return {"speed_kmh": speed_kmh, "kinematics": kinematics, "rows": rows}


def table_ii_modes_markdown(res) -> str:
    lines = [f"| K_my (N/m) | motor alone (Hz) | motor-lateral branch at {res['speed_kmh']:g} km/h: Hz, damping, "
             "motor share | hunting branch: Hz, damping, motor share |", "|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['K_my']:g} | {r['motor_alone_hz']:.2f} | {r['motor_hz']:.2f}, {r['motor_damping']:+.4f}, "
                     f"{r['motor_motor_share']:.2f} | {r['hunting_hz']:.2f}, {r['hunting_damping']:+.4f}, "
                     f"{r['hunting_motor_share']:.2f} |")
    return "\n".join(lines)


def table_ii_markdown(rows) -> str:
    lines = ["| K_my (N/m) | paper model (km/h) | SIMPACK (km/h) | ours (km/h) | ours vs paper | ours vs SIMPACK |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        ours = "stable" if r["ours_kmh"] is None else f"{r['ours_kmh']:.1f}"
        dp = "" if r["dev_vs_paper_pct"] is None else f"{r['dev_vs_paper_pct']:+.1f} %"
        ds = "" if r["dev_vs_simpack_pct"] is None else f"{r['dev_vs_simpack_pct']:+.1f} %"
        lines.append(f"| {r['K_my']:g} | {r['paper_kmh']} | {r['simpack_kmh']} | {ours} | {dp} | {ds} |")
    return "\n".join(lines)


def claims(sweeps: dict) -> list[dict]:
    """Each qualitative claim of seed 000 next to our sweep's trend."""
    out = []
    for fig, param, text, kind in CLAIMS:
        t = _trend(sweeps[param]["critical_speed_kmh"])
        out.append({"figure": fig, "param": param, "claim": text, "expected": kind,
                    "ours": _describe(t), "agree": _verdict(kind, t), "trend": t})
    return out


def claims_markdown(rows) -> str:
    lines = ["| Fig. | parameter | seed 000 says | our model | verdict |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['figure']} | `{r['param']}` | {r['claim']} | {r['ours']} | "
                     f"{'agree' if r['agree'] else 'disagree'} |")
    return "\n".join(lines)


def run_sweeps(n_values: int = 20, workers=None, progress=None, scheduler=None, kinematics: str = "consistent") -> dict:
    """The 12 sweeps of Figs. 3-8, ``n_values`` log-spaced values each, as one batch of cases."""
    values = {param: np.geomspace(lo, hi, n_values).tolist() for param, (lo, hi) in SEED000_SWEEPS.items()}
    bar = (lambda k: progress.update(k / n_values)) if progress else None    # one unit per parameter
    return sweeps("power-bogie", values, workers=workers, progress=bar, scheduler=scheduler, kinematics=kinematics)


def reproduce(out_dir: Path, n_values: int = 20, workers=None, progress=None, scheduler=None,
              kinematics: str = "consistent") -> dict:
    """Write Table II, Figs. 3-8 and the claims table into ``out_dir``; return them.

    Both batches of cases (Table II, the 12 sweeps) share one choice of where they run
    (``scheduler``, ``workers`` as :func:`cosim.studies.engine.run_cases`): at most one cluster.
    ``kinematics``: the power-bogie model's rigid-body-consistent kinematics (default) or the
    seed's printed ones (:data:`cosim.studies.sweeps.KINEMATICS`).
    """
    from cosim.studies.engine import session
    from cosim.studies.sweeps import model_for
    from cosim import params as _params

    model_for(_params.load("power-bogie"), kinematics)       # a bad name fails before any work
    with session(scheduler, workers):
        return _reproduce(Path(out_dir), n_values, workers, progress, kinematics)


def _reproduce(out_dir: Path, n_values: int, workers, progress, kinematics: str = "consistent") -> dict:
    from cosim.studies.plots import sweep_grid, two_panel

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if progress is not None:
        progress.reset(total=len(SEED000_SWEEPS) + 1)
    rows, rows_where = _table_ii(workers, kinematics=kinematics)
    if progress:
        progress.update(1)
    swept = run_sweeps(n_values, workers, progress, kinematics=kinematics)
    cl = claims(swept)
    figs = {}
    for fig, (pa, pb) in FIGURES.items():
        figs[fig] = str(two_panel(swept[pa], swept[pb], out_dir / f"fig{fig}.png", f"Seed 000 Fig. {fig} (our model)"))
    sweep_grid(list(swept.values()), out_dir / "sweeps.png", "Power bogie: linear critical speed, 12 parameters")
    md_t2, md_cl = table_ii_markdown(rows), claims_markdown(cl)
    t2_modes = table_ii_modes(kinematics=kinematics)
    (out_dir / "table_ii.md").write_text(md_t2 + "\n\n" + table_ii_modes_markdown(t2_modes) + "\n")
    (out_dir / "claims.md").write_text(md_cl + "\n")
    result = {"kinematics": kinematics, "table_ii": rows, "table_ii_markdown": md_t2, "table_ii_modes": t2_modes,
              "table_ii_modes_markdown": table_ii_modes_markdown(t2_modes), "claims": cl,
              "claims_markdown": md_cl, "claims_agreeing": sum(r["agree"] for r in cl), "sweeps": swept,
              "figures": figs,
              "where": summary([rows_where, next(iter(swept.values()))["where"]], ["Table II", "sweeps"])}
    from cosim.results import write_json
    write_json(out_dir / "seed000.json", result)
    return result
