"""Metro 31-DOF linear model: physics checks independent of how the matrices were typed in."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import params
from cosim.reference.metro import MetroModel, WHEELSETS, contact_matrices, wheelset_load
from cosim.reference.response import simulate
from cosim.reference import stability as st

KMH = 1 / 3.6


@pytest.fixture(scope="module")
def model():
    return MetroModel(params.load("metro"))


def test_31_dof_in_seed_order(model):
    assert model.n_dof == 31 and model.n_states == 62
    assert model.labels[:4] == ["wheelset1.y", "wheelset1.z", "wheelset1.phi", "wheelset1.psi"]
    assert model.labels[-5:] == ["carbody.y", "carbody.z", "carbody.phi", "carbody.theta", "carbody.psi"]


def test_suspension_matrices_symmetric_psd(model):
    K, C = model.suspension_matrices()
    for A in (K, C):
        assert np.allclose(A, A.T, rtol=0, atol=1e-9 * np.abs(A).max())
        assert np.linalg.eigvalsh(A).min() > -1e-9 * np.abs(A).max()


def _rigid_motions(model):
    """Rigid translations/rotations of the whole vehicle about the rail-level origin,
    plus each bogie pitching with its wheelsets about its secondary pivot."""
    g, p = model.geometry, model.p
    pos = {b.name: b.position for b in model._susp.bodies}
    vecs = []

    def vec(fn):
        v = np.zeros(model.n_dof)
        for (body, c), i in model._susp.index.items():
            v[i] = fn(body, c, pos[body])
        return v

    vecs.append(vec(lambda b, c, P: 1.0 if c == "y" else 0.0))
    vecs.append(vec(lambda b, c, P: 1.0 if c == "z" else 0.0))
    vecs.append(vec(lambda b, c, P: {"phi": 1.0, "y": -P[2]}.get(c, 0.0)))      # roll about x axis at rail level
    vecs.append(vec(lambda b, c, P: {"theta": 1.0, "z": -P[0]}.get(c, 0.0)))    # pitch about y axis
    vecs.append(vec(lambda b, c, P: {"psi": 1.0, "y": P[0]}.get(c, 0.0)))       # yaw about z axis
    for bogie, ws in (("bogie1", WHEELSETS[:2]), ("bogie2", WHEELSETS[2:])):
        xb = g.x_bogie[bogie]
        vecs.append(vec(lambda b, c, P: (1.0 if (b == bogie and c == "theta") else
                                         -(P[0] - xb) if (b in ws and c == "z") else 0.0)))
    return np.array(vecs).T


def test_free_vehicle_has_exactly_the_rigid_body_modes(model):
    K, C = model.suspension_matrices()
    R = _rigid_motions(model)
    scale = np.abs(K).max()
    assert np.abs(K @ R).max() < 1e-9 * scale
    assert np.abs(C @ R).max() < 1e-9 * np.abs(C).max()
    # and nothing else is free: nullity is exactly 5 rigid motions + 2 bogie-pitch mechanisms
    assert np.linalg.matrix_rank(K, tol=1e-10 * scale) == model.n_dof - 7
    assert np.linalg.matrix_rank(R) == 7


def test_static_vertical_force_matches_series_stiffness(model):
    p = model.p
    _, _, K, _, _ = model.matrices(50 * KMH)
    F = 1.0e4
    f = np.zeros(model.n_dof)
    f[model.labels.index("carbody.z")] = -F
    q = np.linalg.solve(K, f)
    k_series = 1 / (1 / (4 * p.K_sz) + 1 / (16 * p.K_pz) + 1 / (8 * p.K_rz))
    assert q[model.labels.index("carbody.z")] == pytest.approx(-F / k_series, rel=1e-9)
    lateral = [i for i, l in enumerate(model.labels) if l.endswith((".y", ".phi", ".psi"))]
    assert np.abs(q[lateral]).max() < 1e-15


def test_lateral_and_vertical_decouple(model):
    """The vehicle is symmetric about its x-z plane: (y, phi, psi) never couple with (z, theta)."""
    M, C, K, Rk, Rc = model.matrices(90 * KMH)
    lat = [i for i, l in enumerate(model.labels) if l.endswith((".y", ".phi", ".psi"))]
    ver = [i for i, l in enumerate(model.labels) if l.endswith((".z", ".theta"))]
    for A in (K, C):
        assert np.abs(A[np.ix_(lat, ver)]).max() == 0 and np.abs(A[np.ix_(ver, lat)]).max() == 0


def _free_wheelset_wavelength(p, V):
    M = np.diag([p.m_w, p.m_w, p.I_wx, p.I_wz])
    Kc, Cc, _, _ = contact_matrices(p, V)
    n = 4
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, Kc), -np.linalg.solve(M, Cc)]])
    ev = np.linalg.eigvals(A)
    kin = ev[(np.abs(ev) < 50) & (ev.imag > 1e-9)]
    return 2 * np.pi * V / kin.imag.min()


def test_klingel_wavelength_of_a_free_wheelset(model):
    p = model.p
    lam, a, r0 = p["lambda"], p.a, p.r0
    klingel = 2 * np.pi * np.sqrt(r0 * a / lam)
    got = _free_wheelset_wavelength(p, 1.0)
    assert got == pytest.approx(klingel, rel=0.02)
    # the 1.4 % left is the roll-rate share of the lateral creepage: with roll following
    # phi = lambda y / a, y' is multiplied by (1 + (r0 + a lambda) lambda / a)
    corrected = klingel * np.sqrt(1 + (r0 + a * lam) * lam / a)
    assert got == pytest.approx(corrected, rel=0.003)
    # and the kinematic wavelength does not depend on the speed
    assert _free_wheelset_wavelength(p, 3.0) == pytest.approx(got, rel=0.002)
    # rigid-contact limit without spin creep: the roll-rate term (1.4 %) resolved 700 times over
    # (what is left above, -0.16 %, is the rails' elasticity)
    rigid = _beyond_bounds(p.with_values({"f12": 0.0, "f22": 0.0}), K_rz=p.K_rz * 1e4)
    assert _free_wheelset_wavelength(rigid, 1.0) == pytest.approx(corrected, rel=2e-5)


def _beyond_bounds(p, **values):
    """``p`` with values past their kind's plausible upper bound (cosim.params.KINDS refuses a
    rail stiffness above 1e10 N/m from users): the rigid-rail limit of an analytic test only."""
    from dataclasses import replace
    recs = {r.name: replace(r, value=values[r.name]) if r.name in values else r for r in p.records()}
    return params.ParameterSet(p.vehicle, p.origin, recs)


@pytest.mark.parametrize("lam", [0.05, 0.3])
def test_gravitational_stiffness_of_the_wheelset_on_rails(model, lam):
    """Rigid-contact limit, quasi-static: with bounce and roll free to settle on the rails,
    the lateral restoring stiffness is W d^2 z / dy^2 of the wheelset centre's rise.

    The rise follows from the penetration functions of docs/metro_model.md ("normal contact"),
    not from the matrices: delta_L = lam y - z - a phi + phi y + lam phi z + (lam a / 2) phi^2
    and its mirror image delta_R; delta_L = delta_R = 0 gives phi = lam y / a + O(y^3) and
    z = phi y + (lam a / 2) phi^2 = (lam / a) (1 + lam^2 / 2) y^2, so k = 2 W lam / a (1 + lam^2 / 2).
    The lam^2 / 2 part is the preload term W lam a of the roll row: dropping it moves k by
    lam^2 / 2 (0.125 % at the metro's 0.05, 4.5 % at 0.3), flipping its sign by twice that.
    Rails 1e7 times stiffer make the elastic correction W / (4 K_rz a lam) < 1e-6; the tolerance
    (2e-5) is below a fiftieth of the term's smallest effect.
    """
    p = _beyond_bounds(model.p.with_values({"f12": 0.0, "lambda": lam}), K_rz=model.p.K_rz * 1e7)  # no spin creep
    Kc, _, _, _ = contact_matrices(p, 20.0)
    Kn = Kc[:3, :3]
    k_eff = Kn[0, 0] - Kn[0, 1:] @ np.linalg.solve(Kn[1:, 1:], Kn[1:, 0])
    W = wheelset_load(p)
    k_geometry = 2 * W * lam / p.a * (1 + lam**2 / 2)
    assert k_eff == pytest.approx(k_geometry, rel=2e-5)
    assert abs(k_eff - 2 * W * lam / p.a) > 50 * 2e-5 * k_geometry   # the term is resolved


def test_gyroscopic_coupling_is_skew_and_proportional_to_speed(model):
    p0 = model.p
    m0 = MetroModel(p0.with_values({"I_wy": 1e-9}))
    for V in (10.0, 30.0):
        G = model.matrices(V)[1] - m0.matrices(V)[1]
        assert np.allclose(G, -G.T, atol=1e-9)
        i, j = model.labels.index("wheelset1.phi"), model.labels.index("wheelset1.psi")
        assert G[i, j] == pytest.approx(-p0.I_wy * V / p0.r0, rel=1e-6)


def test_creep_damping_scales_as_one_over_speed(model):
    p = model.p.with_values({"I_wy": 1e-12})
    _, C1, _, _ = contact_matrices(p, 10.0)
    _, C2, _, _ = contact_matrices(p, 20.0)
    Cn = p.C_rz * 2 * p.a**2
    # creep part: everything except the rail-damping entries
    assert (C1[3, 3]) == pytest.approx(2 * (C2[3, 3]), rel=1e-12)
    assert C1[0, 0] - 2 * p.C_rz * p["lambda"] ** 2 == pytest.approx(2 * (C2[0, 0] - 2 * p.C_rz * p["lambda"] ** 2))
    assert C1[2, 2] - Cn == pytest.approx(2 * (C2[2, 2] - Cn))


def test_seed_creep_terms_reproduced(model):
    """Compare the lateral and yaw rows with seed 001 eqs. 17 and 21 (which are right)."""
    p = model.p
    V = 25.0
    Kc, Cc, _, _ = contact_matrices(p, V)
    a, lam, r0 = p.a, p["lambda"], p.r0
    assert Cc[0, 0] - 2 * p.C_rz * lam**2 == pytest.approx(2 * p.f11 / V)
    assert Kc[0, 3] == pytest.approx(-2 * p.f11)          # +2 f11 psi on the right-hand side
    assert Cc[0, 3] == pytest.approx(2 * p.f12 / V)
    assert Kc[3, 0] == pytest.approx(2 * p.f33 * a * lam / r0)
    assert Cc[3, 3] == pytest.approx(2 * (p.f22 + a**2 * p.f33) / V)
    assert Kc[3, 3] == pytest.approx(2 * p.f12)
    assert Cc[3, 0] == pytest.approx(-2 * p.f12 / V)


def test_time_response_is_exact_for_held_input(model):
    V = 90 * KMH
    h, n = 1e-3, 500
    rail = np.zeros((n + 1, 8))
    rail[:, 0::2] = 0.002                     # 2 mm lateral step under every wheelset
    t = simulate(model, V, h, n, rail=rail)
    A, B = model.state_space(V)
    w = np.concatenate([rail[0], np.zeros(8)])
    sol = solve_ivp(lambda _, x: A @ x + B @ w, (0, n * h), np.zeros(A.shape[0]), method="Radau",
                    rtol=1e-10, atol=1e-13, t_eval=t["time"])
    i = model.labels.index("carbody.y")
    assert np.max(np.abs(t["carbody.y"] - sol.y[i])) < 1e-8
    # the step size does not matter for a held input
    t2 = simulate(model, V, h / 2, 2 * n, rail=np.repeat(rail, 2, axis=0)[: 2 * n + 1])
    assert np.max(np.abs(t2["wheelset1.y"][::2] - t["wheelset1.y"])) < 1e-12
    assert set(["time", "carbody.y_ddot", "wheelset4.psi_dot"]) <= set(t.columns)


def test_critical_speed_brackets_a_zero_crossing(model):
    cs = st.critical_speed(model, 5, 600)
    assert cs.speed_kmh is not None
    assert st.max_real_part(model, (cs.speed_kmh - 0.1) * KMH) < 0 < st.max_real_part(model, (cs.speed_kmh + 0.1) * KMH)


def test_hunting_wavelength_is_the_spatial_period_of_a_simulated_hunting_motion(model):
    """The critical mode's wavelength against the distance the vehicle runs per cycle of a
    time-domain hunting motion (exact linear response from an offset of wheelset 1, zero
    crossings of wheelset1.y), and between the two classic bounds: Klingel's free wheelset
    2 pi sqrt(r0 a / lambda) and the rigid bogie's L_w sqrt(1 + (l_p / a)^2) (Wickens)."""
    cs = st.critical_speed(model, 5, 600)
    V = cs.speed_kmh * KMH
    h, n = 1e-3, 2000
    x0 = np.zeros(model.n_states)
    x0[model.labels.index("wheelset1.y")] = 1e-3
    y = simulate(model, V, h, n, x0=x0)["wheelset1.y"][n // 2:]       # after the fast transients
    down = np.flatnonzero((y[:-1] > 0) & (y[1:] <= 0))
    t = (down + y[down] / (y[down] - y[down + 1])) * h                   # interpolated crossings
    period = np.mean(np.diff(t))
    assert len(down) >= 4
    assert cs.wavelength_m == pytest.approx(V * period, rel=0.01)
    p = model.p
    klingel = 2 * np.pi * np.sqrt(p.r0 * p.a / p["lambda"])
    assert klingel < cs.wavelength_m < klingel * np.sqrt(1 + (p.l_p / p.a) ** 2)
