"""The saturated law's batched complex step gives exactly the general per-direction loop.

``Saturated._derivatives`` evaluates all complex-step directions in one batched pass and
``Saturated.linearisation`` (the contact FMU's hot path) takes force, both Jacobians and the
rail rate from it. The co-simulation amplifies rounding differences, so the fast path must
reproduce the general path (``ContactLaw._derivatives``: one ``_force`` per direction) bit
for bit, not merely closely.
"""
import numpy as np
import pytest

from cosim import params
from cosim.physics import contact as c

METRO = params.load("metro")
POWER = params.load("power-bogie")
SCALE_Q = np.array([2e-3, 2e-4, 1e-3, 2e-3, 2e-2, 2e-3, 1e-2, 2e-2])
SCALE_RAIL = np.array([2e-3, 1e-3, 2e-2, 1e-2])


def _laws():
    metro = dict(K_ry=1.2e7, C_ry=1e4, delta=8e-3, h_fl=0.4)
    out = []
    for law in (1, 2):
        out.append((f"metro-law{law}", c.Saturated(c.contact_params_metro(METRO, 14.0, **metro), law=law)))
        out.append((f"power-law{law}", c.Saturated(c.contact_params_power_bogie(POWER, 83.0), law=law)))
        out.append((f"power-flange-law{law}",
                    c.Saturated(c.contact_params_power_bogie(POWER, 83.0, K_ry=1e7, C_ry=1e4, delta=5e-3), law=law)))
    return out


LAWS = _laws()


def _states():
    rng = np.random.default_rng(7)
    states = [(np.zeros(8), np.zeros(4))]                       # exact zeros: signs of zero matter
    for scale in (1e-3, 0.1, 1.0, 5.0, 30.0):                   # from linear to fully saturated / lifted
        for _ in range(6):
            states.append((rng.normal(size=8) * SCALE_Q * scale, rng.normal(size=4) * SCALE_RAIL * scale))
    q = np.zeros(8)
    q[0] = 0.0102                                               # flange engaged, one component only
    states.append((q, np.zeros(4)))
    states.append((q, np.array([1e-3, -2e-4, 1.0, 0.0])))     # rail-rate direction is a unit vector
    return states


STATES = _states()


def _general(law, q, rail):
    """Force, Jacobians and rail rate by the general loop (one ``_force`` per direction)."""
    x = np.concatenate([q, rail])
    J = c.ContactLaw._derivatives(law, x, np.eye(12))
    d = np.zeros(12)
    d[[8, 9]] = x[[10, 11]]
    Fdot = c.ContactLaw._derivatives(law, x, d[None, :])[:, 0]
    return np.real(law._force(x)), J[:, :8], J[:, 8:], Fdot


def _assert_identical(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    assert np.array_equal(a, b), f"{what}: max diff {np.abs(a - b).max()}"
    assert np.array_equal(np.signbit(a), np.signbit(b)), f"{what}: signs of zero differ"


@pytest.mark.parametrize("name,law", LAWS, ids=[n for n, _ in LAWS])
def test_linearisation_is_the_general_loop_bit_for_bit(name, law):
    for i, (q, rail) in enumerate(STATES):
        fast = law.linearisation(q, rail)
        for what, a, b in zip(("F0", "J", "J_rail", "Fdot"), fast, _general(law, q, rail)):
            _assert_identical(a, b, f"{name} state {i} {what}")


@pytest.mark.parametrize("name,law", LAWS, ids=[n for n, _ in LAWS])
def test_public_methods_are_the_general_loop(name, law):
    for i, (q, rail) in enumerate(STATES[::3]):
        F0, J, Jr, Fdot = _general(law, q, rail)
        _assert_identical(law.jacobian(q, rail), J, f"{name} {i} jacobian")
        _assert_identical(law.rail_jacobian(q, rail), Jr, f"{name} {i} rail_jacobian")
        _assert_identical(law.rail_rate(q, rail), Fdot, f"{name} {i} rail_rate")
        iface = law.interface(q, rail)
        _assert_identical(iface.J, J, f"{name} {i} interface.J")
        _assert_identical(iface.Fdot, Fdot, f"{name} {i} interface.Fdot")


def test_arbitrary_directions_batched():
    """Non-unit directions (several non-zero entries, scaled) go through the batch too."""
    rng = np.random.default_rng(3)
    for name, law in LAWS:
        for q, rail in STATES[::4]:
            x = np.concatenate([q, rail])
            D = np.vstack([rng.normal(size=(3, 12)), np.eye(12)[[1, 5]], 2.0 * np.eye(12)[[0]],
                           np.zeros((1, 12))])
            _assert_identical(law._derivatives(x, D), c.ContactLaw._derivatives(law, x, D), name)


def test_fast_path_agrees_with_finite_differences():
    """Not just self-consistent: the Jacobian is the derivative of the force."""
    name, law = LAWS[0]
    q, rail = STATES[8]
    x = np.concatenate([q, rail])
    F0, J, Jr, _ = law.linearisation(q, rail)
    full = np.hstack([J, Jr])
    for j in range(12):
        h = 1e-7 * max(abs(x[j]), 1e-4)
        e = np.zeros(12)
        e[j] = h
        fd = (law.evaluate((x + e)[:8], (x + e)[8:]) - law.evaluate((x - e)[:8], (x - e)[8:])) / (2 * h)
        scale = max(np.abs(fd).max(), np.abs(full[:, j]).max(), 1e-9)
        np.testing.assert_allclose(full[:, j], fd, rtol=0, atol=1e-5 * scale, err_msg=f"column {j}")


def test_contact_slave_exports_the_coupling_jacobians():
    """The FMU's outputs (law_outputs) come from ``coupling``: the exact force, the secant
    Jacobians of docs/coupling.md (the tangent ones where nothing saturates)."""
    from cosim.fmi.vehicle_slaves import ContactSlave

    name, law = LAWS[0]
    slave = ContactSlave.__new__(ContactSlave)
    slave.law = law
    q, rail = STATES[10]
    acc = np.array([0.3, -0.2])
    out = slave.law_outputs(np.concatenate([q, rail, acc]))
    F0, J, Jr, rate = law.coupling(q, rail)
    _assert_identical(F0, law.evaluate(q, rail), "F0")
    expected = np.concatenate([F0, J.reshape(-1), q, rate + Jr[:, 2:] @ acc, Jr.reshape(-1), rail])
    _assert_identical(out, expected, "law_outputs")
