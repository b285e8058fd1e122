"""Master algorithms on small in-memory slaves: a two-mass oscillator against its analytic solution."""
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg

from cosim.errors import ConfigurationError, DivergenceError, SimulationError
from cosim.master import CoSystem, Execution, GaussSeidel, Jacobi, StepDoubling
from cosim.master.ssp import Connection

M1, M2, K1, K12, C12 = 1.0, 2.0, 400.0, 100.0, 0.5
X0 = np.array([0.01, 0.0, 0.0, 0.0])  # x1, v1, x2, v2


@dataclass
class Var:
    name: str
    causality: str
    type: str = "Real"
    unit: str = "m"
    variability: str = "continuous"


class Block:
    def __init__(self, slave, names):
        self.slave, self.names, self.n = slave, list(names), len(names)

    def get(self):
        self.slave.refresh()
        return np.array([self.slave.values[n] for n in self.names])

    def set(self, values):
        for n, v in zip(self.names, values):
            self.slave.values[n] = float(v)


class PySlave:
    """In-memory slave with the FMUSlave interface: one linear ODE x' = A x + B u, y = C x + D u."""

    can_get_set_state = True

    def __init__(self, name, A, B, C, D, x0, inputs, outputs, units=None, fail_at=None):
        self.name, self.A, self.B, self.C, self.D = name, A, B, C, D
        self.x = np.array(x0, float)
        self.inputs, self.outputs = inputs, outputs
        units = units or {}
        self.vars = {n: Var(n, "input", unit=units.get(n, "m")) for n in inputs}
        self.vars.update({n: Var(n, "output", unit=units.get(n, "m")) for n in outputs})
        self.values = {n: 0.0 for n in self.vars}
        self.fail_at, self.freed, self.time = fail_at, False, 0.0
        self.refresh()

    def variable(self, name):
        if name not in self.vars:
            raise ConfigurationError(f"component '{self.name}' has no variable '{name}'")
        return self.vars[name]

    def has_feedthrough(self, name):
        return bool(np.any(self.D[:, self.inputs.index(name)])) if name in self.inputs else False

    def block(self, names):
        return Block(self, names)

    def u(self):
        return np.array([self.values[n] for n in self.inputs])

    def refresh(self):
        y = self.C @ self.x + self.D @ self.u()
        for n, v in zip(self.outputs, y):
            self.values[n] = v

    def do_step(self, t, h):
        if self.fail_at is not None and t >= self.fail_at:
            raise SimulationError(self.name, t, "fmi2DoStep", "status Error")
        n = self.A.shape[0]
        big = np.zeros((n + len(self.inputs),) * 2)
        big[:n, :n], big[:n, n:] = self.A * h, self.B * h
        E = scipy.linalg.expm(big)
        self.x = E[:n, :n] @ self.x + E[:n, n:] @ self.u()
        self.time = t + h
        self.refresh()

    def get_state(self):
        return (self.x.copy(), dict(self.values))

    def set_state(self, s, t):
        self.x, self.values = s[0].copy(), dict(s[1])

    def free_state(self, s):
        pass

    def instantiate(self, t0):
        pass

    def set_start(self, name, value):
        self.values[name] = value

    def enter_initialization(self):
        self.refresh()

    def exit_initialization(self):
        self.refresh()

    def free(self):
        self.freed = True


def two_mass(fail_at=None):
    # slave A: mass 1 on spring K1, input coupling force F, outputs x1, v1
    a = PySlave("mass1", np.array([[0, 1], [-K1 / M1, 0]]), np.array([[0], [1 / M1]]), np.eye(2), np.zeros((2, 1)),
                X0[:2], ["F"], ["x1", "v1"], units={"F": "N", "v1": "m/s"})
    # slave B: mass 2 with the coupling spring/damper; inputs x1, v1; outputs F on mass 1 (feedthrough)
    Ab = np.array([[0, 1], [-K12 / M2, -C12 / M2]])
    Bb = np.array([[0, 0], [K12 / M2, C12 / M2]])
    Cb = np.array([[K12, C12]])
    Db = np.array([[-K12, -C12]])
    b = PySlave("mass2", Ab, Bb, Cb, Db, X0[2:], ["x1", "v1"], ["F"], units={"F": "N", "v1": "m/s"}, fail_at=fail_at)
    conns = [Connection("mass1", "x1", "mass2", "x1"), Connection("mass1", "v1", "mass2", "v1"),
             Connection("mass2", "F", "mass1", "F")]
    return CoSystem({"mass1": a, "mass2": b}, conns)


def analytic(t):
    A = np.array([[0, 1, 0, 0], [-(K1 + K12) / M1, -C12 / M1, K12 / M1, C12 / M1],
                  [0, 0, 0, 1], [K12 / M2, C12 / M2, -K12 / M2, -C12 / M2]])
    return np.array([scipy.linalg.expm(A * ti) @ X0 for ti in t])


def error(algorithm, h, stop=1.0):
    res = Execution(two_mass(), algorithm, step=h, output_interval=0.01).run(stop)
    ref = analytic(res.table["time"])
    return np.max(np.abs(res.table["mass1.x1"] - ref[:, 0])) / np.max(np.abs(ref[:, 0])), res


@pytest.mark.parametrize("algo", [Jacobi, GaussSeidel])
def test_fixed_step_algorithms_converge_at_first_order(algo):
    e = [error(algo(), h)[0] for h in (2e-3, 1e-3, 5e-4)]
    assert e[2] < 0.05
    ratios = [e[0] / e[1], e[1] / e[2]]
    assert all(1.6 < r < 2.5 for r in ratios), (e, ratios)


def test_time_grid_is_exact_multiples():
    _, res = error(Jacobi(), 1e-3, stop=0.3)
    t = res.table["time"]
    assert np.array_equal(t, np.arange(len(t)) * 0.01) or np.allclose(t, np.arange(len(t)) * 0.01, atol=0, rtol=1e-15)
    assert res.steps == 300 and res.final_time == pytest.approx(0.3, abs=0)


def test_gauss_seidel_order_follows_feedthrough():
    sysm = two_mass()
    assert sysm.evaluation_order() == ["mass1", "mass2"]   # mass2's F depends directly on x1


def test_adaptive_meets_its_tolerance_and_rolls_back():
    algo = StepDoubling(Jacobi(), rtol=3e-3, atol=1e-6, h_max_factor=32)
    e, res = error(algo, 1e-4, stop=0.3)
    assert e < 5e-3
    assert algo.accepted > 0 and res.info["accepted"] == algo.accepted
    loose = StepDoubling(Jacobi(), rtol=3e-2, atol=1e-5, h_max_factor=32)
    e2, res2 = error(loose, 1e-4, stop=0.3)
    assert e2 > 3 * e and loose.accepted < algo.accepted / 3   # a looser tolerance takes bigger steps


def test_failure_frees_everything_keeps_results_and_names_instance_time_call(tmp_path):
    sysm = two_mass(fail_at=0.25)
    csv = tmp_path / "partial.csv"
    with pytest.raises(SimulationError) as exc:
        Execution(sysm, Jacobi(), step=1e-3, output_interval=0.01).run(1.0, partial_csv=csv)
    assert exc.value.instance == "mass2" and exc.value.call == "fmi2DoStep"
    assert exc.value.time == pytest.approx(0.25, abs=1e-3)
    assert all(s.freed for s in sysm.slaves.values())
    from cosim.results import Table
    part = Table.from_csv(csv)
    assert 20 <= len(part) <= 27 and part.meta["status"] == "failed"


def test_divergence_names_the_signal():
    # a macro step far beyond the coupling's stability limit blows up
    with pytest.raises(DivergenceError, match=r"output 'mass\d\.\w+'.*reduce the macro step"):
        Execution(two_mass(), Jacobi(), step=0.2, divergence_bound=1.0).run(200.0)


def test_bad_connections_are_refused_before_instantiation():
    s = two_mass()
    slaves = s.slaves
    with pytest.raises(ConfigurationError, match="unknown component 'nope'"):
        CoSystem(slaves, [Connection("nope", "x1", "mass2", "x1")])
    with pytest.raises(ConfigurationError, match="has no variable 'x9'"):
        CoSystem(slaves, [Connection("mass1", "x9", "mass2", "x1")])
    with pytest.raises(ConfigurationError, match="not an output"):
        CoSystem(slaves, [Connection("mass2", "x1", "mass1", "F")])
    with pytest.raises(ConfigurationError, match="unit mismatch 'm' -> 'N'"):
        CoSystem(slaves, [Connection("mass1", "x1", "mass1", "F")])
    with pytest.raises(ConfigurationError, match="already driven"):
        CoSystem(slaves, [Connection("mass1", "x1", "mass2", "x1"), Connection("mass1", "x1", "mass2", "x1")])


def test_algebraic_loop_is_reported():
    # two pure feed-through gains in a loop
    g1 = PySlave("g1", np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1)), [0], ["u"], ["y"])
    g2 = PySlave("g2", np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1)), [0], ["u"], ["y"])
    s = CoSystem({"g1": g1, "g2": g2}, [Connection("g1", "y", "g2", "u"), Connection("g2", "y", "g1", "u")])
    with pytest.raises(ConfigurationError, match="algebraic loop.*g1 -> g2 -> g1|algebraic loop.*g2 -> g1 -> g2"):
        s.evaluation_order()
