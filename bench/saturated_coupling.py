"""Step convergence of saturating contact laws at a 1 ms macro step (docs/coupling.md).

Runs the metro in-process (tests/unit/metro_jacobi.py: the FMUs' physics objects under the
Jacobi master's data flow) with our saturated law and a user's cubic law written from the
template, each with the tangent (old) and the secant (current) Jacobian at 1 ms, against the
secant scheme at 0.05 ms, and prints the deviations side by side (markdown table).

    OPENBLAS_NUM_THREADS=1 python bench/saturated_coupling.py [--quick]

``--quick``: 15 km/h only, 0.5 s. ``--only TEXT``: the cases whose label contains TEXT
(e.g. ``--only "15 km/h perfect"``). ``--order feedthrough``: the contacts' outputs from the
states of the communication point (``JacobiMetro(order=...)``), reference included. The full set takes about 60 min on one core
(OPENBLAS_NUM_THREADS=1 matters: threaded BLAS on 28 x 28 exponentials is several times slower).
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "unit"))

from coupling_metrics import statistics  # noqa: E402
from metro_jacobi import JacobiMetro, TangentLawContact, TemplateContact, law_contacts  # noqa: E402
from user_laws import load_user_law, write_user_laws  # noqa: E402

STATS = ["std_ay", "max_y", "std_xi_lat", "std_xi_lon", "max_xi_lat", "max_xi_lon"]


def contacts(kind, V, folder):
    if kind == "sat-secant":
        return law_contacts("saturated", V)
    if kind == "sat-tangent":
        return [TangentLawContact(c.law) for c in law_contacts("saturated", V)]
    name = {"cubic-secant": "CubicContact", "cubic-tangent": "TangentCubicContact"}[kind]
    return [TemplateContact(load_user_law(folder, name, V=V)) for _ in range(4)]


def run(kind, kmh, h, stop, t_from, folder, track_class=5, offset=0.0, order="jacobi"):
    V = kmh / 3.6
    metro = JacobiMetro(V, h, contacts(kind, V, folder), track_class=track_class, seed=1, offset=offset,
                        order=order)
    return statistics(V, *metro.run(stop, every=max(1, int(round(1e-3 / h)))), t_from)


def cases(quick):
    if quick:
        return [("15 km/h class 5", dict(kmh=15, stop=0.5, t_from=0.1))]
    return [("15 km/h class 5", dict(kmh=15, stop=2.0, t_from=0.5)),
            ("50 km/h class 5", dict(kmh=50, stop=3.0, t_from=1.0)),
            ("90 km/h class 5", dict(kmh=90, stop=2.0, t_from=0.5)),
            ("90 km/h perfect rails, 12 mm", dict(kmh=90, stop=2.0, t_from=0.5, track_class=None, offset=0.012)),
            # the known limit (docs/coupling.md): impulsive start, full sliding over the first 30 ms
            ("15 km/h perfect rails, 12 mm", dict(kmh=15, stop=0.4, t_from=0.1, track_class=None, offset=0.012))]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    only = argv[argv.index("--only") + 1] if "--only" in argv else ""
    order = argv[argv.index("--order") + 1] if "--order" in argv else "jacobi"
    folder = Path(tempfile.mkdtemp(prefix="user_laws_"))
    write_user_laws(folder)
    print("| case | law | J | " + " | ".join(STATS) + " | hf 1 ms | hf ref |")
    print("|" + "---|" * (len(STATS) + 5))
    for label, kw in [c for c in cases(quick) if only in c[0]]:
        for law in ("sat", "cubic"):
            ref = run(f"{law}-secant", h=5e-5, folder=folder, order=order, **kw)
            values = " | ".join(f"{ref[s]:.4g}" for s in STATS)
            print(f"| {label} | {law} | secant, 0.05 ms (reference) | {values} | | {ref['hf_psi_dot']:.2g} |", flush=True)
            for scheme in ("tangent", "secant"):
                r = run(f"{law}-{scheme}", h=1e-3, folder=folder, order=order, **kw)
                dev = " | ".join(f"{100 * (r[s] - ref[s]) / abs(ref[s]):+.2f} %" for s in STATS)
                print(f"| {label} | {law} | {scheme} | {dev} | {r['hf_psi_dot']:.2g} | {ref['hf_psi_dot']:.2g} |",
                      flush=True)


if __name__ == "__main__":
    main()
