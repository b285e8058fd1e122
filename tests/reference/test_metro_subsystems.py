"""Metro co-simulation parts (car body, trailer bogies) against the monolithic reference.

Two kinds of checks:

* the parts' own matrices, obtained by differentiating their element-by-element force
  functions, against the blocks of the monolithic 31-DOF model assembled from global
  matrices (two independent implementations of the same equations);
* an in-memory Jacobi co-simulation of the whole vehicle (1 car body, 2 bogies, 4 linear
  contacts, 1 track) against the exact response of the monolithic model.

Run ``python tests/reference/test_metro_subsystems.py`` to print the tables of
``docs/coupling.md``.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim import params
from cosim.physics.carbody import SECONDARY_FORCES, CarBody
from cosim.physics.interface import ForceInterface
from cosim.physics.kinematics import COORDS, interface_from_ports
from cosim.physics.trailer_bogie import TrailerBogie
from cosim.reference.metro import WHEELSETS, MetroModel, contact_matrices
from cosim.reference.response import simulate
from cosim.results import Table

KMH = 1 / 3.6
SIGNALS = ("carbody.y", "carbody.y_ddot", "carbody.psi", "bogie1.y", "wheelset1.y")
H_REF = 1e-4          # step of the monolithic reference, s
Y0_WHEELSET1 = 2e-3   # initial lateral offset of wheelset1, m


# ---- track ------------------------------------------------------------------------------------
class SmoothRail:
    """A smooth "random-ish" rail: a few sinusoids in track distance, faded in over ``ramp``.

    Wheelset k at longitudinal position x_k (m, forward positive) sees the rail at track
    distance ``V t + x_k``, so the rear wheelsets see the front ones' input later.

    Parameters
    ----------
    V : float
        Speed, m/s.
    x_wheelsets : sequence of float
        Longitudinal positions of the wheelsets, m.
    seed : int
        Seed of the phases.
    ramp : float
        Time constant of the smooth fade-in ``1 - exp(-(t/ramp)^2)``, s.
    """

    WAVELENGTHS = np.array([7.0, 11.0, 17.0, 29.0, 47.0])                  # m
    LATERAL = np.array([0.3, 0.5, 0.8, 1.2, 1.5]) * 1e-3                   # m
    VERTICAL = np.array([0.4, 0.6, 0.7, 1.0, 1.4]) * 1e-3                  # m

    def __init__(self, V, x_wheelsets, seed=1, ramp=0.5):
        rng = np.random.default_rng(seed)
        self.V, self.x = V, np.asarray(x_wheelsets, float)
        self.k = 2 * np.pi / self.WAVELENGTHS
        self.phase = rng.uniform(0, 2 * np.pi, (2, self.k.size))
        self.ramp = ramp

    def __call__(self, t):
        """Return ``(u, u_dot)``, each (n_wheelsets, 2) with columns (y_r, z_r), m and m/s."""
        s = self.V * t + self.x[:, None]                                  # (n_w, 1)
        w = 1 - np.exp(-(t / self.ramp) ** 2)
        wd = 2 * t / self.ramp**2 * np.exp(-(t / self.ramp) ** 2)
        u, ud = np.zeros((self.x.size, 2)), np.zeros((self.x.size, 2))
        for j, amp in enumerate((self.LATERAL, self.VERTICAL)):
            arg = self.k * s + self.phase[j]
            f = np.sin(arg) @ amp
            fd = (np.cos(arg) * self.k * self.V) @ amp
            u[:, j], ud[:, j] = w * f, wd * f + w * fd
        return u, ud


# ---- contact as a Jacobi part ------------------------------------------------------------------
class LinearContact:
    """The reference linear wheel-rail contact as a stateless co-simulation part.

    Like an FMU in a Jacobi master, its outputs after ``step(t, h)`` are those for ``t + h``
    computed from the inputs of ``t``: ``lin`` = the wheelset state of ``t`` (the delay is
    harmless, the receiving bogie applies ``J (x - lin)``), the rail extrapolated to ``t + h``
    with its rate and an acceleration estimated from successive rail rates, and
    ``Fdot = dF/d(rail, rail_dot) . (rail_dot, rail_ddot)``.
    """

    def __init__(self, p, V):
        Kc, Cc, self.Rk, self.Rc = contact_matrices(p, V)
        self.J = -np.hstack([Kc, Cc])
        self._w = self._u = self._ud = self._ud_prev = None
        self.output = None

    def set_inputs(self, wheelset_x, rail, rail_rate):
        self._w, self._u, self._ud = wheelset_x, rail, rail_rate

    def _interface(self, u, ud, udd):
        F0 = self.J @ self._w + self.Rk @ u + self.Rc @ ud
        return ForceInterface(F0, self.J, self._w.copy(), self.Rk @ ud + self.Rc @ udd)

    def initialize(self):
        self._ud_prev = self._ud
        self.output = self._interface(self._u, self._ud, np.zeros(2))

    def step(self, t, h):
        udd = (self._ud - self._ud_prev) / h
        self._ud_prev = self._ud
        self.output = self._interface(self._u + self._ud * h + udd * h**2 / 2, self._ud + udd * h, udd)


# ---- the Jacobi co-simulation --------------------------------------------------------------------
class JacobiMetro:
    """Whole metro as a Jacobi co-simulation: every part reads the others' outputs of the
    current communication point (published at the end of their previous step), then all step.

    Parameters
    ----------
    p : ParameterSet
        Metro parameters.
    V : float
        Speed, m/s.
    h : float
        Macro step, s.
    rail : SmoothRail
        Rail input of wheelsets 1..4.
    y0 : float
        Initial lateral offset of wheelset1, m.
    car_acceleration : bool
        Pass the car body acceleration to the bogies (velocity extrapolation).
    contact : type
        Contact part class (``LinearContact`` or a variant).
    """

    def __init__(self, p, V, h, rail, y0=Y0_WHEELSET1, car_acceleration=True, contact=None):
        self.h, self.rail, self.car_acc = h, rail, car_acceleration
        self.car = CarBody(p)
        x0 = np.zeros(26)
        x0[5] = y0                                    # wheelset1.y of the front bogie
        self.bogies = [TrailerBogie(p, p.l_s, V, x0), TrailerBogie(p, -p.l_s, V)]
        self.contacts = [(contact or LinearContact)(p, V) for _ in WHEELSETS]
        self.t = 0.0

    def _car_inputs(self):
        q, qd = self.car.state
        return q, qd, (self.car.acceleration if self.car_acc else None)

    def _feed_contacts(self):
        u, ud = self.rail(self.t)
        for k, c in enumerate(self.contacts):
            c.set_inputs(self.bogies[k // 2].wheelset_state(k % 2 + 1), u[k], ud[k])

    def _contact_pair(self, b):
        return [self.contacts[2 * b].output, self.contacts[2 * b + 1].output]

    def initialize(self):
        self._feed_contacts()
        for c in self.contacts:
            c.initialize()
        q, qd, qdd = self._car_inputs()
        for b, bogie in enumerate(self.bogies):
            bogie.initialize(q, qd, self._contact_pair(b), qdd)
        self.car.initialize([b.secondary_interface() for b in self.bogies])

    def step(self):
        # read every output of this communication point first (Jacobi), then step all parts
        secondary = [b.secondary_interface() for b in self.bogies]
        contacts = [self._contact_pair(b) for b in range(len(self.bogies))]
        q, qd, qdd = self._car_inputs()
        self._feed_contacts()
        self.car.step(self.t, self.h, secondary)
        for bogie, pair in zip(self.bogies, contacts):
            bogie.step(self.t, self.h, q, qd, pair, qdd)
        for c in self.contacts:
            c.step(self.t, self.h)
        self.t += self.h

    def record(self):
        """Current values in the reference's labels (``carbody.y``, ``bogie2.psi_dot`` ...)."""
        out = self.car.outputs()
        for b, bogie in enumerate(self.bogies):
            q, qd = bogie.state
            acc = bogie.rate[13:]
            names = [f"bogie{b + 1}.{c}" for c in COORDS] + \
                    [f"wheelset{2 * b + k}.{c}" for k in (1, 2) for c in ("y", "z", "phi", "psi")]
            for i, n in enumerate(names):
                out[n], out[f"{n}_dot"], out[f"{n}_ddot"] = q[i], qd[i], acc[i]
        return out

    def run(self, t_end):
        """Simulate to ``t_end`` (s); return a :class:`Table` sampled every macro step."""
        self.initialize()
        n = int(round(t_end / self.h))
        rows = [self.record()]
        for _ in range(n):
            self.step()
            rows.append(self.record())
            if not np.isfinite(rows[-1]["carbody.y"]):
                break
        cols = list(rows[0])
        values = np.array([[r[c] for c in cols] for r in rows])
        data = np.column_stack([np.arange(len(rows)) * self.h, values])
        return Table(["time"] + cols, data, {"h": self.h})


# ---- monolithic reference ---------------------------------------------------------------------
def wheelset_positions(p):
    return [p.l_s + p.l_p, p.l_s - p.l_p, -p.l_s + p.l_p, -p.l_s - p.l_p]


def reference_response(p, V, t_end, rail, y0=Y0_WHEELSET1):
    """Exact ZOH response with the rail sampled at mid-step of ``H_REF`` (second order in ``H_REF``)."""
    model = MetroModel(p)
    n = int(round(t_end / H_REF))
    u, ud = zip(*(rail((k + 0.5) * H_REF) for k in range(n + 1)))
    x0 = np.zeros(model.n_states)
    x0[model.labels.index("wheelset1.y")] = y0
    return simulate(model, V, H_REF, n, rail=np.array(u).reshape(n + 1, -1),
                    rail_rate=np.array(ud).reshape(n + 1, -1), x0=x0)


def nrmse(cosim: Table, mono: Table, name: str) -> float:
    """RMS(cosim - mono) / RMS(mono) of one signal on the co-simulation's time grid."""
    stride = int(round(cosim.meta["h"] / H_REF))
    n = len(cosim)
    ref = mono[name][: (n - 1) * stride + 1: stride]
    return float(np.sqrt(np.mean((cosim[name] - ref) ** 2) / np.mean(ref**2)))


_CACHE = {}


def compare(speed_kmh, h, t_end=10.0, pset=None, **kw):
    """NRMSE per signal of the co-simulation at ``h`` vs the reference (cached)."""
    p = pset or params.load("metro")
    V = speed_kmh * KMH
    rail = SmoothRail(V, wheelset_positions(p))
    key = (speed_kmh, t_end, p.f33)
    if key not in _CACHE:
        _CACHE[key] = reference_response(p, V, t_end, rail)
    cos = JacobiMetro(p, V, h, rail, **kw).run(t_end)
    return {s: nrmse(cos, _CACHE[key], s) for s in SIGNALS}, cos, _CACHE[key]


# ======================================================================================
# (a) the parts' matrices against the monolithic model's blocks
# ======================================================================================
@pytest.fixture(scope="module")
def metro():
    p = params.load("metro")
    return p, MetroModel(p)


def _bogie_dofs(model, bogie, wheelsets):
    lab = model.labels
    return ([lab.index(f"{bogie}.{c}") for c in COORDS]
            + [lab.index(f"{w}.{c}") for w in wheelsets for c in ("y", "z", "phi", "psi")])


def _car_dofs(model):
    return [model.labels.index(f"carbody.{c}") for c in COORDS]


def _assemble_from_parts(p, V, model):
    """Global (M, C, K) of the vehicle assembled from the parts' own matrices and the contacts."""
    n = model.n_dof
    M, C, K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    car = _car_dofs(model)
    M[car, car] = CarBody(p).mass
    Kc, Cc, _, _ = contact_matrices(p, V)
    for name, x_b, ws in (("bogie1", p.l_s, WHEELSETS[:2]), ("bogie2", -p.l_s, WHEELSETS[2:])):
        bogie = TrailerBogie(p, x_b, V)
        idx = _bogie_dofs(model, name, ws)
        Mb, Cb, Kb = bogie.internal_matrices()
        j = bogie.force_jacobians()
        for A, own, bc, cb, cc in ((K, Kb, j["bc"][:, :5], j["cb"][:, :13], j["cc"][:, :5]),
                                   (C, Cb, j["bc"][:, 5:], j["cb"][:, 13:], j["cc"][:, 5:])):
            A[np.ix_(idx, idx)] += own
            A[np.ix_(idx, car)] -= bc
            A[np.ix_(car, idx)] -= cb
            A[np.ix_(car, car)] -= cc
        M[np.ix_(idx, idx)] += Mb
        for k in (5, 9):   # contact on the bogie's wheelsets
            w = [idx[i] for i in range(k, k + 4)]
            K[np.ix_(w, w)] += Kc
            C[np.ix_(w, w)] += Cc
    return M, C, K


@pytest.mark.parametrize("speed_kmh", [15, 90])
def test_parts_assemble_to_the_monolithic_matrices(metro, speed_kmh):
    p, model = metro
    V = speed_kmh * KMH
    M_ref, C_ref, K_ref, _, _ = model.matrices(V)
    M, C, K = _assemble_from_parts(p, V, model)
    assert np.allclose(M, M_ref, rtol=0, atol=1e-9)
    assert np.allclose(K, K_ref, rtol=0, atol=1e-12 * np.abs(K_ref).max())
    assert np.allclose(C, C_ref, rtol=0, atol=1e-12 * np.abs(C_ref).max())


@pytest.mark.parametrize("bogie, sign, wheelsets",
                         [("bogie1", 1, WHEELSETS[:2]), ("bogie2", -1, WHEELSETS[2:])])
def test_bogie_internal_matrices_are_the_reference_blocks_with_the_car_fixed(metro, bogie, sign, wheelsets):
    p, model = metro
    V = 50 * KMH
    _, C_ref, K_ref, _, _ = model.matrices(V)
    idx = _bogie_dofs(model, bogie, wheelsets)
    Kc, Cc, _, _ = contact_matrices(p, V)
    M, C, K = TrailerBogie(p, sign * p.l_s, V).internal_matrices()
    for k in (5, 9):
        K[k:k + 4, k:k + 4] += Kc
        C[k:k + 4, k:k + 4] += Cc
    assert np.allclose(K, K_ref[np.ix_(idx, idx)], rtol=0, atol=1e-12 * np.abs(K_ref).max())
    assert np.allclose(C, C_ref[np.ix_(idx, idx)], rtol=0, atol=1e-12 * np.abs(C_ref).max())
    wheelset = [p.m_w, p.m_w, p.I_wx, p.I_wz]
    assert np.allclose(np.diag(M), [p.m_b, p.m_b, p.I_bx, p.I_by, p.I_bz] + wheelset * 2)


def test_secondary_interface_jacobian_is_the_reference_coupling(metro):
    p, model = metro
    _, C_ref, K_ref, _, _ = model.matrices(50 * KMH)
    car = _car_dofs(model)
    J = sum(TrailerBogie(p, s * p.l_s, 50 * KMH).secondary_interface().J for s in (1, -1))
    # the car body has no element of its own: its whole K, C block comes from the secondaries
    assert np.allclose(-J[:, :5], K_ref[np.ix_(car, car)], rtol=0, atol=1e-12 * np.abs(K_ref).max())
    assert np.allclose(-J[:, 5:], C_ref[np.ix_(car, car)], rtol=0, atol=1e-12 * np.abs(C_ref).max())
    # roll: 4 air springs' preload m_c g / 4 at h_cs below the car CG soften the roll stiffness
    j = TrailerBogie(p, p.l_s, 50 * KMH).force_jacobians()
    assert -j["cc"][2, 2] == pytest.approx(2 * p.K_sz * p.d_s**2 + 2 * p.K_sy * p.h_cs**2
                                           + p.K_cpy * p.h_cs**2 + p.K_sphi - p.m_c * p.g / 2 * p.h_cs)


def test_secondary_interface_reproduces_the_element_forces():
    p = params.load("metro")
    rng = np.random.default_rng(3)
    bogie = TrailerBogie(p, -p.l_s, 20.0, x0=rng.normal(size=26) * 1e-3)
    xc, xcd = rng.normal(size=10) * 1e-3, rng.normal(size=10) * 1e-3
    contacts = [ForceInterface.zero(4, 4)] * 2
    bogie.initialize(xc[:5], xc[5:], contacts)
    iface = bogie.secondary_interface()
    x_other = rng.normal(size=10) * 1e-3
    assert np.allclose(iface(x_other), bogie.forces(bogie.x, x_other)[1], rtol=1e-12, atol=1e-9)
    # Fdot is the force rate due to the bogie's own motion, by finite difference along its rate
    eps = 1e-6
    dF = (bogie.forces(bogie.x + eps * bogie.rate, xc)[1] - bogie.forces(bogie.x, xc)[1]) / eps
    assert np.allclose(iface.Fdot, dF, rtol=1e-6, atol=1e-6)
    # and the port dictionary carries the same interface
    back = interface_from_ports(bogie.outputs(), "secondary", SECONDARY_FORCES, COORDS)
    for a, b in ((back.F0, iface.F0), (back.J, iface.J), (back.lin, iface.lin), (back.Fdot, iface.Fdot)):
        assert np.array_equal(a, b)


def test_rigid_yaw_of_the_whole_vehicle_loads_no_body():
    p = params.load("metro")
    psi = 1e-3
    F_car = np.zeros(5)
    for sign in (1, -1):
        bogie = TrailerBogie(p, sign * p.l_s, 20.0)
        x_b = sign * p.l_s
        # yaw about the car CG: the bogie and its wheelsets translate by psi x as well
        q = np.zeros(13)
        q[[0, 4]] = psi * x_b, psi
        q[[5, 8]] = psi * (x_b + p.l_p), psi
        q[[9, 12]] = psi * (x_b - p.l_p), psi
        Fb, Fc = bogie.forces(np.concatenate([q, np.zeros(13)]), np.r_[0, 0, 0, 0, psi, np.zeros(5)])
        assert np.allclose(Fb, 0, atol=1e-6)
        F_car += Fc
    # a bogie's two air-spring preloads P = m_c g / 4 give the car a roll moment P psi x_b
    # (the psi-phi term of the rise); front and rear cancel, as in the monolithic model
    assert np.allclose(Fc, [0, 0, -p.m_c * p.g / 4 * psi * p.l_s, 0, 0], rtol=1e-12)
    assert np.allclose(F_car, 0, atol=1e-6)


def test_bogie_refuses_bad_arguments():
    p = params.load("metro")
    with pytest.raises(ValueError, match="speed V"):
        TrailerBogie(p, p.l_s, 0.0)
    with pytest.raises(ValueError, match="x_b"):
        TrailerBogie(p, float("nan"), 10.0)
    bogie = TrailerBogie(p, p.l_s, 10.0)
    with pytest.raises(ValueError, match="contact interfaces"):
        bogie.step(0.0, 1e-3, np.zeros(5), np.zeros(5), [ForceInterface.zero(4, 4)])
    with pytest.raises(ValueError, match="starts at"):
        bogie.step(1.0, 1e-3, np.zeros(5), np.zeros(5), [ForceInterface.zero(4, 4)] * 2)


# ======================================================================================
# (d) the car body alone
# ======================================================================================
def test_carbody_under_constant_force_is_a_free_body():
    p = params.load("metro")
    car = CarBody(p)
    F = np.array([1e3, -2e3, 5e2, 3e2, -4e2])              # N, N, N m, N m, N m
    iface = ForceInterface(F, np.zeros((5, 10)), np.zeros(10), np.zeros(5))
    h, n = 0.01, 150
    for k in range(n):
        car.step(k * h, h, [iface])
    t = n * h
    mass = np.array([p.m_c, p.m_c, p.I_cx, p.I_cy, p.I_cz])
    q, qd = car.state
    assert np.allclose(q, F * t**2 / (2 * mass), rtol=1e-10)
    assert np.allclose(qd, F * t / mass, rtol=1e-10)
    assert np.allclose(car.acceleration, F / mass, rtol=1e-12)
    out = car.outputs()
    assert out["carbody.y_ddot"] == pytest.approx(F[0] / p.m_c) and out["carbody.psi"] == pytest.approx(q[4])


def test_carbody_force_ramp_and_spring_are_exact():
    p = params.load("metro")
    car = CarBody(p)
    # a spring k to ground in y and a force ramp Fdot: exact for any step
    k, Fdot, h = 1e6, 2e4, 0.05
    J = np.zeros((5, 10))
    J[0, 0] = -k
    for n in range(20):
        iface = ForceInterface(np.array([Fdot * n * h, 0, 0, 0, 0]) - k * car.x[0] * np.eye(5)[0], J,
                               car.x, np.r_[Fdot, 0, 0, 0, 0])
        car.step(n * h, h, [iface])
    w, t = np.sqrt(k / p.m_c), 20 * h
    y = Fdot / k * (t - np.sin(w * t) / w)                  # m y'' + k y = Fdot t, y(0) = y'(0) = 0
    assert car.state[0][0] == pytest.approx(y, rel=1e-9)


# ======================================================================================
# (b) Jacobi co-simulation at 1 ms against the monolithic model; (c) stability and order
# ======================================================================================
@pytest.mark.parametrize("speed_kmh", [15, 50, 90])
def test_jacobi_cosimulation_matches_monolithic(speed_kmh):
    err, cos, mono = compare(speed_kmh, 1e-3)
    assert max(err.values()) < 0.01, err
    # the comparison is not trivially small: the vehicle actually moves
    assert np.sqrt(np.mean(mono["wheelset1.y"] ** 2)) > 1e-4


def test_jacobi_is_stable_at_4ms_and_second_order():
    h_list = (4e-3, 2e-3, 1e-3, 5e-4)
    errs = [compare(15, h, t_end=5.0)[0] for h in h_list]
    for e in errs:
        assert all(np.isfinite(v) and v < 0.05 for v in e.values()), e
    for s in ("carbody.y", "bogie1.y", "wheelset1.y"):
        orders = [np.log2(a[s] / b[s]) for a, b in zip(errs, errs[1:])]
        assert min(orders) > 1.6, (s, orders)


def _creep_time_constant(p, V):
    """Fastest contact mode: yaw creep damping 2 a^2 f33 / V on the wheelset yaw inertia, s."""
    return p.I_wz * V / (2 * p.a**2 * p.f33)


@pytest.mark.parametrize("h", [1e-3, 4e-3])
def test_stiff_contact_stays_bounded_at_15kmh(h):
    # the stiffest contact the seed offers: f33 as printed (10x the corrected value) is stable at 15 km/h
    p = params.load("metro", variant="seed-printed")
    assert _creep_time_constant(p, 15 * KMH) < 3e-5          # 0.02 ms, 50-200 times below h
    err, cos, mono = compare(15, h, pset=p)
    assert np.all(np.isfinite(cos.data))
    for s in SIGNALS:
        assert np.max(np.abs(cos[s])) < 1.02 * np.max(np.abs(mono[s])), s
    # bounded to the end: the last second's error is no larger than the run's RMS error allows
    tail = cos["time"] > 9.0
    ref = mono["wheelset1.y"][:: int(round(h / H_REF))][tail]
    assert np.sqrt(np.mean((cos["wheelset1.y"][tail] - ref) ** 2)) < 0.01 * np.sqrt(np.mean(ref**2))


class HeldContact(LinearContact):
    """The same contact with its force held over the step (no Jacobian): explicit coupling."""

    def _interface(self, u, ud, udd):
        iface = super()._interface(u, ud, udd)
        return ForceInterface(iface.F0, np.zeros_like(self.J), iface.lin, iface.Fdot)


def test_explicit_contact_coupling_diverges_at_1ms():
    """Why the contact Jacobian must enter the bogie's system matrix."""
    p = params.load("metro")
    V = 15 * KMH
    cos = JacobiMetro(p, V, 1e-3, SmoothRail(V, wheelset_positions(p)), contact=HeldContact).run(0.05)
    assert not np.all(np.abs(cos["wheelset1.y"]) < 1.0)


class RailRateOnlyContact(LinearContact):
    """Variant whose Fdot omits d F / d rail_dot . rail_ddot (for docs/coupling.md)."""

    def _interface(self, u, ud, udd):
        iface = super()._interface(u, ud, udd)
        return ForceInterface(iface.F0, self.J, iface.lin, self.Rk @ ud)


def _row(label, e):
    return f"| {label} | " + " | ".join(f"{e[s]:.2e}" for s in SIGNALS) + " |"


if __name__ == "__main__":
    head = " | ".join(SIGNALS)
    for v in (15, 90):
        print(f"\nconvergence at {v} km/h, 10 s\n| h (ms) | {head} |")
        for h in (4e-3, 2e-3, 1e-3, 5e-4):
            print(_row(f"{h * 1e3:g}", compare(v, h)[0]))
    print(f"\nh = 1 ms, 10 s\n| speed (km/h) | {head} |")
    for v in (15, 50, 90):
        print(_row(str(v), compare(v, 1e-3)[0]))
    print(f"\nablations at 90 km/h, 10 s\n| variant, h | {head} |")
    for h in (4e-3, 1e-3):
        print(_row(f"car velocity held, {h * 1e3:g} ms", compare(90, h, car_acceleration=False)[0]))
        e = compare(90, h, contact=RailRateOnlyContact)[0]
        print(_row(f"contact Fdot without rail_ddot, {h * 1e3:g} ms", e))
