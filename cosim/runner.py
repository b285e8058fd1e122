"""Running our vehicle systems: options -> SSP parameters, canonical signal names, outputs.

This is the train-specific layer on top of the generic master: it knows that every FMU
with a parameter ``V`` takes the running speed, that the track FMU takes ``track_class``
and ``seed``, that contact instances are called ``contact<k>``, and how the co-simulation's
``instance.port`` names map onto the monolithic model's ``body.coord`` labels.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.errors import ConfigurationError
from cosim.master import Execution, Observer, load_system, make_algorithm
from cosim.results import Table

CONTACT_LAWS = {"kalker": "KalkerContact.fmu", "flange": "FlangeContact.fmu", "saturated": "SaturatedContact.fmu"}
#: outputs recorded besides the connected ones (accelerations for ride and plots)
_Q5 = ("y", "z", "phi", "theta", "psi")
EXTRA_RECORD = {
    "carbody": [f"carbody.{q}_ddot" for q in _Q5],
    "bogie1": [f"bogie.{q}" for q in _Q5], "bogie2": [f"bogie.{q}" for q in _Q5],
    "bogie": [f"{b}.{q}" for b in ("frame", "motor1", "motor2", "gearbox1", "gearbox2") for q in ("y", "psi")],
}


def canonical(name: str) -> str | None:
    """Map a co-simulation column ``instance.port`` onto the monolithic label, or None.

    ``carbody.carbody.y -> carbody.y``, ``bogie2.bogie.psi -> bogie2.psi``,
    ``bogie2.wheelset1.y -> wheelset3.y``, ``bogie.frame.y -> frame.y`` (power bogie).
    """
    m = re.fullmatch(r"carbody\.carbody\.(\w+)", name)
    if m:
        return f"carbody.{m.group(1)}"
    m = re.fullmatch(r"bogie(\d)\.bogie\.(\w+)", name)
    if m:
        return f"bogie{m.group(1)}.{m.group(2)}"
    m = re.fullmatch(r"bogie(\d)\.wheelset(\d)\.(\w+)", name)
    if m and "contact" not in name:
        return f"wheelset{2 * (int(m.group(1)) - 1) + int(m.group(2))}.{m.group(3)}"
    m = re.fullmatch(r"bogie\.((?:frame|motor\d|gearbox\d|wheelset\d)\.\w+)", name)
    if m:
        return m.group(1)
    return None


def canonical_table(table: Table) -> Table:
    """Columns renamed to the monolithic labels (``time`` kept; unmapped columns dropped)."""
    cols, keep = ["time"], [0]
    for i, name in enumerate(table.columns[1:], start=1):
        c = canonical(name)
        if c is not None and c not in cols:
            cols.append(c)
            keep.append(i)
    return Table(cols, table.data[:, keep], table.meta)


@dataclass
class RunOptions:
    """Options of ``rail-cosim run`` (validated by :func:`validate`)."""

    ssp: Path
    speed_kmh: float = 90.0
    stop: float = 10.0
    step: float = 1e-3
    algorithm: str = "jacobi"
    contact: str | None = None
    track_class: int | None = None
    seed: int | None = None
    out: Path | None = None
    output_interval: float | None = None
    offset: float | None = None      # initial lateral offset of (the first bogie's) wheelset 1, m
    parameters: dict | None = None   # vehicle parameter overrides {name: value} (e.g. a DOE case)


def output_interval(o: RunOptions) -> float:
    """Interval of the result rows, s: the option, else the macro step but at least 1 ms."""
    return o.output_interval or max(o.step, 1e-3)


def validate(o: RunOptions) -> None:
    """Clear errors before any FMU is touched."""
    if not Path(o.ssp).exists():
        raise ConfigurationError(f"{o.ssp}: system file does not exist (build it with `python build_fmus.py`)")
    checks = [("--speed", o.speed_kmh, 0 < o.speed_kmh <= 1000, "0 < speed <= 1000 km/h"),
              ("--stop", o.stop, o.stop > 0, "> 0 s"),
              ("--step", o.step, 0 < o.step <= 0.1, "0 < step <= 0.1 s")]
    if o.track_class is not None:
        checks.append(("--track-class", o.track_class, o.track_class in range(1, 9),
                       "1..6 (FRA; 6 is the best track), 7 German low, 8 German high disturbance"))
    if o.seed is not None:
        checks.append(("--seed", o.seed, 0 <= o.seed < 2**31, "0 <= seed < 2^31"))
    if o.offset is not None:
        checks.append(("--offset", o.offset, abs(o.offset) <= 0.05, "|offset| <= 0.05 m"))
    for opt, value, ok, allowed in checks:
        if not ok:
            raise ConfigurationError(f"{opt} {value!r} is invalid; allowed: {allowed}")
    make_algorithm(o.algorithm)


def contact_fmu(ssp, contact: str | None) -> Path | None:
    """The FMU a ``--contact`` value names: a law next to the SSP, or a path; checked to exist."""
    return _contact_fmu(RunOptions(ssp=Path(ssp), contact=contact))


def _contact_fmu(o: RunOptions) -> Path | None:
    if o.contact is None:
        return None
    if o.contact in CONTACT_LAWS:
        path = Path(o.ssp).resolve().parent / CONTACT_LAWS[o.contact]
    else:
        path = Path(o.contact)
    if not path.exists():
        raise ConfigurationError(f"--contact {o.contact}: FMU {path} does not exist; allowed: "
                                 f"{', '.join(CONTACT_LAWS)} (FMUs next to the SSP) or a path to a .fmu")
    return path


def vehicle_of(desc) -> str:
    """``metro`` or ``power-bogie`` from the components of one of our systems."""
    names = {c.name for c in desc.components}
    if "carbody" in names:
        return "metro"
    if "bogie" in names:
        return "power-bogie"
    raise ConfigurationError(f"{desc.path}: not one of our vehicle systems (no 'carbody' or 'bogie' component)")


def bound_parameters(desc, vehicle: str):
    """The ParameterSet the SSP's bogie bindings describe."""
    from cosim import params as _params
    comp = desc.component("bogie1" if vehicle == "metro" else "bogie")
    base = _params.load(vehicle)
    values = {k: v for k, v in comp.parameters.items() if k in base.to_dict()}
    return base.with_values(values, origin=f"{desc.path} (bindings of {comp.name})")


def parameter_bindings(desc, overrides: dict) -> dict:
    """``{instance: {variable: value}}`` that change when vehicle parameters are overridden.

    The bindings are recomputed from the overridden parameter set the way ``build_fmus.py``
    computes them (so derived values follow: contact loads from masses, creep coefficients
    ...), and only values that differ from the unmodified set's are returned.
    """
    from cosim import params as _params
    from cosim.build_systems import metro_bindings, power_bogie_bindings
    vehicle = vehicle_of(desc)
    base = bound_parameters(desc, vehicle)   # the SSP's own set (it may be a variant)
    new = base.with_values(overrides, origin="parameters")
    bind = metro_bindings if vehicle == "metro" else power_bogie_bindings
    old_b, new_b = bind("saturated", base), bind("saturated", new)   # 'saturated' has every contact field
    return {inst: {k: v for k, v in vals.items() if old_b.get(inst, {}).get(k) != v}
            for inst, vals in new_b.items()}


def build_system(o: RunOptions):
    """The checked system with speed, track and contact options applied (not instantiated)."""
    validate(o)
    contact = _contact_fmu(o)
    from cosim.master.ssp import read_ssp
    desc = read_ssp(o.ssp)
    replace = {c.name: contact for c in desc.components if contact is not None and c.name.startswith("contact")}
    record = {k: v for k, v in EXTRA_RECORD.items() if any(c.name == k for c in desc.components)}
    changed = parameter_bindings(desc, o.parameters) if o.parameters else {}
    system = load_system(desc, replace=replace, record=record)
    V = o.speed_kmh / 3.6
    dropped = system.dropped_bindings
    for inst, values in changed.items():
        if inst in system.slaves:
            known = system.slaves[inst].variables
            system.parameters.setdefault(inst, {}).update({k: v for k, v in values.items() if k in known})
    for inst, slave in system.slaves.items():
        params = system.parameters.setdefault(inst, {})
        if "V" in slave.variables:
            params["V"] = V
        if o.track_class is not None and "track_class" in slave.variables:
            params["track_class"] = o.track_class
        if o.seed is not None and "seed" in slave.variables:
            params["seed"] = o.seed
        if o.offset is not None and inst in ("bogie", "bogie1") and "y0_wheelset1" in slave.variables:
            params["y0_wheelset1"] = o.offset
    system.check()
    return system, dropped


def _statistics_window(table, o: RunOptions) -> dict:
    """What ``rms`` covers: the whole run, which includes the track's fade-in (start from rest)."""
    from cosim.physics.track import FADE_IN_M
    V = o.speed_kmh / 3.6
    return {"rms_window_s": [float(table["time"][0]), float(table["time"][-1])],
            "track_fade_in_m": FADE_IN_M, "track_fade_in_end_s": FADE_IN_M / V if V > 0 else None}


def run(o: RunOptions, progress=None):
    """Run the co-simulation; write CSV/JSON/plots into ``o.out``; return (table, summary)."""
    system, dropped = build_system(o)
    algo = make_algorithm(o.algorithm)
    out = Path(o.out) if o.out else None
    ex = Execution(system, algo, step=o.step, output_interval=output_interval(o))
    partial = out / "results_partial.csv" if out else None
    res = ex.run(o.stop, partial_csv=partial, progress=progress)
    table = canonical_table(res.table)
    table.meta.update(speed_kmh=o.speed_kmh, algorithm=o.algorithm, step_s=o.step)
    summary = {"ssp": str(o.ssp), "speed_kmh": o.speed_kmh, "stop_s": o.stop, "step_s": o.step,
               "algorithm": o.algorithm, "contact": o.contact or "as in the SSP", "steps": res.steps,
               "dropped_bindings": dropped, **res.info,
               "rms": {c: float(np.sqrt(np.mean(table[c] ** 2))) for c in table.columns[1:]},
               **_statistics_window(table, o)}
    if out:
        out.mkdir(parents=True, exist_ok=True)
        table.to_csv(out / "results.csv")
        res.table.to_csv(out / "results_raw.csv")
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        from cosim.studies.plots import time_histories
        summary["plot"] = str(time_histories(table, out / "key_signals.png", f"{Path(o.ssp).stem} at {o.speed_kmh:g} km/h"))
    return table, summary
