"""Co-simulation against the monolithic linear model on the same inputs.

The monolithic model gets the parameter values the SSP binds to the bogie FMU(s), the same
track realisation (the generator the track FMU uses, with the same class, seed and wheelset
positions) sampled at a fine step, and the same initial wheelset offset. Signals are lined
up by their canonical names (``carbody.y``, ``wheelset1.y``, ...).

NRMSE(signal) = RMS(co-simulation - monolithic) / RMS(monolithic) over the whole run.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.errors import ConfigurationError
from cosim.master.ssp import read_ssp
from cosim.reference import build_model
from cosim.reference.response import simulate
from cosim.results import Table, write_json
from cosim.runner import RunOptions, bound_parameters, run, vehicle_of, with_times

#: the signals of the accuracy requirement (issue 4)
KEY = {"metro": ["carbody.y", "carbody.y_ddot", "carbody.psi", "bogie1.y", "wheelset1.y"],
       "power-bogie": ["wheelset1.y", "frame.y", "motor1.y", "wheelset1.psi", "frame.psi"]}


def monolithic(desc, o: RunOptions, h_ref: float | None = None) -> Table:
    """Monolithic response to the same inputs as the SSP, at step ``h_ref`` (default step/10)."""
    vehicle = vehicle_of(desc)
    pset = bound_parameters(desc, vehicle)
    if o.parameters:
        pset = pset.with_values(o.parameters, origin="parameters")
    track = None
    if any(c.name == "track" for c in desc.components):
        track = _track_values(desc.component("track").parameters, o)
    bogie = desc.component("bogie1" if vehicle == "metro" else "bogie")
    y0 = float(o.offset if o.offset is not None else bogie.parameters.get("y0_wheelset1", 0.0))
    return monolithic_response(pset, o.speed_kmh, o.stop, h_ref or o.step / 10, track, y0)


def default_track_values(pset) -> dict:
    """Track parameters of ``build_fmus.py``'s metro system (class, seed, wheelset positions)."""
    from cosim.build_systems import metro_bindings
    return dict(metro_bindings("kalker", pset)["track"])


def _track_values(values, o: RunOptions) -> dict:
    values = dict(values)
    if o.track_class is not None:
        values["track_class"] = o.track_class
    if o.seed is not None:
        values["seed"] = o.seed
    return values


def monolithic_response(pset, speed_kmh: float, stop: float, h_ref: float, track=None, y0: float = 0.0) -> Table:
    """The monolithic linear model's response, exact ZOH stepping at ``h_ref`` (s).

    Parameters
    ----------
    pset : ParameterSet
    speed_kmh : float
        Running speed, km/h.
    stop, h_ref : float
        Simulated time and step, s.
    track : dict, optional
        Track FMU-style parameters (``track_class``, ``seed``, ``x_wheelset<k>`` m); None: perfect rails.
    y0 : float
        Initial lateral offset of wheelset 1, m.
    """
    model = build_model(pset)
    V = speed_kmh / 3.6
    n = int(round(stop / h_ref))
    times = np.arange(n + 1) * h_ref
    x0 = np.zeros(model.state_space(V)[0].shape[0])
    x0[model.body_labels.index("wheelset1.y")] = y0
    if track is None:
        return simulate(model, V, h_ref, n, x0=x0)
    from cosim.physics.track import track_from_parameters
    # the rail held over [t_k, t_k + h] is sampled at mid-step: a second-order hold, so that
    # the reference's own error (O(h^2), h = step/10) stays far below the coupling error
    rails = track_from_parameters({**track, "V": V}).rails_at_times(times + h_ref / 2)   # (n_t, n_ws, 4)
    if rails.shape[1] * 2 != len(model.input_labels):
        raise ConfigurationError(f"track gives {rails.shape[1]} wheelsets; the model has {len(model.input_labels)} inputs")
    disp = rails[:, :, [0, 1]].reshape(n + 1, -1)
    rate = rails[:, :, [2, 3]].reshape(n + 1, -1)
    return simulate(model, V, h_ref, n, rail=disp, rail_rate=rate, x0=x0)


def nrmse(cosim: Table, mono: Table, signals) -> dict:
    """NRMSE per signal, the monolithic table sampled at the co-simulation's times."""
    t = cosim["time"]
    idx = np.searchsorted(mono["time"], t - 1e-12)
    if np.max(np.abs(mono["time"][idx] - t)) > 1e-9:
        raise ConfigurationError("the monolithic time grid does not contain the co-simulation output times")
    out = {}
    for s in signals:
        if s in cosim and s in mono:
            ref = mono[s][idx]
            rms = np.sqrt(np.mean(ref ** 2))
            # a reference at rest has no scale to normalise by: no NRMSE (None), see compare()
            out[s] = float(np.sqrt(np.mean((cosim[s] - ref) ** 2)) / rms) if rms > 0 else None
    return out


def compare(o: RunOptions, signals=None, progress=None) -> dict:
    """Run both, write the overlay plot and tables into ``o.out``; return the JSON summary."""
    desc = read_ssp(o.ssp)
    vehicle = vehicle_of(desc)
    o = with_times(o, desc)
    table, summary = run(o, progress=progress)
    mono = monolithic(desc, o)
    signals = signals or KEY[vehicle]
    err = nrmse(table, mono, signals)
    finite = [e for e in err.values() if e is not None]
    at_rest = [k for k, e in err.items() if e is None]
    notes = []
    if at_rest:
        notes.append(f"reference signal(s) {', '.join(at_rest)} have zero RMS: the system stayed at rest "
                     "(no track excitation and no initial offset), so no NRMSE is defined for them")
    result = {"vehicle": vehicle, "nrmse": err, "max_nrmse": max(finite) if finite else None,
              "signals": signals, "notes": notes, "run": summary}
    if o.out:
        out = Path(o.out)
        idx = np.searchsorted(mono["time"], table["time"] - 1e-12)
        Table(mono.columns, mono.data[idx], mono.meta).to_csv(out / "monolithic.csv")
        from cosim.studies.plots import time_histories
        result["overlay_png"] = str(time_histories(table, out / "compare.png",
                                                   f"co-simulation vs monolithic, {o.speed_kmh:g} km/h", overlay=mono))
        write_json(out / "compare.json", result)
    return result
