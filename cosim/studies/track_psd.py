"""The track generator checked against its target PSD: octave-band errors and a plot.

A long realisation (16 km at 0.5 m spacing) of the vertical profile and the alignment is
analysed with Welch's method (one-sided, 8 km segments); its power in every octave band of
the generated wavelength range is compared with the integral of the target PSD over the
band. This is the check ``tests/unit/test_track.py`` makes, as a user-facing report.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.integrate import quad
from scipy.signal import welch

from cosim.physics import track as tr

TOLERANCE = 0.2
DX, N_SAMPLES, NPERSEG = 0.5, 2**15, 2**14


def _octaves(lo: float, hi: float):
    edges = list(lo * 2.0 ** np.arange(int(np.log2(hi / lo)) + 1)) + [hi]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a * 1.01]


def direction_check(track_class, direction: str, seed: int = 1) -> dict:
    """Octave-band ratios generated/target and the curves for one direction."""
    w_lo, w_hi = 2 * np.pi / tr.WAVELENGTH_MAX, 2 * np.pi / tr.WAVELENGTH_MIN
    track = tr.TrackIrregularity(track_class, seed=seed, V=20.0, wheelset_x=[0.0])
    real = track.vertical if direction == "vertical" else track.lateral
    f, P = welch(real(np.arange(N_SAMPLES) * DX), fs=1 / DX, nperseg=NPERSEG)   # m^2 / (cycles/m)
    w, df = 2 * np.pi * f, f[1] - f[0]
    bands = []
    for lo, hi in _octaves(w_lo, w_hi):
        est = P[(w >= lo) & (w < hi)].sum() * df
        ref = quad(lambda x: tr.track_psd(x, track_class, direction), lo, hi, limit=200)[0]
        bands.append({"omega_lo": lo, "omega_hi": hi, "ratio": float(est / ref)})
    keep = (w > w_lo / 2) & (w < w_hi * 2)
    return {"direction": direction, "track_class": track_class, "bands": bands,
            "worst_octave_error": max(abs(b["ratio"] - 1) for b in bands), "band": [w_lo, w_hi],
            "omega": w[keep].tolist(), "welch": (P[keep] / (2 * np.pi)).tolist(),   # per rad/m
            "target": tr.track_psd(w[keep], track_class, direction).tolist()}


def track_psd_check(track_class=5, seed: int = 1, out=None) -> dict:
    """Both directions of one track class; writes ``track_psd.png`` and JSON into ``out``."""
    tr._track_class(track_class)                      # clear error for an unknown class first
    rows = [direction_check(track_class, d, seed) for d in ("vertical", "lateral")]
    res = {"track_class": track_class, "seed": seed, "tolerance": TOLERANCE,
           "passed": all(r["worst_octave_error"] <= TOLERANCE for r in rows), "directions": rows}
    if out is not None:
        from cosim.studies.plots import track_psd
        out = Path(out)
        res["png"] = str(track_psd(rows, out / "track_psd.png"))
        slim = {**res, "directions": [{k: v for k, v in r.items() if k not in ("omega", "welch", "target")}
                                      for r in rows]}
        from cosim.results import write_json
        write_json(out / "track_psd.json", slim)
    return res
