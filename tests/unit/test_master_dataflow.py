"""What each algorithm hands to each slave, checked exactly with recording in-memory slaves.

Jacobi: every input at step n is the other slave's output at the end of step n-1.
Jacobi with feed-through: the same, except that a direct-feedthrough slave's outputs are
re-evaluated at t_n on its inputs of t_n before anything steps.
Gauss-Seidel: the output of the same step for the slaves ordered before, of step n-1 for
those after. Adaptive: after a rejection, the retried step starts from exactly the state,
the inputs and the exchanged values of the rejected one.
"""
import numpy as np
import pytest

from master_fakes import Recorder

from cosim.master import CoSystem, Execution, GaussSeidel, Jacobi, JacobiFeedthrough, StepDoubling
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


def test_jacobi_feedthrough_hands_outputs_consistent_at_the_communication_point():
    """a (no feedthrough) -> b (y = s + 0.5 u) -> a: before step n, b's output is re-evaluated on
    a's output of t_n, so a steps with b's state of t_n AND a's own output of t_n fed through;
    b's input is Jacobi's (a's output at the end of step n-1)."""
    a = Recorder("a", ["u"], ["y"], s0=1.0)
    b = Recorder("b", ["u"], ["y"], s0=2.0, rate=5.0, feed=0.5)
    system = CoSystem({"a": a, "b": b}, [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")])
    algo = JacobiFeedthrough()
    Execution(system, algo, step=H).run(N * H)
    assert algo.fresh == ["b"]
    for n in range(1, N):
        a_out = a.calls[n - 1].outputs["y"]
        assert b.calls[n].inputs["u"] == a_out
        assert a.calls[n].inputs["u"] == b.calls[n].state * 1.0 + 0.5 * a_out
        assert a.calls[n].inputs["u"] != b.calls[n - 1].outputs["y"]       # what Jacobi would hand


def test_jacobi_feedthrough_without_feedthrough_is_jacobi():
    plain, fed = ring(), ring()
    Execution(plain, Jacobi(), step=H).run(N * H)
    algo = JacobiFeedthrough()
    Execution(fed, algo, step=H).run(N * H)
    assert algo.fresh == []
    for n in plain.names:
        assert [c.outputs for c in plain.slaves[n].calls] == [c.outputs for c in fed.slaves[n].calls]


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
