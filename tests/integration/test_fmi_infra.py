"""FMI infrastructure: ArraySlave, modelDescription completion, build, SSP.

A toy mass-spring-damper written with ArraySlave is built once into a temporary folder
(bundling the ``cosim`` package, as our real FMUs do) and exercised through FMPy and libcosim.
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

import cosim
from cosim.fmi import units
from cosim.fmi.build import BuildError, build_fmu, slave_ports
from cosim.fmi.model_description import complete_model_description
from cosim.fmi.ports import Port, PortError, check_ports, jacobian_ports, vector_ports
from cosim.fmi.ssp import SSPError, read_ssd, write_ssp

COSIM_DIR = Path(cosim.__file__).parent

# m x'' + c x' + k x = F, advanced exactly for a force held over the step (zero-order hold),
# so that the FMU's samples must match the analytic solutions to rounding.
TOY_SOURCE = textwrap.dedent('''
    """Toy mass-spring-damper for the FMI infrastructure tests."""
    import math

    import numpy as np
    from scipy.linalg import expm

    from cosim.fmi.ports import Port
    from cosim.fmi.slave import ArraySlave


    class ToyMassSpringDamper(ArraySlave):
        """m x'' + c x' + k x = F with exact zero-order-hold steps."""

        description = "Toy mass-spring-damper"
        PORTS = [
            Port("F", "input", "N", "force on the mass"),
            Port("mass.x", "output", "m", "position", start=0.0, depends_on=[]),
            Port("mass.x_dot", "output", "m/s", "velocity", start=0.0, depends_on=[]),
            Port("mass.x_ddot", "output", "m/s2", "acceleration (feedthrough of F)",
                 depends_on=["F"]),
            Port("spring.F", "output", "N", "spring force on the ground, k x", depends_on=[]),
            Port("m", "parameter", "kg", "mass", start=1.0),
            Port("k", "parameter", "N/m", "stiffness", start=100.0),
            Port("c", "parameter", "N s/m", "damping", start=0.0),
            Port("x0", "parameter", "m", "initial position", start=0.0),
            Port("n_sub", "parameter", type="Integer", description="substeps", start=1),
            Port("omega_n", "calculatedParameter", "rad/s", "undamped natural frequency"),
        ]
        PARAM_RANGES = {
            "m": (1e-9, math.inf, "m > 0 kg"),
            "k": (0.0, math.inf, "k >= 0 N/m"),
            "c": (0.0, math.inf, "c >= 0 N s/m"),
            "n_sub": (1, 100, "1 <= n_sub <= 100"),
        }

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.s = np.zeros(2)          # integrator state, kept outside the port array
            self.state_attrs = ["s"]
            self._cache = {}              # discretisations by step size: not state
            self.i_state = self.indices(["mass.x", "mass.x_dot"])
            self.i_F = self.index["F"]
            self.i_a = self.index["mass.x_ddot"]
            self.i_spring = self.index["spring.F"]

        def setup(self):
            m, k, c = (self.get(n) for n in ("m", "k", "c"))
            self.A = np.array([[0.0, 1.0], [-k / m, -c / m]])
            self.B = np.array([0.0, 1.0 / m])
            self.s[:] = [self.get("x0"), 0.0]
            self.set("omega_n", math.sqrt(k / m))
            self._write_states()

        def _write_states(self):
            self.values[self.i_state] = self.s
            self.values[self.i_spring] = self.get("k") * self.s[0]

        def _discrete(self, h):
            if h not in self._cache:
                M = np.zeros((3, 3))
                M[:2, :2], M[:2, 2] = self.A, self.B
                E = expm(M * h)
                self._cache[h] = (E[:2, :2], E[:2, 2])
            return self._cache[h]

        def step(self, t, h):
            n = self.get("n_sub")
            Ad, Bd = self._discrete(h / n)
            F = self.values[self.i_F]
            for _ in range(n):
                self.s = Ad @ self.s + Bd * F
            self._write_states()

        def compute_outputs(self):
            self.values[self.i_a] = self.A[1] @ self.s + self.B[1] * self.values[self.i_F]
''')

OUTPUTS = ["mass.x", "mass.x_dot", "mass.x_ddot", "spring.F"]
H = 2.0 ** -10  # binary step: event times such as 0.5 s fall exactly on steps


@pytest.fixture(scope="module")
def toy_source(tmp_path_factory) -> Path:
    # A module name of its own: pythonfmu and in-process FMUs look slaves up by module name.
    source = tmp_path_factory.mktemp("toy_src") / "toy_msd_infra.py"
    source.write_text(TOY_SOURCE)
    return source


@pytest.fixture(scope="module")
def toy_fmu(toy_source, tmp_path_factory) -> Path:
    return build_fmu(toy_source, tmp_path_factory.mktemp("toy_fmu"), bundle=[COSIM_DIR])


@pytest.fixture(scope="module")
def md(toy_fmu):
    return read_model_description(str(toy_fmu))


@pytest.fixture()
def slave(toy_fmu, md, tmp_path):
    """An initialised FMU2Slave of the toy, freed afterwards."""
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(toy_fmu), str(tmp_path / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="toy")
    fmu.instantiate(loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    yield fmu
    fmu.terminate()
    fmu.freeInstance()


def _vr(md, *names):
    refs = {v.name: v.valueReference for v in md.modelVariables}
    return [refs[n] for n in names]


# --------------------------------------------------------------------------- units and ports
@pytest.mark.parametrize("unit, expected", [
    ("N m s/rad", {"kg": 1, "m": 2, "s": -1, "rad": -1}),
    ("kg m2", {"kg": 1, "m": 2}),
    ("m/s2", {"m": 1, "s": -2}),
    ("1/s", {"s": -1}),
    ("N/m", {"kg": 1, "s": -2}),
    ("Pa", {"kg": 1, "m": -1, "s": -2}),
    ("1", {}),
])
def test_unit_exponents(unit, expected):
    assert units.base_exponents(unit) == expected


def test_bad_units_and_ports_are_refused():
    for bad in ("furlong", "N/m/s", "/s", "mm"):
        with pytest.raises(units.UnitError):
            units.base_exponents(bad)
    with pytest.raises(PortError):
        Port("p", "parameter", "kg")  # a parameter needs a start value
    with pytest.raises(PortError):
        Port("y", "output", "m", start=1.0, initial="calculated")
    with pytest.raises(PortError):
        check_ports([Port("u", "input"), Port("y", "output", depends_on=["v"])])


def test_jacobian_and_vector_helpers():
    jac = jacobian_ports("contact.", [("Fy", "N"), ("Mz", "N m")],
                         [("y", "m"), ("psi", "rad"), ("psi_dot", "rad/s")])
    got = {p.name: p.unit for p in jac}
    assert got == {"contact.J_Fy_y": "N/m", "contact.J_Fy_psi": "N/rad",
                   "contact.J_Fy_psi_dot": "N s/rad", "contact.J_Mz_y": "N",
                   "contact.J_Mz_psi": "N m/rad", "contact.J_Mz_psi_dot": "N m s/rad"}
    assert all(p.causality == "output" and p.depends_on == "all" for p in jac)
    vec = vector_ports("wheelset.", ["y", "psi"], "input", ["m", "rad"], "wheelset {name}")
    assert [(p.name, p.unit, p.start, p.description) for p in vec] == [
        ("wheelset.y", "m", 0.0, "wheelset y"), ("wheelset.psi", "rad", 0.0, "wheelset psi")]


# --------------------------------------------------------------------------- modelDescription
def test_validate_fmu_reports_no_problem(toy_fmu):
    assert validate_fmu(str(toy_fmu)) == []


def test_units_dependencies_and_initial_unknowns_in_xml(toy_fmu, md):
    root = ET.fromstring(zipfile.ZipFile(toy_fmu).read("modelDescription.xml"))
    base = {u.get("name"): u.find("BaseUnit").attrib for u in root.iter("Unit")}
    assert base["N s/m"] == {"kg": "1", "s": "-1"}
    assert base["rad/s"] == {"s": "-1", "rad": "1"}
    for v in md.modelVariables:
        assert v.description
        if v.type == "Real":
            assert v.unit, v.name
    index = {v.name: i + 1 for i, v in enumerate(md.modelVariables)}
    outputs = {u.get("index"): u.get("dependencies") for u in root.find("ModelStructure/Outputs")}
    assert outputs[str(index["mass.x"])] == ""
    assert outputs[str(index["mass.x_ddot"])] == str(index["F"])
    initial = {int(u.get("index")) for u in root.find("ModelStructure/InitialUnknowns")}
    assert initial == {index["mass.x_ddot"], index["spring.F"], index["omega_n"]}
    cs = root.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUstate"] == "true" and cs["canSerializeFMUstate"] == "true"


def test_completion_is_idempotent(toy_source, toy_fmu, tmp_path):
    copy = tmp_path / "copy.fmu"
    copy.write_bytes(toy_fmu.read_bytes())
    ports, has_state = slave_ports(toy_source, [COSIM_DIR])
    assert has_state
    complete_model_description(copy, ports)
    assert validate_fmu(str(copy)) == []
    assert read_model_description(str(copy)).modelVariables[0].unit == "N"


# --------------------------------------------------------------------------- simulation
def test_step_force_gives_analytic_response(toy_fmu):
    """Undamped mass, force stepping from 0 to 2 N at 0.5 s: x = F/k (1 - cos w (t - 0.5))."""
    F, k, m = 2.0, 100.0, 1.0
    signal = np.array([(0.0, 0.0), (0.5, 0.0), (0.5, F), (1.5, F)],
                      dtype=[("time", float), ("F", float)])
    res = simulate_fmu(str(toy_fmu), stop_time=1.5, output_interval=H, input=signal,
                       output=OUTPUTS)
    t, w = res["time"], math.sqrt(k / m)
    tau = np.clip(t - 0.5, 0.0, None)
    forced = t > 0.5  # the sample at 0.5 s is recorded before the new input is applied
    np.testing.assert_allclose(res["mass.x"], F / k * (1 - np.cos(w * tau)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(res["mass.x_dot"], F / k * w * np.sin(w * tau), rtol=0, atol=1e-9)
    # Feedthrough: the acceleration sees the force of the same instant.
    np.testing.assert_allclose(res["mass.x_ddot"][forced], F / m * np.cos(w * tau[forced]),
                               rtol=0, atol=1e-6)


def test_damped_free_vibration_and_static_deflection(toy_fmu):
    """x0 = 1 cm, zeta = 0.1, constant 3 N: x = F/k + (x0 - F/k) e^(-zeta w t) (cos + ...)."""
    m, k, c, x0, F = 1.0, 100.0, 2.0, 0.01, 3.0
    signal = np.array([(0.0, F), (3.0, F)], dtype=[("time", float), ("F", float)])
    res = simulate_fmu(str(toy_fmu), stop_time=3.0, output_interval=H, input=signal,
                       start_values={"c": c, "x0": x0, "n_sub": 4}, output=["mass.x"])
    w = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = w * math.sqrt(1 - zeta ** 2)
    t = res["time"]
    x = F / k + (x0 - F / k) * np.exp(-zeta * w * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    np.testing.assert_allclose(res["mass.x"], x, rtol=0, atol=1e-9)
    assert abs(res["mass.x"][-1] - F / k) < 2e-4  # settling towards the static deflection


def test_feedthrough_output_refreshes_without_step(slave, md):
    F, a, x0 = _vr(md, "F", "mass.x_ddot", "x0")
    slave.setReal([x0], [0.02])
    slave.exitInitializationMode()
    for force in (5.0, -3.0):
        slave.setReal([F], [force])
        assert slave.getReal([a]) == [force - 100.0 * 0.02]


def test_fmu_state_restores_bit_identically(slave, md):
    F, c, x0 = _vr(md, "F", "c", "x0")
    outs = _vr(md, *OUTPUTS)
    slave.setReal([c, x0], [0.3, 0.01])
    slave.exitInitializationMode()
    t = 0.0
    for _ in range(10):
        slave.setReal([F], [math.sin(t)])
        slave.doStep(t, H)
        t += H

    def run(t0):
        rows = []
        for i in range(20):
            slave.setReal([F], [math.sin(7 * (t0 + i * H)) + 1.0])
            slave.doStep(t0 + i * H, H)
            rows.append(slave.getReal(outs))
        return np.array(rows)

    state = slave.getFMUstate()
    blob = slave.serializeFMUstate(state)
    first = run(t)
    slave.setFMUstate(state)
    again = run(t)
    slave.setFMUstate(state)  # the same snapshot twice: it must not have been consumed
    third = run(t)
    restored = slave.deSerializeFMUstate(blob)
    slave.setFMUstate(restored)
    from_bytes = run(t)
    slave.freeFMUstate(state)
    slave.freeFMUstate(restored)
    assert np.array_equal(first, again)
    assert np.array_equal(first, third)
    assert np.array_equal(first, from_bytes)
    assert np.abs(first).max() > 0


@pytest.mark.parametrize("name, value, text", [("m", -1.0, "m > 0 kg"),
                                               ("n_sub", 0, "1 <= n_sub <= 100")])
def test_invalid_parameter_fails_and_logs(toy_fmu, name, value, text):
    messages = []

    def logger(env, instance, status, category, message):
        messages.append(message.decode())

    with pytest.raises(FMICallException) as info:
        simulate_fmu(str(toy_fmu), stop_time=0.01, start_values={name: value},
                     debug_logging=True, logger=logger)
    # pythonfmu 0.7 maps every Python exception to fmi2Fatal (4): fmi2Error or worse.
    assert info.value.status >= 3
    assert "ExitInitializationMode" in str(info.value)
    hits = [m for m in messages if f"'{name}'" in m and repr(value) in m and text in m]
    assert hits, messages


def test_python_level_contract(tmp_path):
    """The slave class itself (no C layer): settability and vectorised access."""
    source = tmp_path / "toy_msd_direct.py"
    source.write_text(TOY_SOURCE)
    sys.path.insert(0, str(tmp_path))
    try:
        import toy_msd_direct
    finally:
        sys.path.remove(str(tmp_path))
    toy = toy_msd_direct.ToyMassSpringDamper(instance_name="direct")
    vr = {p.name: i for i, p in enumerate(toy.ports)}
    from cosim.fmi.slave import SlaveError
    with pytest.raises(SlaveError):
        toy.set_real([vr["mass.x_ddot"]], [1.0])
    with pytest.raises(SlaveError):
        toy.get_real([vr["n_sub"]])
    toy.set_real([vr["k"], vr["x0"]], [400.0, 0.5])
    toy.exit_initialization_mode()
    assert toy.get_real([vr["omega_n"], vr["spring.F"]]) == [20.0, 200.0]
    with pytest.raises(SlaveError):  # fixed parameter after initialisation
        toy.set_real([vr["k"]], [1.0])
    assert toy.get_integer([vr["n_sub"]]) == [1]


def test_bundled_cosim_is_private_in_a_fresh_process(toy_fmu):
    """The FMU runs its own copy of cosim under a private name: the host's sys.modules never
    gets a 'cosim' (issue 10), and the FMU's modules come from its extraction folder."""
    # os._exit: pythonfmu 0.7.0 can corrupt the heap at interpreter teardown (about every other
    # fresh process here); this test is about which cosim the FMU imports, not about the exit
    code = ("import os, sys; from fmpy import simulate_fmu; "
            f"r = simulate_fmu({str(toy_fmu)!r}, stop_time=0.01); "
            "print('cosim' in sys.modules, len(r), flush=True); os._exit(0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "False", out.stdout
    with zipfile.ZipFile(toy_fmu) as zf:
        names = zf.namelist()
    assert not any(n.startswith("resources/cosim/") or n.startswith("resources/pythonfmu/") for n in names)
    assert any(n.endswith("/cosim/fmi/slave.py") and n.startswith("resources/_railcosim_") for n in names)


def test_build_errors(tmp_path, monkeypatch):
    with pytest.raises(BuildError, match="does not exist"):
        build_fmu(tmp_path / "missing.py", tmp_path)
    (tmp_path / "slave.txt").write_text("")
    with pytest.raises(BuildError, match="not a .py"):
        build_fmu(tmp_path / "slave.txt", tmp_path)
    (tmp_path / "ok.py").write_text(TOY_SOURCE)
    with pytest.raises(BuildError, match="bundle item"):
        build_fmu(tmp_path / "ok.py", tmp_path, bundle=[tmp_path / "nope"])
    monkeypatch.setitem(sys.modules, "pythonfmu.builder", None)  # import now fails
    with pytest.raises(BuildError, match="pythonfmu is not installed"):
        build_fmu(tmp_path / "ok.py", tmp_path)


# --------------------------------------------------------------------------- SSP
@pytest.fixture(scope="module")
def ssp(toy_fmu, tmp_path_factory) -> Path:
    """Two toys: the front spring force drives the rear mass."""
    return write_ssp(tmp_path_factory.mktemp("ssp") / "Toys.ssp", "Toys",
                     [("front", toy_fmu), ("rear", toy_fmu)],
                     [("front", "spring.F", "rear", "F")],
                     parameter_bindings={"front": {"x0": 0.01, "k": 400.0},
                                         "rear": {"m": 2.0, "n_sub": 2}},
                     default_experiment={"start_time": 0.0, "stop_time": 1.0,
                                         "step_size": 1e-3})


def test_ssp_is_read_by_fmpy_and_by_us(ssp):
    from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd
    ssd = fmpy_read_ssd(str(ssp), validate=True)  # schema-validating
    comps = {c.name: c for c in ssd.system.elements}
    assert set(comps) == {"front", "rear"}
    assert comps["front"].source == "resources/ToyMassSpringDamper.fmu"
    kinds = {c.name: c.kind for c in comps["rear"].connectors}
    assert kinds["F"] == "input" and kinds["spring.F"] == "output" and kinds["m"] == "parameter"
    assert kinds["omega_n"] == "calculatedParameter"
    assert [(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in ssd.system.connections] == [("front", "spring.F", "rear", "F")]
    values = {p.name: p.value for p in comps["front"].parameterBindings[0].parameterValues[0].parameters}
    assert values == {"x0": "0.01", "k": "400.0"}
    assert {u.name for u in ssd.units} >= {"N", "N/m", "rad/s"}
    ours = read_ssd(ssp)
    assert ours["components"] == [("front", "resources/ToyMassSpringDamper.fmu"),
                                  ("rear", "resources/ToyMassSpringDamper.fmu")]
    assert ours["bindings"]["rear"] == {"m": 2.0, "n_sub": 2}
    assert ours["default_experiment"] == {"start_time": 0.0, "stop_time": 1.0, "step_size": 1e-3}
    assert zipfile.ZipFile(ssp).namelist() == ["SystemStructure.ssd", "resources/Toys.ssv",
                                               "resources/ToyMassSpringDamper.fmu"]
    # the same bindings, qualified, for FMPy's simulate_ssp(parameter_set=...)
    from fmpy.ssp.ssd import read_ssv
    qualified = {p.name: p.value for p in read_ssv(str(ssp), resource="resources/Toys.ssv").parameters}
    assert qualified == {"front.x0": "0.01", "front.k": "400.0", "rear.m": "2.0", "rear.n_sub": "2"}


def test_ssp_runs_in_libcosim(ssp, md):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.WARNING)  # its debug log is several lines per call
    execution = CosimExecution.from_ssp_file(str(ssp))  # step size from our OSP annotation
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    front = execution.slave_index_from_instance_name("front")
    rear = execution.slave_index_from_instance_name("rear")
    x, spring, F, m = _vr(md, "mass.x", "spring.F", "F", "m")
    spring_history = []
    for _ in range(10):
        assert execution.step()
        spring_history.append(observer.last_real_values(front, [spring])[0])
    t = 10 * 1e-3
    x_front = observer.last_real_values(front, [x])[0]
    assert x_front == pytest.approx(0.01 * math.cos(20.0 * t), abs=1e-9)  # x0, k bound
    assert observer.last_real_values(rear, [m]) == [2.0]
    # libcosim hands the rear mass the front output of the previous communication point.
    assert observer.last_real_values(rear, [F])[0] == spring_history[-2]
    assert observer.last_real_values(rear, [x])[0] > 0.0


def test_ssp_refuses_bad_connections(toy_fmu, tmp_path):
    with pytest.raises(SSPError, match="unit"):
        write_ssp(tmp_path / "bad.ssp", "Bad", [("a", toy_fmu), ("b", toy_fmu)],
                  [("a", "mass.x", "b", "F")])
    with pytest.raises(SSPError, match="no connector"):
        write_ssp(tmp_path / "bad.ssp", "Bad", [("a", toy_fmu), ("b", toy_fmu)],
                  [("a", "nope", "b", "F")])
    with pytest.raises(SSPError, match="not a parameter"):
        write_ssp(tmp_path / "bad.ssp", "Bad", [("a", toy_fmu)],
                  parameter_bindings={"a": {"mass.x": 1.0}})


def test_tunable_parameter_is_checked_before_the_next_step():
    """Python level: a tunable parameter set after initialisation is re-validated, then tune()."""
    from cosim.errors import ParameterError
    from cosim.fmi.slave import ArraySlave

    class Gain(ArraySlave):
        PORTS = [Port("u", "input", "m"), Port("y", "output", "m"),
                 Port("g", "parameter", "1", "gain", start=2.0, variability="tunable")]
        PARAM_RANGES = {"g": (0.0, 10.0, "0 <= g <= 10")}

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.tuned = 0

        def tune(self):
            self.tuned += 1

        def compute_outputs(self):
            self.set("y", self.get("g") * self.get("u"))

    gain = Gain(instance_name="gain")
    gain.exit_initialization_mode()
    gain.set_real([0, 2], [1.5, 4.0])
    assert gain.do_step(0.0, 0.1) and gain.tuned == 1
    assert gain.get_real([1]) == [6.0]
    gain.set_real([2], [11.0])
    with pytest.raises(ParameterError, match="'g' = 11.0"):
        gain.do_step(0.1, 0.1)
    assert any("'g' = 11.0" in m.msg for m in gain.log_queue)
