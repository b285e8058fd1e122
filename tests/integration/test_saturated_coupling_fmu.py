"""The in-process metro (tests/unit/metro_jacobi.py) is the FMU system, step for step.

The step-convergence tests of the saturating coupling (tests/unit/test_saturated_coupling.py)
run the FMUs' physics objects in-process, under the Jacobi master's data flow, because the
0.1 ms references would take minutes through FMI. Here one short run of the real
MetroVehicle.ssp with SaturatedContact.fmu (15 km/h, class 5, seed 1, 1 ms, 0.2 s, where the
creep is stiffest and saturating) must agree with the in-process run of the same case: to
1.4e-4 NRMSE (measured), not to rounding, since the bogie FMU takes its packed path and the
saturated run amplifies differences of rounding (docs/results.md: 1e-13 -> 1.7e-6 in 0.1 s);
the step-convergence tests judge differences of 2 %.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from cosim.runner import RunOptions, run

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))
from metro_jacobi import JacobiMetro, law_contacts  # noqa: E402

KMH, STOP = 15.0, 0.2


def test_in_process_metro_reproduces_the_fmu_system(dist):
    fmu, _ = run(RunOptions(ssp=dist / "MetroVehicle.ssp", contact="saturated", speed_kmh=KMH, stop=STOP,
                            track_class=5, seed=1))
    V = KMH / 3.6
    t, ay, W, _ = JacobiMetro(V, 1e-3, law_contacts("saturated", V), track_class=5, seed=1).run(STOP)
    np.testing.assert_allclose(t, fmu["time"], atol=1e-12)
    signals, errors = {"carbody.y_ddot": ay}, {}
    for k in range(4):
        signals[f"wheelset{k + 1}.y"] = W[:, k, 0]
        signals[f"wheelset{k + 1}.psi_dot"] = W[:, k, 7]
    for name, mine in signals.items():
        ref = fmu[name]
        err = np.sqrt(np.mean((mine - ref) ** 2) / np.mean(ref ** 2))
        errors[name] = err
    assert max(errors.values()) < 1e-3, errors       # measured: max 1.4e-4 (psi_dot)
