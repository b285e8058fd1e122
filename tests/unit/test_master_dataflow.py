"""What each algorithm hands to each slave, checked exactly with recording in-memory slaves.

Jacobi: every input at step n is the other slave's output at the end of step n-1.
Gauss-Seidel: the output of the same step for the slaves ordered before, of step n-1 for
those after. Adaptive: after a rejection, the retried step starts from exactly the state,
the inputs and the exchanged values of the rejected one.
"""
import numpy as np
import pytest

from master_fakes import Recorder

from cosim.master import CoSystem, Execution, GaussSeidel, Jacobi, StepDoubling
from cosim.master.ssp import Connection

H, N = 0.01, 12


def ring(feed=0.0):
    """a -> b -> c -> a; b and c have direct feedthrough when ``feed`` is set (order a, b, c)."""
    a = Recorder("a", ["u"], ["y"], s0=1.0)
    b = Recorder("b", ["u"], ["y"], s0=2.0, rate=5.0, feed=feed)
    c = Recorder("c", ["u"], ["y"], s0=-1.0, rate=2.0, feed=feed)
    conns = [Connection("a", "y", "b", "u"), Connection("b", "y", "c", "u"), Connection("c", "y", "a", "u")]
    return CoSystem({"a": a, "b": b, "c": c}, conns)


UPSTREAM = {"a": "c", "b": "a", "c": "b"}


def _initial_outputs(system):
    """Each slave's output at the start (after initialisation), from the first call's state."""
    return {n: system.slaves[n].calls[0].state + system.slaves[n].feed * sum(system.slaves[n].calls[0].inputs.values())
            for n in system.names}


def test_jacobi_inputs_are_the_outputs_of_the_previous_step():
    system = ring()
    Execution(system, Jacobi(), step=H).run(N * H)
    init = _initial_outputs(system)
    for name, src in UPSTREAM.items():
        calls, up = system.slaves[name].calls, system.slaves[src].calls
        assert len(calls) == N
        assert calls[0].inputs["u"] == init[src]
        for n in range(1, N):
            assert calls[n].t == pytest.approx(n * H, abs=1e-15)
            assert calls[n].inputs["u"] == up[n - 1].outputs["y"], (name, n)


def test_gauss_seidel_inputs_follow_the_order():
    system = ring(feed=0.25)
    algo = GaussSeidel()
    Execution(system, algo, step=H).run(N * H)
    assert algo.order == ["a", "b", "c"]
    a, b, c = (system.slaves[n].calls for n in "abc")
    for n in range(N):
        assert b[n].inputs["u"] == a[n].outputs["y"]           # a stepped first: same step
        assert c[n].inputs["u"] == b[n].outputs["y"]           # b before c: same step
        if n:
            assert a[n].inputs["u"] == c[n - 1].outputs["y"]   # c after a: previous step


def test_adaptive_retry_starts_from_exactly_the_rejected_step_state():
    system = ring(feed=0.25)
    algo = StepDoubling(Jacobi(), rtol=1e-2, atol=1e-7, h_max_factor=8, refine=3)
    trials = []
    trial = algo._trial

    def logged(system_, t, k, u):
        start = {n: len(system_.slaves[n].calls) for n in system_.names}
        values = system_.Y.copy()
        err = trial(system_, t, k, u)
        trials.append((t, k, err, start, values))
        return err
    algo._trial = logged
    Execution(system, algo, step=H, output_interval=8 * H).run(0.4)
    rejected = [tr for tr in trials if tr[2] > 1.0]
    assert algo.rejected == len(rejected) >= 2 and algo.accepted > 10 * len(rejected)
    for t, k, err, start, values in rejected:
        for n in system.names:
            calls = system.slaves[n].calls
            first, again = calls[start[n]], calls[start[n] + 3]   # a trial makes three calls
            assert (again.t, again.state, again.inputs) == (first.t, first.state, first.inputs), n
            assert again.h < first.h                          # retried with a smaller step
    for i, (t, k, err, start, values) in enumerate(trials[:-1]):
        if err > 1.0 and trials[i + 1][0] == t:             # retried as a trial: same exchanged values
            assert np.array_equal(trials[i + 1][4], values)
