"""Stability reports as plain dicts (the CLI prints them, scripts read the JSON)."""
from __future__ import annotations

import numpy as np

from cosim.params import ParameterSet
from cosim.reference import build_model
from cosim.reference.stability import critical_speed, modes, stability_map, unstable_ranges, KMH
from cosim.studies.sweeps import SEARCH_KMH


def routh_check(model, speeds_kmh) -> list[dict]:
    """Right-half-plane roots by Routh-Hurwitz next to the eigenvalue count, per speed (km/h).

    The characteristic polynomial comes from LU determinants on circles and the Routh array
    runs in 60-digit arithmetic (:mod:`cosim.reference.routh`): two routes to one verdict.
    """
    from cosim.reference.routh import hurwitz_stable
    from cosim.reference.stability import eigenvalues
    rows = []
    for v in speeds_kmh:
        A, E = model.pencil(v * KMH)
        _, poly, n_rhp = hurwitz_stable(A, E)
        n_eig = int(np.sum(eigenvalues(model, v * KMH).real > 0))
        rows.append({"speed_kmh": float(v), "degree": poly.degree, "rhp_roots_routh": n_rhp,
                     "rhp_roots_eigenvalues": n_eig, "agree": n_rhp == n_eig})
    return rows


def stability_report(pset: ParameterSet, v_min_kmh=None, v_max_kmh=None, n_modes: int = 6,
                     routh_speeds_kmh=None) -> dict:
    """Critical speed, critical mode and the least damped modes of one parameter set.

    Keys (kept stable for scripts): ``vehicle``, ``critical_speed_kmh``,
    ``hunting_frequency_hz``, ``hunting_wavelength_m``, ``critical_mode``, ``n_states``,
    ``parameters``; plus ``damping_convention``, ``unstable_below_min``, ``search_kmh``,
    ``least_damped_modes`` (at the critical speed, or at the top of the search range),
    ``unstable_ranges_kmh`` (every unstable interval in the search range, from a scan in
    steps of about 1/100 of the range); with ``routh_speeds_kmh``, ``routh_hurwitz``
    (:func:`routh_check` at those speeds).
    """
    lo, hi = SEARCH_KMH[pset.vehicle]
    lo, hi = v_min_kmh or lo, v_max_kmh or hi
    model = build_model(pset)
    cs = critical_speed(model, lo, hi)
    at = cs.speed_kmh if cs.speed_kmh is not None else hi
    bound = eigenvalue_error_bound(model, at * KMH)
    ill = not bound <= ILL_CONDITIONED_1_PER_S
    extra = {} if not routh_speeds_kmh else {"routh_hurwitz": routh_check(model, routh_speeds_kmh)}
    rep = {**extra,
        "vehicle": pset.vehicle,
        "critical_speed_kmh": cs.speed_kmh,
        "hunting_frequency_hz": cs.frequency_hz,
        "hunting_wavelength_m": cs.wavelength_m,
        "critical_mode": None if cs.mode is None else cs.mode.name,
        "critical_mode_participation": None if cs.mode is None else cs.mode.participation,
        "unstable_below_min": cs.unstable_below_min,
        "unstable_ranges_kmh": unstable_ranges(model, np.linspace(lo, hi, 101)),
        "search_kmh": [lo, hi],
        "n_states": model.n_states,
        "damping_convention": "damping_ratio = -Re(s)/|s| (positive = stable); seed_xi = Re(s)/|s| (seed 000)",
        "least_damped_modes_at_kmh": at,
        "least_damped_modes": [m.as_dict() for m in modes(model, at * KMH)[:n_modes]],
        "parameters": pset.to_dict(),
        "eigenvalue_error_bound_1_per_s": bound,
        "ill_conditioned": ill,
    }
    if ill:   # the crossing of Re(s) = 0 cannot be located: no number rather than a wrong one
        rep.update(critical_speed_kmh=None, hunting_frequency_hz=None, hunting_wavelength_m=None,
                   conditioning_note=f"ill-conditioned eigenvalue problem: the eigenvalues may be off by up to "
                                     f"{bound:.3g} 1/s (eps * cond(eigenvectors) * ||A||); check the parameters "
                                     "(stiffness or mass values many orders of magnitude apart)")
    return rep


#: eigenvalue error bound above which the critical speed is not reported, 1/s
ILL_CONDITIONED_1_PER_S = 1e-2


def eigenvalue_error_bound(model, V: float) -> float:
    """First-order bound of the eigenvalues' absolute error at speed ``V`` (m/s), 1/s.

    Bauer-Fike: ``|ds| <= cond(X) * ||dA||`` with X the eigenvector matrix and
    ``||dA|| ~ eps * ||A||`` the rounding of the state matrix.
    """
    A = model.state_space(V)[0]
    if not np.isfinite(A).all():
        return float("inf")
    _, X = np.linalg.eig(A)
    return float(np.finfo(float).eps * np.linalg.cond(X) * np.linalg.norm(A, 2))


def root_locus_rows(pset: ParameterSet, n: int = 60):
    """Modes on a speed grid spanning the vehicle's search range (for the root-locus plot)."""
    lo, hi = SEARCH_KMH[pset.vehicle]
    return stability_map(build_model(pset), np.linspace(lo, hi, n))
