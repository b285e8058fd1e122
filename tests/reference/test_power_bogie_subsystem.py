"""Power bogie co-simulation subsystem (cosim.physics.power_bogie) against the monolithic reference.

The subsystem is built element by element at force level and never imports cosim.reference, so
agreement with :class:`cosim.reference.power_bogie.PowerBogieModel` checks both. The seed-000
linear contact (:func:`cosim.reference.power_bogie.contact_matrices`) is wrapped here as a
contact element honouring the port contract (docs/ports.md).
"""
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.signal import find_peaks

from cosim import params
from cosim.errors import CosimError
from cosim.physics.integrators import AffineExponential
from cosim.physics.interface import ForceInterface
from cosim.physics.power_bogie import BODIES, CARBODY, WHEELSETS, PowerBogie, centres, wheelset_inputs
from cosim.reference.power_bogie import PowerBogieModel, contact_matrices
from cosim.reference.response import simulate

KMH = 1 / 3.6
H = 1e-3          # macro step, s
T_END = 3.0       # s
OFFSET = 1e-3     # initial lateral offset of wheelset1, m


@pytest.fixture(scope="module")
def p():
    return params.load("power-bogie")


@pytest.fixture(scope="module")
def ref(p):
    return PowerBogieModel(p)


class LinearContact:
    """Seed-000 linear contact of one wheelset as a contact element (test double).

    Evaluated from the wheelset's 8 port inputs; the force is exactly ``J q``, so ``F0 = J lin``
    and, without rail input, ``Fdot = 0``.
    """

    def __init__(self, ref, V):
        p = ref.p
        Kc, Cc, _, _ = contact_matrices(ref.axle_load, ref.creep, p["lambda"], p.b, p.r, V)
        self.J = np.zeros((4, 8))                      # rows Fy Fz Mx Mz; cols y z phi psi + rates
        self.J[np.ix_([0, 3], [0, 3])] = -Kc            # contact_matrices is left-hand side
        self.J[np.ix_([0, 3], [4, 7])] = -Cc

    def interface(self, q):
        q = np.asarray(q, float)
        return ForceInterface(self.J @ q, self.J.copy(), q.copy(), np.zeros(4))


def matched_relative_error(a, b):
    """Largest |a_i - b_j| / |b_j| over the best one-to-one matching of two eigenvalue sets."""
    r, c = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return np.max(np.abs(a[r] - b[c]) / np.abs(b[c]))


def cosimulate(p, ref, V, labels, h=H, t_end=T_END):
    """Jacobi co-simulation of the bogie and two contact elements from a wheelset1 offset.

    Every subsystem steps from the outputs exchanged at the previous communication point; the
    contact elements (direct feedthrough) thus see the bogie outputs one macro step old.
    Returns the time vector and the requested output histories.
    """
    x0 = np.zeros(PowerBogie(p, V).n_states)
    bogie = PowerBogie(p, V, x0=x0)
    x0[bogie.index("wheelset1.y")] = OFFSET
    bogie.state = x0
    contacts = [LinearContact(ref, V) for _ in WHEELSETS]
    n = int(round(t_end / h))
    out = prev = bogie.outputs()
    hist = {l: [out[l]] for l in labels}
    for k in range(n):
        ifaces = [c.interface(wheelset_inputs(prev, w)) for c, w in zip(contacts, WHEELSETS)]
        prev = out
        out = bogie.step(k * h, h, (0.0, 0.0), (0.0, 0.0), ifaces)   # car body fixed (seed 000)
        for l in labels:
            hist[l].append(out[l])
    return np.arange(n + 1) * h, {l: np.array(v) for l, v in hist.items()}


def reference_response(ref, V, h=H, t_end=T_END):
    x0 = np.zeros(ref.n_states)
    x0[ref.state_labels.index("wheelset1.y")] = OFFSET
    return simulate(ref, V, h, int(round(t_end / h)), x0=x0)


def envelope_rate(t, y, t_from=1.0):
    """Growth rate (1/s) of the envelope: least-squares line through log |peaks| after t_from."""
    peaks = np.concatenate([find_peaks(y)[0], find_peaks(-y)[0]])
    keep = peaks[t[peaks] >= t_from]
    return np.polyfit(t[keep], np.log(np.abs(y[keep])), 1)[0]


@pytest.fixture(scope="module")
def runs(p, ref):
    """Co-simulation and reference at 300 and 450 km/h, either side of the linear critical speed
    (426 km/h by the eigenvalue search on the identified data, docs/assumptions.md; shared by the
    response tests, which take the critical speed from the search, not from this note)."""
    labels = ["wheelset1.y", "frame.y", "motor1.y"]
    return {v: (cosimulate(p, ref, v * KMH, labels), reference_response(ref, v * KMH)) for v in (300, 450)}


# ---- (a) independent implementation: same eigenvalues as the monolithic model -------------
@pytest.mark.parametrize("v_kmh", [200, 300, 400])
def test_eigenvalues_equal_monolithic_reference(p, ref, v_kmh):
    V = v_kmh * KMH
    bogie = PowerBogie(p, V)
    contacts = [LinearContact(ref, V).interface(np.zeros(8)) for _ in WHEELSETS]
    mine = np.linalg.eigvals(bogie.system_matrix(contacts))
    theirs = np.linalg.eigvals(ref.state_space(V)[0])
    assert bogie.n_states == 36 == len(theirs)
    assert matched_relative_error(mine, theirs) < 1e-8


@pytest.mark.parametrize("change", [{"K_gx": 0}, {"K_mx": 0}, {"C_my": 0}, {"C_s": 0, "C_t": 0},
                                    {"K_p": 0, "C_gx": 3000}, {"a1": 0.5, "b3": 1.1, "b4": 0.3}])
def test_eigenvalues_equal_reference_for_other_parameters(p, change):
    """Lever arms, dropped dampers (fewer states) and the quasi-static translations."""
    q = p.with_values(change)
    ref, V = PowerBogieModel(q), 300 * KMH
    bogie = PowerBogie(q, V)
    contacts = [LinearContact(ref, V).interface(np.zeros(8)) for _ in WHEELSETS]
    mine, theirs = np.linalg.eigvals(bogie.system_matrix(contacts)), np.linalg.eigvals(ref.state_space(V)[0])
    assert len(mine) == len(theirs) == ref.n_states
    assert matched_relative_error(mine, theirs) < 1e-8


# ---- (b) Jacobi co-simulation against the exact monolithic response ------------------------
def test_cosimulation_matches_reference_response(runs):
    (t, co), ref_table = runs[300]
    for label in ("wheelset1.y", "frame.y", "motor1.y"):
        r = ref_table[label]
        nrmse = np.sqrt(np.mean((co[label] - r) ** 2)) / (r.max() - r.min())
        assert nrmse < 0.01, (label, nrmse)
        # the interface is exact for a linear force law whatever the delay of lin (docs/ports.md)
        assert nrmse < 1e-9, (label, nrmse)


# ---- (c) growth rate of the co-simulated response = least damped eigenvalue ----------------
@pytest.mark.parametrize("v_kmh", [300, 450])
def test_envelope_rate_matches_least_damped_eigenvalue(p, runs, ref, v_kmh):
    from cosim.reference import build_model
    from cosim.reference.stability import critical_speed
    (t, co), _ = runs[v_kmh]
    sigma = np.linalg.eigvals(ref.state_space(v_kmh * KMH)[0]).real.max()
    rate = envelope_rate(t, co["wheelset1.y"])
    v_crit = critical_speed(build_model(p), 50, 1000).speed_kmh    # the eigenvalue search
    assert np.sign(rate) == np.sign(sigma) == (1 if v_kmh > v_crit else -1)
    assert abs(rate - sigma) < 0.1 * abs(sigma)


# ---- (d) a damper chain alone is a spring K_d/2 in series with C ---------------------------
@pytest.mark.parametrize("f_hz", [1.0, 20.0, 100.0])
def test_damper_chain_is_maxwell_element(p, f_hz):
    chain = next(ch for ch in PowerBogie(p, 50.0).chains if ch.name == "yaw_damper.left")
    assert chain.end_a.body == CARBODY
    w, X = 2 * np.pi * f_hz, 1e-3
    # s' = a s + g d, from the chain's own stroke-rate function (linear)
    a = chain.stroke_rate(0.0, 1.0) - chain.stroke_rate(0.0, 0.0)
    g = chain.stroke_rate(1.0, 0.0)
    tau = 2 * chain.c / chain.k_end                   # relaxation time of the chain, 5 ms
    # the stroke follows d closely at low frequency, so the step must resolve tau as well
    h = min(1 / (1000 * f_hz), tau / 50)
    n = int(round((30 * tau + 2 / f_hz) / h))         # transient gone after 30 tau
    Phi, G1, G2 = (float(m[0, 0]) for m in AffineExponential().propagators(np.array([[a]]), h))
    t = np.arange(n + 1) * h
    d = X * np.sin(w * t)                           # car-body end driven, frame end fixed
    s, F = 0.0, np.empty_like(t)
    for k in range(len(t)):
        F[k] = chain.force_on_a(d[k], s)
        if k + 1 < len(t):
            s = Phi * s + G1 * g * d[k] + G2 * g * (d[k + 1] - d[k]) / h
    last = t > t[-1] - 2 / f_hz                     # steady state: last 2 periods
    alpha, beta = np.linalg.lstsq(np.column_stack([np.sin(w * t[last]), np.cos(w * t[last])]),
                                  F[last], rcond=None)[0]
    Z = -(alpha + 1j * beta) / X                    # F_a = -Im(Z X e^{i w t})
    k2 = p.K_ds / 2
    expected = k2 * 1j * w * p.C_s / (k2 + 1j * w * p.C_s)
    assert abs(Z) == pytest.approx(abs(expected), rel=1e-4)
    assert np.angle(Z) == pytest.approx(np.angle(expected), abs=1e-4)
    assert chain.complex_stiffness(w) == pytest.approx(expected, rel=1e-12)


# ---- force-level consistency --------------------------------------------------------------
def rigid(p, y=0.0, psi=0.0, x_b=0.0):
    """Generalised displacement of a rigid lateral shift y (m) and yaw psi (rad) of everything."""
    cg = centres(p, x_b)
    q = np.concatenate([[y + psi * cg[b][0], psi] for b in BODIES])
    return q, np.array([y + psi * cg[CARBODY][0], psi])


@pytest.mark.parametrize("x_b", [0.0, 8.75])
def test_rigid_motion_is_force_free_and_forces_balance(p, x_b):
    bogie = PowerBogie(p, 50.0, x_b=x_b)
    nb, n = bogie.n_body, bogie.n_states
    for y, psi in ((1e-3, 0.0), (0.0, 1e-3)):
        q, car = rigid(p, y, psi, x_b)
        for x, c in ((np.concatenate([q, np.zeros(n - nb)]), np.concatenate([car, 0 * car])),
                     (np.concatenate([0 * q, q, np.zeros(n - 2 * nb)]), np.concatenate([0 * car, car]))):
            Q, s_dot, F_car = bogie.suspension_forces(x, c)
            assert np.abs(Q).max() < 1e-6 and np.abs(F_car).max() < 1e-6 and np.abs(s_dot).max() < 1e-12
    # action = reaction: the internal forces do no work in a rigid virtual motion
    rng = np.random.default_rng(0)
    x, c = rng.normal(size=n) * 1e-3, rng.normal(size=4) * 1e-3
    Q, _, F_car = bogie.suspension_forces(x, c)
    for y, psi in ((1.0, 0.0), (0.0, 1.0)):
        q, car = rigid(p, y, psi, x_b)
        assert abs(Q @ q + F_car @ car) < 1e-9 * np.abs(Q).max()


def test_car_body_input_moves_bogie_rigidly(p):
    """Bogie and car body translating together at constant speed stay force free."""
    bogie = PowerBogie(p, 50.0)
    nb, v = bogie.n_body, 0.02
    x = np.zeros(bogie.n_states)
    x[nb:2 * nb:2] = v                               # every y_dot
    bogie.state = x
    for k in range(5):
        out = bogie.step(k * H, H, (v * k * H, 0.0), (v, 0.0), None)
    assert out["frame.y"] == pytest.approx(5 * v * H, rel=1e-9)
    assert out["motor2.y_dot"] == pytest.approx(v, rel=1e-9)
    assert np.abs(bogie.secondary_interface().F0).max() < 1e-6
    # the car body's five coordinates may be given; only y and psi act
    five = PowerBogie(p, 50.0, x0=x)
    for k in range(5):
        out5 = five.step(k * H, H, (v * k * H, 0.01, 0.02, 0.03, 0.0), (v, 0.1, 0.1, 0.1, 0.0), None)
    assert out5["frame.y"] == out["frame.y"] and out5["secondary.lin.z"] == pytest.approx(0.01 + 0.1 * H)


def test_secondary_interface_linearisation(p, ref):
    V = 300 * KMH
    bogie = PowerBogie(p, V)
    x = np.zeros(bogie.n_states)
    x[bogie.index("frame.y")], x[bogie.index("frame.psi_dot")] = 2e-3, 1e-2
    bogie.state = x
    car_q, car_qdot = np.array([1e-3, -2e-4]), np.array([0.01, 0.003])
    contacts = [LinearContact(ref, V).interface(np.zeros(8)) for _ in WHEELSETS]
    bogie.step(0.0, H, car_q, car_qdot, contacts)
    si = bogie.secondary_interface()
    assert si.F0.shape == (5,) and si.J.shape == (5, 10) and not si.F0[1:4].any()
    assert np.allclose(si.lin[[0, 4, 5, 9]], np.concatenate([car_q + H * car_qdot, car_qdot]))
    # J: the force at another car body state, from the element-level force function
    dcar = np.array([3e-4, 1e-4, 0.02, -0.01])
    _, _, F_car = bogie.suspension_forces(bogie.state, si.lin[[0, 4, 5, 9]] + dcar)
    x10 = si.lin.copy()
    x10[[0, 4, 5, 9]] += dcar
    assert np.allclose(si(x10)[[0, 4]], F_car, rtol=1e-12, atol=1e-9)
    # Fdot: the rate of F due to the bogie states; with the car body extrapolated, the total
    # rate over a short step is J . car rate + Fdot
    dt = 1e-9   # one-sided difference: its error is O(dt), 3e-5 of the yaw row here
    bogie.step(H, dt, si.lin[[0, 4]], car_qdot, contacts)
    after = bogie.secondary_interface()
    rate = (after.F0 - si.F0) / dt
    assert np.allclose(rate, si.J @ np.concatenate([si.lin[5:], np.zeros(5)]) + si.Fdot, rtol=1e-4)
    assert np.allclose(si(after.lin, dt), after.F0, rtol=1e-9)


class RigidCar:
    """Car body test double (y, psi) integrating a secondary interface implicitly (ports.md)."""

    def __init__(self, mass, inertia):
        self.m = np.array([mass, inertia])
        self.x = np.zeros(4)                       # [y, psi, y_dot, psi_dot]
        self.integ = AffineExponential()

    def step(self, h, iface):
        rows, cols = [0, 4], [0, 4, 5, 9]
        J, b = iface.affine()
        A = np.zeros((4, 4))
        A[:2, 2:] = np.eye(2)
        A[2:] = J[np.ix_(rows, cols)] / self.m[:, None]
        b0, b1 = np.zeros(4), np.zeros(4)
        b0[2:], b1[2:] = b[rows] / self.m, iface.Fdot[rows] / self.m
        self.x = self.integ.step(A, self.x, b0, b1, h)


def test_jacobi_with_car_body_converges_to_coupled_system(p, ref):
    """Bogie + free car body through the secondary interface vs the monolithic coupling."""
    V, mass, inertia = 200 * KMH, 20000.0, 1.0e5   # half a car body on this bogie (test double)
    bogie = PowerBogie(p, V)
    x0 = bogie.state
    x0[bogie.index("wheelset1.y")] = OFFSET
    bogie.state = x0
    contacts = [LinearContact(ref, V) for _ in WHEELSETS]
    lm, n = bogie.linear_matrices(), bogie.n_states
    mono = np.zeros((n + 4, n + 4))
    mono[:n, :n] = bogie.system_matrix([c.interface(np.zeros(8)) for c in contacts])
    mono[:n, n:] = lm["B_car"]
    mono[n:n + 2, n + 2:] = np.eye(2)
    mono[n + 2:] = np.hstack([lm["F_x"], lm["F_car"]]) / np.array([[mass], [inertia]])
    assert np.linalg.eigvals(mono).real.max() < 0
    car, i = RigidCar(mass, inertia), bogie.index("wheelset1.y")
    x = np.concatenate([x0, np.zeros(4)])
    Phi = AffineExponential().propagators(mono, H)[0]
    out = prev = bogie.outputs()
    err = peak = 0.0
    for k in range(1000):
        ifaces = [c.interface(wheelset_inputs(prev, w)) for c, w in zip(contacts, WHEELSETS)]
        secondary, prev = bogie.secondary_interface(), out
        out = bogie.step(k * H, H, car.x[:2], car.x[2:], ifaces)
        car.step(H, secondary)
        x = Phi @ x
        err, peak = max(err, abs(out["wheelset1.y"] - x[i])), max(peak, abs(x[i]))
    assert err < 1e-3 * peak
    assert np.allclose(car.x, x[n:], rtol=0.02, atol=1e-3 * np.abs(x[n:]).max())


def test_bad_inputs_are_refused(p):
    bogie = PowerBogie(p, 50.0)
    with pytest.raises(CosimError, match="t = 0.5 s"):
        bogie.step(0.5, H, (0, 0), (0, 0), None)
    bad = ForceInterface(np.zeros(4), np.zeros((2, 8)), np.zeros(8), np.zeros(4))
    with pytest.raises(CosimError, match="wheelset1 contact interface 'J'"):
        bogie.step(0.0, H, (0, 0), (0, 0), [bad, bad])
    with pytest.raises(ValueError, match="'V' = -1.0"):
        PowerBogie(p, -1.0)
    with pytest.raises(ValueError, match="K_ds"):
        PowerBogie(p.with_values({"K_ds": 0}), 50.0)
