"""Statistics of an in-process metro run that the coupling's step convergence is judged on.

Not a test module: used by tests/unit/test_saturated_coupling.py and by the measurement of
docs/coupling.md ("Saturating contact laws").
"""
from __future__ import annotations

import numpy as np

from cosim import params
from cosim.physics.contact import Q_LABELS, contact_params_metro, creepage_rows


def creepages(V: float, wheelsets: np.ndarray, rails: np.ndarray) -> np.ndarray:
    """Lateral and longitudinal (left wheel) creepage of each wheelset (n, 4, 2), -."""
    R = creepage_rows(contact_params_metro(params.load("metro"), V))[[0, 2]]    # (2, 12)
    x = np.concatenate([wheelsets, rails[..., :4]], axis=-1)                      # (n, 4, 12)
    return x @ R.T


def high_frequency_fraction(t: np.ndarray, x: np.ndarray, f_cut: float = 100.0) -> float:
    """RMS of ``x`` (mean removed, Hann window) above ``f_cut`` Hz over its whole RMS (-)."""
    x = np.asarray(x, float) - np.mean(x)
    P = np.abs(np.fft.rfft(x * np.hanning(len(x)))) ** 2
    f = np.fft.rfftfreq(len(x), t[1] - t[0])
    return float(np.sqrt(P[f > f_cut].sum() / P.sum())) if P.sum() > 0 else 0.0


def statistics(V: float, t, ay, wheelsets, rails, t_from: float) -> dict:
    """``std_ay`` (m/s2), ``max_y`` (m), creepage ``std``/``max`` (lateral, longitudinal,
    over the 4 wheelsets), ``hf_psi_dot`` (max over wheelsets of the fraction above 100 Hz),
    all over ``t >= t_from`` (``max_y`` over the whole run)."""
    m = t >= t_from - 1e-12
    xi = creepages(V, wheelsets, rails)[m]
    psi_dot = wheelsets[m][:, :, Q_LABELS.index("psi_dot")]
    return {"std_ay": float(np.std(ay[m])),
            "max_y": float(np.max(np.abs(wheelsets[:, :, 0]))),
            "std_xi_lat": float(np.sqrt(np.mean(np.var(xi[..., 0], axis=0)))),
            "std_xi_lon": float(np.sqrt(np.mean(np.var(xi[..., 1], axis=0)))),
            "max_xi_lat": float(np.max(np.abs(xi[..., 0]))),
            "max_xi_lon": float(np.max(np.abs(xi[..., 1]))),
            "hf_psi_dot": max(high_frequency_fraction(t[m], psi_dot[:, k]) for k in range(4))}


def relative_differences(a: dict, ref: dict) -> dict:
    """``|a - ref| / |ref|`` for every statistic but ``hf_psi_dot``."""
    return {k: abs(a[k] - ref[k]) / abs(ref[k]) for k in ref if k != "hf_psi_dot"}
