"""Every FMI 2 type through the generic master, on small FMUs built here (not trains).

``TypeCounter`` counts time (Integer ``count``, Boolean ``odd``, String ``label``, Real ``x``,
all functions of the time alone, with String and Boolean parameters); ``TypeSink`` echoes each
input type through a feedthrough output. Reference: ``fmpy.simulate_fmu`` on the counter
alone (an independent FMI tool) and, for the sink, the data flow each algorithm defines.
A bouncing ball (events at communication points) checks the step controller, and
``rail-cosim run`` is run on this SSP, which is not one of our vehicles.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from cosim.cli import main
from cosim.errors import ConfigurationError
from cosim.fmi.ssp import write_ssp
from cosim.master import Execution, GaussSeidel, Jacobi, StepDoubling, load_system
from cosim.master.ssp import SSPError
from test_master_fmus import _rewrite_ssd  # the SSD edit the other master tests use
from fmu_helpers import build_sources

RATE, PREFIX, H, STOP = 10.0, "n=", 0.01, 1.0

SOURCES = {
    "TypeCounter": '''
        """Counts time: every output is a function of the time alone."""
        import math

        from cosim.fmi.ports import Port
        from cosim.fmi.slave import ArraySlave, pythonfmu_guard

        pythonfmu_guard()


        class TypeCounter(ArraySlave):
            PORTS = [Port("count", "output", type="Integer", description="floor(rate t)", start=0, depends_on=[]),
                     Port("odd", "output", type="Boolean", description="count is odd", start=False, depends_on=[]),
                     Port("label", "output", type="String", description="prefix + count", start="n=0",
                          depends_on=[]),
                     Port("x", "output", "m", "count / 2", start=0.0, depends_on=[]),
                     Port("rate", "parameter", "1/s", "counting rate", start=10.0),
                     Port("prefix", "parameter", type="String", description="label prefix", start="n="),
                     Port("enabled", "parameter", type="Boolean", description="count at all", start=True)]

            def setup(self):
                self.show(self.time)

            def step(self, t, h):
                self.show(t + h)

            def show(self, t):
                n = int(math.floor(self.get("rate") * t + 1e-9)) if self.get("enabled") else 0
                self.set("count", n)
                self.set("odd", n % 2 == 1)
                self.set("label", self.get("prefix") + str(n))
                self.set("x", 0.5 * n)
    ''',
    "TypeSink": '''
        """Echoes each input type through a direct-feedthrough output."""
        from cosim.fmi.ports import Port
        from cosim.fmi.slave import ArraySlave, pythonfmu_guard

        pythonfmu_guard()


        class TypeSink(ArraySlave):
            PORTS = [Port("n_in", "input", type="Integer", description="integer in"),
                     Port("flag_in", "input", type="Boolean", description="boolean in"),
                     Port("text_in", "input", type="String", description="string in"),
                     Port("r_in", "input", "m", "real in"),
                     Port("n_echo", "output", type="Integer", description="n_in + 100", depends_on=["n_in"]),
                     Port("flag_echo", "output", type="Boolean", description="not flag_in", depends_on=["flag_in"]),
                     Port("text_echo", "output", type="String", description="'got ' + text_in",
                          depends_on=["text_in"]),
                     Port("r_echo", "output", "m", "3 r_in", depends_on=["r_in"])]

            def compute_outputs(self):
                self.set("n_echo", self.get("n_in") + 100)
                self.set("flag_echo", not self.get("flag_in"))
                self.set("text_echo", "got " + self.get("text_in"))
                self.set("r_echo", 3 * self.get("r_in"))
    ''',
    "BouncingBall": '''
        """A ball under gravity; the bounce (restitution e) is handled at the end of a step.

        Free flight is exact; when a step ends below the floor the ball is put back on the
        floor with its velocity reversed and scaled by e (an event at a communication point,
        as many co-simulation FMUs handle them). Below v_rest it stays on the floor.
        """
        from cosim.fmi.ports import Port
        from cosim.fmi.slave import ArraySlave, pythonfmu_guard

        pythonfmu_guard()


        class BouncingBall(ArraySlave):
            PORTS = [Port("h", "output", "m", "height", start=1.0, depends_on=[]),
                     Port("v", "output", "m/s", "upward velocity", start=0.0, depends_on=[]),
                     Port("bounces", "output", type="Integer", description="bounces so far", start=0,
                          depends_on=[]),
                     Port("resting", "output", type="Boolean", description="on the floor for good", start=False,
                          depends_on=[]),
                     Port("g", "parameter", "m/s2", "gravity", start=9.81),
                     Port("e", "parameter", "1", "restitution", start=0.7),
                     Port("v_rest", "parameter", "m/s", "slower impacts end the bouncing", start=0.1),
                     Port("h0", "parameter", "m", "initial height", start=1.0)]

            def setup(self):
                self.set("h", self.get("h0"))

            def step(self, t, dt):
                if self.get("resting"):
                    return
                g, h, v = self.get("g"), self.get("h"), self.get("v")
                h, v = h + v * dt - 0.5 * g * dt * dt, v - g * dt
                if h < 0:
                    v, h = -self.get("e") * v, 0.0
                    self.set("bounces", self.get("bounces") + 1)
                    if v < self.get("v_rest"):
                        v = 0.0
                        self.set("resting", True)
                self.set("h", h)
                self.set("v", v)
    ''',
}

SINK_RECORD = ["n_echo", "flag_echo", "text_echo", "r_echo"]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_sources(tmp_path_factory, SOURCES, "types")


def _ssp(fmus, path, params=None):
    conns = [("counter", "count", "sink", "n_in"), ("counter", "odd", "sink", "flag_in"),
             ("counter", "label", "sink", "text_in"), ("counter", "x", "sink", "r_in")]
    return write_ssp(path, "Types", [("counter", fmus["TypeCounter"]), ("sink", fmus["TypeSink"])], conns,
                     params or {"counter": {"rate": RATE, "prefix": PREFIX, "enabled": True}})


def _run(fmus, tmp_path, algorithm, params=None):
    system = load_system(_ssp(fmus, tmp_path / "types.ssp", params), record={"sink": SINK_RECORD})
    return Execution(system, algorithm, step=H).run(STOP), system


@pytest.fixture(scope="module")
def fmpy_counter(fmus):
    """The counter alone in FMPy: the independent reference for the counter's outputs."""
    return simulate_fmu(str(fmus["TypeCounter"]), stop_time=STOP, output_interval=H, fmi_type="CoSimulation",
                        start_values={"rate": RATE}, output=["count", "odd", "x"])


ALGORITHMS = {"jacobi": lambda: Jacobi(), "gauss-seidel": lambda: GaussSeidel(),
              "adaptive": lambda: StepDoubling(Jacobi(), rtol=1e-3, atol=1e-6)}


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_every_type_is_connected_recorded_and_matches_fmpy(fmus, tmp_path, fmpy_counter, name):
    res, system = _run(fmus, tmp_path, ALGORITHMS[name]())
    tab, ref = res.table, fmpy_counter
    assert np.array_equal(tab["time"], np.round(ref["time"], 12)) or np.allclose(tab["time"], ref["time"], atol=1e-12)
    # the counter's Integer, Boolean and Real outputs are exactly FMPy's
    assert np.array_equal(tab["counter.count"], ref["count"].astype(float))
    assert np.array_equal(tab["counter.odd"], ref["odd"].astype(float))
    assert np.array_equal(tab["counter.x"], ref["x"])
    assert res.strings["counter.label"] == [f"{PREFIX}{n}" for n in ref["count"]]  # String binding applied
    n = tab["sink.n_echo"] - 100
    if name == "jacobi":      # the sink sees the counter's output of the previous point
        expect = np.concatenate([[ref["count"][0]], ref["count"][:-1]])
    elif name == "gauss-seidel":  # the counter steps first: the same point
        expect = ref["count"]
    else:                     # within the last step: the same point or the one before
        assert set(ref["count"] - n) <= {0, 1}
        expect = n
    assert np.array_equal(n, expect)
    # every type of the sink's inputs came through the same connection consistently
    assert np.array_equal(tab["sink.flag_echo"], (n % 2 == 0).astype(float))
    assert np.array_equal(tab["sink.r_echo"], 1.5 * n)
    assert res.strings["sink.text_echo"] == [f"got {PREFIX}{int(k)}" for k in n]
    assert all(s.fmu is None for s in system.slaves.values())


def test_boolean_and_integer_bindings_are_typed(fmus, tmp_path):
    res, _ = _run(fmus, tmp_path, Jacobi(), {"counter": {"rate": RATE, "enabled": False, "prefix": "k"}})
    assert np.all(res.table["counter.count"] == 0) and set(res.strings["counter.label"]) == {"k0"}


@pytest.mark.parametrize("old,new,match", [
    ('<ssv:Boolean value="true"/>', '<ssv:String value="false"/>',
     r"counter\.enabled = 'false' \(str\) does not fit the Boolean"),
    ('<ssv:Real value="10.0"', '<ssv:Boolean value="true"', r"counter\.rate = True \(bool\) does not fit the Real"),
    ('<ssv:Boolean value="true"/>', '<ssv:Boolean value="yes"/>', r"parameter 'enabled' <Boolean>: value='yes' is invalid"),
])
def test_mistyped_ssv_bindings_are_refused_naming_the_variable(fmus, tmp_path, old, new, match):
    ssp = _rewrite_ssd(_ssp(fmus, tmp_path / "bad.ssp"), old, new)
    with pytest.raises(ConfigurationError if "fit" in match else SSPError, match=match):
        load_system(ssp)


def test_two_components_with_one_name_are_refused(fmus, tmp_path):
    ssp = _rewrite_ssd(_ssp(fmus, tmp_path / "twice.ssp"), 'name="sink"', 'name="counter"')
    with pytest.raises(ConfigurationError, match="component name\\(s\\) 'counter' used more than once"):
        load_system(ssp)


def test_integer_connection_into_a_real_input_is_refused(fmus, tmp_path):
    ssp = _rewrite_ssd(_ssp(fmus, tmp_path / "mix.ssp"), 'endConnector="n_in"', 'endConnector="r_in"')
    with pytest.raises(ConfigurationError, match="types Integer -> Real are incompatible"):
        load_system(ssp)


def _ball(fmus, tmp_path, algorithm, stop=5.0):
    ssp = write_ssp(tmp_path / "ball.ssp", "Ball", [("ball", fmus["BouncingBall"])], [], {})
    system = load_system(ssp, record={"ball": ["h", "v", "bounces", "resting"]})
    return Execution(system, algorithm, step=1e-2, output_interval=0.1).run(stop)


def test_adaptive_steps_on_a_bouncing_ball_are_sensible(fmus, tmp_path):
    algo = StepDoubling(Jacobi(), rtol=1e-3, atol=1e-6)
    res = _ball(fmus, tmp_path, algo)
    info = res.info
    bounces = int(res.table["ball.bounces"][-1])
    # exact bouncing: impact speeds 4.43 e^n m/s fall below v_rest after 11 bounces, by 2.56 s;
    # an event handled at a communication point adds energy, so allow some more
    assert res.table["ball.resting"][-1] == 1.0 and 11 <= bounces <= 25
    # at most two rejections per event (then one smallest step), and far more accepted steps
    assert info["rejected"] <= 2 * bounces and info["min_steps"] <= bounces, info
    assert info["accepted"] >= 3 * info["rejected"], info
    assert info["largest_step_s"] == pytest.approx(0.1)      # free flight: up to the output interval
    # the first impact of an exact free flight from 1 m is at sqrt(2/g) = 0.4515 s
    t, h = res.table["time"], res.table["ball.h"]
    assert np.all(h[t < 0.45] > 0) and np.all(np.isfinite(h))
    json.dumps(info)  # reportable as is in summary.json


def test_rail_cosim_run_on_a_system_that_is_not_a_vehicle(fmus, tmp_path, capsys):
    ssp = _ssp(fmus, tmp_path / "types.ssp")
    out = tmp_path / "run"
    assert main(["run", str(ssp), "--stop", "0.5", "--step", "0.01", "--out", str(out), "--json"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    from cosim.results import Table
    tab = Table.from_csv(out / "results.csv")
    # every output of both components, numbers in results.csv, strings beside it
    for col in ("counter.count", "counter.odd", "counter.x", "sink.n_echo", "sink.flag_echo", "sink.r_echo"):
        assert col in tab.columns
    assert tab["counter.count"][-1] == 5 and len(tab) == 51
    strings = (out / "results_strings.csv").read_text().splitlines()
    assert strings[0] == "time,counter.label,sink.text_echo" and strings[-1].endswith("n=5,got n=4")
    assert Path(summary["plot"]).name == "outputs.png" and Path(summary["plot"]).stat().st_size > 0
    assert summary["steps"] == 50
    capsys.readouterr()
    # the adaptive controller's counts are in the summary
    assert main(["run", str(ssp), "--stop", "0.2", "--step", "0.01", "--algorithm", "adaptive",
                 "--out", str(out / "adaptive"), "--json"]) == 0
    summary = json.loads((out / "adaptive" / "summary.json").read_text())
    assert summary["accepted"] > 0 and summary["rejected"] >= 0 and "min_steps" in summary
    # results.csv is plain CSV (a header row, then numbers): the counts are not in it
    assert (out / "adaptive" / "results.csv").read_text().splitlines()[0].startswith("time,")
    capsys.readouterr()
