"""The step controller of the adaptive algorithm (issue 10 s. 5, issue 16 s. 2).

A step-period oscillation: a mass on a saturating damper (force ``-clip(c v, +-F_max)``,
time constant m/c = 1 ms) coupled at 10 ms. The exact solution decays to rest by 0.2 s;
fixed-step co-simulation falls into a limit cycle of 2 (Gauss-Seidel) or 6 (Jacobi) macro
steps with a force that reverses every step or two. The adaptive algorithm, with its output
grid equal to the step (where the former controller could never check a step), must see it:
reject, shrink and end at rest.
"""
import numpy as np
import pytest

from master_fakes import Recorder, Var

from cosim.errors import ConfigurationError
from cosim.master import CoSystem, Execution, GaussSeidel, Jacobi, StepDoubling
from cosim.master.ssp import Connection

M, C, F_MAX, V0, H = 1.0, 1000.0, 5.0, 1.0, 0.01


class Element:
    """In-memory slave: ``mass`` (v' = F/m, exact over a held force) or ``damper`` (feedthrough)."""

    can_get_set_state = True

    def __init__(self, kind):
        self.name, self.kind, self.time = kind, kind, 0.0
        if kind == "mass":
            self.variables = {"F": Var("F", "input", unit="N"), "v": Var("v", "output", unit="m/s")}
        else:
            self.variables = {"v": Var("v", "input", unit="m/s"), "F": Var("F", "output", unit="N")}
        self.v, self.F = V0, 0.0          # mass state / damper input ; held force / damper output

    def variable(self, name):
        return self.variables[name]

    def has_feedthrough(self, name):
        return self.kind == "damper"

    def block(self, names):
        slave = self

        class _B:
            n = len(names)

            def get(self):
                return np.array([slave.v if slave.kind == "mass" else -np.clip(C * slave.v, -F_MAX, F_MAX)])

            def set(self, values):
                if slave.kind == "mass":
                    slave.F = float(values[0])
                else:
                    slave.v = float(values[0])
        return _B()

    def do_step(self, t, h):
        if self.kind == "mass":
            self.v += h * self.F / M
        self.time = t + h

    def get_state(self):
        return (self.v, self.F)

    def set_state(self, s, t):
        (self.v, self.F), self.time = s, t

    def free_state(self, s):
        pass

    def instantiate(self, t0):
        pass

    def enter_initialization(self):
        pass

    def exit_initialization(self):
        pass

    def free(self):
        pass


def mass_and_saturating_damper():
    conns = [Connection("mass", "v", "damper", "v"), Connection("damper", "F", "mass", "F")]
    return CoSystem({"mass": Element("mass"), "damper": Element("damper")}, conns)


def _run(algo, stop=0.4):
    return Execution(mass_and_saturating_damper(), algo, step=H, output_interval=H).run(stop)


@pytest.mark.parametrize("algo,period", [(Jacobi(), 6), (GaussSeidel(), 2)])
def test_fixed_steps_fall_into_a_step_period_cycle(algo, period):
    v = _run(algo, stop=0.8).table["mass.v"][-12:]
    assert np.max(np.abs(v)) > 0.01                       # far from the exact rest (|v| < 1e-30)
    assert np.allclose(v[period:], v[:-period], atol=1e-6)    # periodic with `period` steps
    assert not np.allclose(v[1:], v[:-1], atol=1e-3)          # and not constant


def test_adaptive_sees_the_step_period_cycle_and_shrinks():
    algo = StepDoubling(Jacobi(), rtol=1e-3, atol=1e-6)
    res = _run(algo)
    assert res.info["rejected"] > 0 and res.info["smallest_step_s"] < H / 4
    v = res.table["mass.v"]
    # the exact solution: constant deceleration F_max/m until c v = F_max (t = 0.195 s), then
    # an exponential with m/c = 1 ms: at rest to 1e-6 m/s by 0.3 s
    t = res.table["time"]
    assert np.max(np.abs(v[t >= 0.3])) < 1e-4
    assert v[t == pytest.approx(0.1)] == pytest.approx(V0 - F_MAX / M * 0.1, abs=0.02)


def test_controller_bounds_growth_shrink_and_rejections_at_one_point():
    algo = StepDoubling(Jacobi(), rtol=1e-3, atol=1e-6)
    log, trial = [], algo._trial

    def logged(system, t, k, u):
        err = trial(system, t, k, u)
        log.append((t, k, err))
        return err
    algo._trial = logged
    _run(algo)
    assert log and any(e > 1 for _, _, e in log)
    per_point = {}
    for t, k, e in log:
        per_point.setdefault(round(t, 12), []).append(e > 1)
    assert max(sum(r) for r in per_point.values()) <= 2          # no repeated rejection at a point
    for (t1, k1, e1), (t2, k2, e2) in zip(log, log[1:]):
        if e1 > 1 and t2 == t1:
            assert 0.2 * k1 - 1 <= k2 < k1                        # bounded shrink
        if e1 <= 1:
            assert k2 <= 2 * k1                                   # bounded growth


def test_adaptive_options_are_checked():
    with pytest.raises(ConfigurationError, match="refine=11.*0 <= refine <= 10"):
        StepDoubling(refine=11)
    with pytest.raises(ConfigurationError, match="shrink_min=1.*0 < shrink_min < 1"):
        StepDoubling(shrink_min=1)


def test_counts_are_reported_in_the_run_info():
    res = _run(StepDoubling(Jacobi()), stop=0.1)
    assert {"accepted", "rejected", "min_steps", "smallest_step_s", "largest_step_s"} <= set(res.info)
    assert res.info["accepted"] + res.info["min_steps"] > 0
