"""Power bogie (seed 000) linear model: checks independent of how the matrices were assembled.

Expected values come from the geometry, the seed's un-garbled equations (1, 2, 6-11) and
textbook results (Klingel, a Maxwell element); none is a stored output of the model.
"""
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from cosim import params
from cosim.reference.assembly import Body, System
from cosim.reference.power_bogie import (BODIES, NODES, DamperChain, PowerBogieModel, add_damper_chain,
                                         axle_load, wheel_load)

KMH = 1 / 3.6
#: elements whose ground end is the car body: removing them frees the bogie
GROUND = {"K_2x": 0, "K_2y": 0, "C_2x": 0, "C_2y": 0, "C_s": 0, "C_t": 0}


@pytest.fixture(scope="module")
def p():
    return params.load("power-bogie")


@pytest.fixture(scope="module")
def model(p):
    return PowerBogieModel(p)


def finite_eigenvalues(A, E):
    """Finite generalised eigenvalues of ``E x' = A x``; infinite ones have beta ~ 0."""
    alpha, beta = scipy.linalg.eig(A, E, right=False, homogeneous_eigvals=True)
    keep = np.abs(beta) > 1e-9 * np.abs(alpha)
    return alpha[keep] / beta[keep]


def unit(model, label):
    v = np.zeros(model.n_dof)
    v[model.labels.index(label)] = 1.0
    return v


# ---- structure ------------------------------------------------------------------------------
def test_30_variables_in_seed_order(model):
    assert model.n_dof == 30 and model.n_states == 36
    assert model.labels[:14] == [f"{b}.{c}" for b in BODIES for c in ("y", "psi")]
    assert model.labels[14:] == [f"{n}.y" for n in NODES]
    assert model.input_labels == ["track.wheelset1.y", "track.wheelset2.y"]
    assert len(model.state_labels) == 36 and model.state_labels[28] == "y_e1-y_e2"
    # the nodes carry no mass: the model is a descriptor system
    M = model.mass_matrix
    assert np.count_nonzero(np.diag(M)) == 14


def test_suspension_matrices_symmetric_psd(model):
    K, C = model.suspension_matrices()
    for A in (K, C):
        assert np.allclose(A, A.T, rtol=0, atol=1e-12 * np.abs(A).max())
        assert np.linalg.eigvalsh(A).min() > -1e-9 * np.abs(A).max()


def test_invalid_speed_is_refused(model):
    for V in (0.0, -10.0, float("nan")):
        with pytest.raises(ValueError, match="V"):
            model.matrices(V)


def test_zero_end_stiffness_is_refused(p):
    with pytest.raises(ValueError, match="K_dm"):
        PowerBogieModel(p.with_values({"K_dm": 0}))


# ---- rigid-body modes of the free bogie ----------------------------------------------------------
def rigid_motion(model, p, y0, psi):
    """Rigid lateral translation y0 and yaw psi (about the frame centre) of the whole bogie,
    built from the global geometry; damper nodes follow their attachment point, nodes on the
    car body side stay at zero."""
    x_cg = {"frame": 0.0, "motor1": p.a2 + p.a4, "motor2": -(p.a2 + p.a4), "gearbox1": p.a3 + p.a5,
            "gearbox2": -(p.a3 + p.a5), "wheelset1": p.a, "wheelset2": -p.a}
    lat = lambda x: y0 + psi * x            # noqa: E731  lateral displacement at global x
    lon = lambda y: -psi * y                # noqa: E731  longitudinal displacement at global y
    node = {"x_s1": 0.0, "x_s2": lon(p.b3), "x_s3": 0.0, "x_s4": lon(-p.b3),
            "y_d1": lat(p.a1), "y_d2": 0.0, "y_d3": lat(-p.a1), "y_d4": 0.0}
    node.update({f"y_e{i}": lat(p.a2) for i in range(1, 5)})
    node.update({f"y_e{i}": lat(-p.a2) for i in range(5, 9)})
    v = np.zeros(model.n_dof)
    for b, x in x_cg.items():
        v[model.labels.index(f"{b}.y")] = lat(x)
        v[model.labels.index(f"{b}.psi")] = psi
    for n, d in node.items():
        v[model.labels.index(f"{n}.y")] = d
    return v


def test_free_bogie_has_exactly_two_rigid_body_modes(p):
    pf = p.with_values(GROUND)
    free = PowerBogieModel(pf)
    K, C = free.suspension_matrices()
    R = np.column_stack([rigid_motion(free, pf, 1.0, 0.0), rigid_motion(free, pf, 0.0, 1.0)])
    assert np.abs(K @ R).max() < 1e-9 * np.abs(K).max()
    assert np.abs(C @ R).max() < 1e-9 * np.abs(C).max()
    ev = np.linalg.eigvalsh(K)
    assert np.sum(ev < 1e-9 * ev.max()) == 2


def test_seed_literal_kinematics_constrain_the_rigid_yaw(p):
    """Documented deviation: with the motor/gearbox longitudinal translations held at zero and
    the coupling on CG coordinates (as the seed prints them), a rigid yaw is not free."""
    pf = p.with_values(GROUND)
    lit = PowerBogieModel(pf, seed_literal=True)
    K, _ = lit.suspension_matrices()
    assert np.abs(K @ rigid_motion(lit, pf, 1.0, 0.0)).max() < 1e-9 * np.abs(K).max()
    assert np.abs(K @ rigid_motion(lit, pf, 0.0, 1.0)).max() > 1e-4 * np.abs(K).max()


def test_suspension_is_mirror_symmetric_fore_and_aft(model):
    """x -> -x maps motor1 <-> motor2 etc., keeps y and flips yaw and longitudinal strokes."""
    swap = {"motor1": "motor2", "gearbox1": "gearbox2", "wheelset1": "wheelset2",
            "y_e1": "y_e5", "y_e2": "y_e6", "y_e3": "y_e7", "y_e4": "y_e8", "y_d1": "y_d3", "y_d2": "y_d4"}
    swap.update({v: k for k, v in swap.items()})
    P = np.zeros((model.n_dof, model.n_dof))
    for i, label in enumerate(model.labels):
        body, coord = label.split(".")
        sign = -1.0 if coord == "psi" or body.startswith("x_s") else 1.0
        P[model.labels.index(f"{swap.get(body, body)}.{coord}"), i] = sign
    for A in model.suspension_matrices():
        assert np.allclose(P.T @ A @ P, A, rtol=0, atol=1e-9 * np.abs(A).max())


# ---- action and reaction on the frame ------------------------------------------------------------
def test_rigid_translation_is_resisted_only_by_ground_ends(model, p):
    """Bodies translate by 1 m, all nodes stay: the net lateral force on the bogie is what the
    air springs and every end joint that is stretched give, the internal elements cancel."""
    K, _ = model.suspension_matrices()
    v = sum(unit(model, f"{b}.y") for b in BODIES)
    force = K @ v
    total = sum(force[model.labels.index(f"{b}.y")] for b in BODIES)
    # 2 air springs; 2 secondary lateral dampers with a body end; 4 motor dampers with 2 body ends
    assert total == pytest.approx(2 * p.K_2y + 2 * p.K_dt + 8 * p.K_dm, rel=1e-12)


FRAME_ELEMENTS = ["K_1x", "K_1y", "C_1x", "C_1y", "K_2x", "K_2y", "C_2x", "C_2y", "K_my", "K_mx", "C_mx",
                  "K_gx", "K_gy", "C_gx", "C_gy", "K_ds", "K_dt", "K_dm", "C_s", "C_t", "C_my"]


def body_dynamic_stiffness(model, V, w):
    """Dynamic stiffness on the 14 body coordinates at circular frequency w (nodes condensed)."""
    M, C, K, _, _ = model.matrices(V)
    Z = K + 1j * w * C - w**2 * M
    b, n = slice(0, 14), slice(14, None)
    return Z[b, b] - Z[b, n] @ np.linalg.solve(Z[n, n], Z[n, b])


@pytest.mark.parametrize("name", FRAME_ELEMENTS)
def test_frame_equation_contains_every_attached_element(model, p, name):
    Z0 = body_dynamic_stiffness(model, 50.0, 20.0)
    Z1 = body_dynamic_stiffness(PowerBogieModel(p.with_values({name: 2 * p[name]})), 50.0, 20.0)
    frame = [model.labels.index("frame.y"), model.labels.index("frame.psi")]
    dZ = Z1 - Z0
    assert np.abs(dZ[frame]).max() > 1e-6 * np.abs(Z0).max(), name
    assert np.allclose(dZ, dZ.T, atol=1e-9 * np.abs(Z0).max())    # reciprocity


@pytest.mark.parametrize("name", ["K_p", "C_p", "K_pphi", "C_pphi", "K_by", "C_by"])
def test_frame_equation_excludes_elements_not_on_the_frame(model, p, name):
    K0, C0 = model.suspension_matrices()
    K1, C1 = PowerBogieModel(p.with_values({name: 2 * p[name] + 1.0})).suspension_matrices()
    frame = [model.labels.index("frame.y"), model.labels.index("frame.psi")]
    assert np.abs((K1 - K0)[frame]).max() == 0 and np.abs((C1 - C0)[frame]).max() == 0


# ---- the seed's equations that are printed correctly ----------------------------------------------
def seed_rows(model, p):
    """Stiffness and damping rows of seed 000 eqs. 1, 2, 6, 7 typed from the paper.

    Corrections (docs, "Deviations"): eq. 6/7 bearing deflection b8 phi_g - b9 phi_w (printed +b9);
    the contact terms use the model's own axle load and creep coefficients."""
    u = lambda label: unit(model, label)   # noqa: E731
    yb, pb = u("frame.y"), u("frame.psi")
    rows = {}
    for m, g, s, (e_a, e_b) in (("motor1", "gearbox1", 1, ("y_e1", "y_e4")),
                                ("motor2", "gearbox2", -1, ("y_e5", "y_e8"))):
        ym, pm, yg, pg = u(f"{m}.y"), u(f"{m}.psi"), u(f"{g}.y"), u(f"{g}.psi")
        link = yb + s * p.a2 * pb - ym + s * p.a4 * pm            # eq. 1: y_b + a2 phi_b - y_m1 + a4 phi_m1
        end = ym - s * p.a4 * pm                                  # motor point of the lateral dampers
        ky = -2 * p.K_my * link + p.K_dm * (end - u(f"{e_a}.y")) + p.K_dm * (end - u(f"{e_b}.y")) + p.K_p * (ym - yg)
        kp = (2 * s * p.K_my * p.a4 * link - s * p.K_dm * p.a4 * (end - u(f"{e_a}.y"))
              - s * p.K_dm * p.a4 * (end - u(f"{e_b}.y"))
              + p.K_mx * p.b7 * (p.b7 * pm - p.b5 * pb) + p.K_mx * p.b7 * (p.b7 * pm - p.b6 * pb)
              + p.K_pphi * (pm - pg))
        cy = p.C_p * (ym - yg)
        cp = p.C_mx * p.b7 * (p.b7 * pm - p.b5 * pb) + p.C_mx * p.b7 * (p.b7 * pm - p.b6 * pb) + p.C_pphi * (pm - pg)
        rows[f"{m}.y"], rows[f"{m}.psi"] = (ky, cy), (kp, cp)
    return rows


@pytest.mark.parametrize("literal, overrides", [(True, {}), (False, {"K_p": 0, "C_p": 0})])
def test_motor_rows_are_seed_eqs_1_and_2(p, literal, overrides):
    """The condensed longitudinal translation reproduces the seed's K_mx terms exactly; only the
    coupling's lateral lever differs from the printed CG form (hence K_p = 0 there)."""
    pm = p.with_values(overrides)
    m = PowerBogieModel(pm, seed_literal=literal)
    K, C = m.suspension_matrices()
    for label, (k_row, c_row) in seed_rows(m, pm).items():
        i = m.labels.index(label)
        assert np.allclose(K[i], k_row, rtol=0, atol=1e-9 * np.abs(K).max()), label
        assert np.allclose(C[i], c_row, rtol=0, atol=1e-9 * np.abs(C).max()), label


def test_wheelset_rows_are_seed_eqs_6_and_7(p):
    """Seed's wheelset equations, with the b9 sign corrected; the seed omits K_gx/C_gx."""
    pw = p.with_values({"K_gx": 0, "C_gx": 0})
    m = PowerBogieModel(pw)
    V = 300 * KMH
    _, C, K, Rk, Rc = m.matrices(V)
    W, f11, f22 = 2 * wheel_load(pw), m.creep.lon, m.creep.lat
    assert m.axle_load == pytest.approx(W) == pytest.approx(axle_load(pw))
    assert wheel_load(pw) == pytest.approx((pw.M_c / 2 + pw.M_b + 2 * pw.M_w + 2 * pw.M_m + 2 * pw.M_g) * pw.g / 4)
    lam, b, r = pw["lambda"], pw.b, pw.r
    u = lambda label: unit(m, label)   # noqa: E731
    yb, pb = u("frame.y"), u("frame.psi")
    for k, (w, g, s) in enumerate((("wheelset1", "gearbox1", 1), ("wheelset2", "gearbox2", -1))):
        yw, pw_, yg, pg = u(f"{w}.y"), u(f"{w}.psi"), u(f"{g}.y"), u(f"{g}.psi")
        ky = (W * lam / b * yw - 2 * f22 * pw_ - 2 * pw.K_1y * (yb + s * pw.a * pb - yw)
              - 2 * pw.K_by * (yg + s * pw.a6 * pg - yw))
        cy = 2 * f22 / V * yw - 2 * pw.C_1y * (yb + s * pw.a * pb - yw) - 2 * pw.C_by * (yg + s * pw.a6 * pg - yw)
        kp = (2 * f11 * b * lam / r * yw - W * b * lam * pw_ - 2 * pw.K_1x * pw.b1**2 * (pb - pw_)
              - pw.K_bx * pw.b8 * (pw.b8 * pg - pw.b9 * pw_) - pw.K_bx * pw.b8 * (pw.b8 * pg - pw.b10 * pw_))
        cp = (2 * f11 * b**2 / V * pw_ - 2 * pw.C_1x * pw.b1**2 * (pb - pw_)
              - pw.C_bx * pw.b8 * (pw.b8 * pg - pw.b9 * pw_) - pw.C_bx * pw.b8 * (pw.b8 * pg - pw.b10 * pw_))
        for label, (k_row, c_row) in {f"{w}.y": (ky, cy), f"{w}.psi": (kp, cp)}.items():
            i = m.labels.index(label)
            assert np.allclose(K[i], k_row, rtol=0, atol=1e-9 * np.abs(K).max()), label
            assert np.allclose(C[i], c_row, rtol=0, atol=1e-9 * np.abs(C).max()), label
        # rail alignment: contact on y_w - y_r, creep on y_w' - y_r'
        iy, ip = m.labels.index(f"{w}.y"), m.labels.index(f"{w}.psi")
        assert Rk[iy, k] == pytest.approx(W * lam / b) and Rk[ip, k] == pytest.approx(2 * f11 * b * lam / r)
        assert Rc[iy, k] == pytest.approx(2 * f22 / V) and Rc[ip, k] == 0
        assert np.count_nonzero(Rk[:, k]) == 2 and np.count_nonzero(Rc[:, k]) == 1


def test_damper_node_equations_are_seed_eqs_8_to_11(model, p):
    """Each node row: the end joint to its attachment point plus the damper to its partner."""
    K, C = model.suspension_matrices()
    u = lambda label: unit(model, label)   # noqa: E731
    yb, pb = u("frame.y"), u("frame.psi")
    expected = {  # node: (stiffness row, damping row), from eqs. 8-11 (in these axes x_s2 carries +b3, x_s4 -b3; the seed prints -b3 on both)
        "y_d2": (p.K_dt * u("y_d2.y"), p.C_t * (u("y_d2.y") - u("y_d1.y"))),
        "y_d1": (p.K_dt * (u("y_d1.y") - yb - p.a1 * pb), p.C_t * (u("y_d1.y") - u("y_d2.y"))),
        "y_d3": (p.K_dt * (u("y_d3.y") - yb + p.a1 * pb), p.C_t * (u("y_d3.y") - u("y_d4.y"))),
        "x_s1": (p.K_ds * u("x_s1.y"), p.C_s * (u("x_s1.y") - u("x_s2.y"))),
        "x_s2": (p.K_ds * (u("x_s2.y") + p.b3 * pb), p.C_s * (u("x_s2.y") - u("x_s1.y"))),
        "x_s4": (p.K_ds * (u("x_s4.y") - p.b3 * pb), p.C_s * (u("x_s4.y") - u("x_s3.y"))),
        "y_e1": (p.K_dm * (u("y_e1.y") - u("motor1.y") + p.a4 * u("motor1.psi")), p.C_my * (u("y_e1.y") - u("y_e2.y"))),
        "y_e2": (p.K_dm * (u("y_e2.y") - yb - p.a2 * pb), p.C_my * (u("y_e2.y") - u("y_e1.y"))),
        "y_e8": (p.K_dm * (u("y_e8.y") - u("motor2.y") - p.a4 * u("motor2.psi")), p.C_my * (u("y_e8.y") - u("y_e7.y"))),
        "y_e7": (p.K_dm * (u("y_e7.y") - yb + p.a2 * pb), p.C_my * (u("y_e7.y") - u("y_e8.y"))),
    }
    for node, (k_row, c_row) in expected.items():
        i = model.labels.index(f"{node}.y")
        assert np.allclose(K[i], k_row, rtol=0, atol=1e-6), node
        assert np.allclose(C[i], c_row, rtol=0, atol=1e-9), node


# ---- dampers with end stiffness -------------------------------------------------------------------
def maxwell(k_series, c, w):
    """Complex stiffness of a spring in series with a damper."""
    return k_series * 1j * w * c / (k_series + 1j * w * c)


def test_single_damper_chain_is_a_maxwell_element():
    k_end, c = 4.0e6, 2.0e4
    sys = System([Body("mass", (0, 0, 0), {"y": 10.0}), Body("n1", (0, 0, 0), {"y": 0.0}),
                  Body("n2", (0, 0, 0), {"y": 0.0})])
    add_damper_chain(sys, DamperChain("test", ("n1", "n2"), ("mass", (0, 0, 0)), (None, (0, 0, 0)), "y", k_end, c))
    for w in (1.0, 100.0, 1e4):
        Z = sys.K + 1j * w * sys.C
        z = Z[0, 0] - Z[0, 1:] @ np.linalg.solve(Z[1:, 1:], Z[1:, 0])
        assert z == pytest.approx(maxwell(k_end / 2, c, w), rel=1e-10)


def test_yaw_dampers_in_the_model_act_as_maxwell_elements(model, p):
    """Adding C_s changes only the frame yaw, by 2 b3^2 times a K_ds/2 -- C_s Maxwell element."""
    no_cs = PowerBogieModel(p.with_values({"C_s": 0}))
    i = model.labels.index("frame.psi")
    for w in (2.0, 30.0, 500.0):
        dZ = body_dynamic_stiffness(model, 80.0, w) - body_dynamic_stiffness(no_cs, 80.0, w)
        assert dZ[i, i] == pytest.approx(2 * p.b3**2 * maxwell(p.K_ds / 2, p.C_s, w), rel=1e-9)
        dZ[i, i] = 0
        assert np.abs(dZ).max() < 1e-9 * abs(2 * p.b3**2 * maxwell(p.K_ds / 2, p.C_s, w))


# ---- eigenvalues ------------------------------------------------------------------------------------
@pytest.mark.parametrize("v_kmh", [50, 300, 600])
def test_pencil_has_36_finite_eigenvalues_equal_to_state_space(model, v_kmh):
    V = v_kmh * KMH
    lf = finite_eigenvalues(*model.pencil(V))
    assert lf.size == 36 == model.n_states
    A, B = model.state_space(V)
    assert A.shape == (36, 36) and B.shape == (36, 4)
    ls = np.linalg.eigvals(A)
    D = np.abs(lf[:, None] - ls[None, :])
    r, c = linear_sum_assignment(D)
    assert np.all(D[r, c] <= 1e-8 * np.abs(ls[c]))


def test_characteristic_polynomial_has_degree_36(model):
    """|det(M s^2 + C s + K)| grows as |s|^36 far beyond every root (seed eq. 15)."""
    M, C, K, _, _ = model.matrices(300 * KMH)
    s1, s2 = 1e7 * np.exp(0.3j), 1e8 * np.exp(0.3j)
    logdet = [np.linalg.slogdet(M * s**2 + C * s + K)[1] for s in (s1, s2)]
    degree = (logdet[1] - logdet[0]) / np.log(10.0)
    assert degree == pytest.approx(36, abs=0.01)


def test_a_damper_without_damping_removes_one_state(p):
    m = PowerBogieModel(p.with_values({"C_t": 0}))
    assert m.n_states == 34
    lf = finite_eigenvalues(*m.pencil(200 * KMH))
    ls = np.linalg.eigvals(m.state_space(200 * KMH)[0])
    assert lf.size == ls.size == 34


def test_state_space_and_descriptor_have_the_same_transfer_function(model):
    V, s = 250 * KMH, 3.0 + 25.0j
    M, C, K, Rk, Rc = model.matrices(V)
    n = model.n_dof
    A, E = model.pencil(V)
    Bd = np.vstack([np.zeros((n, 4)), np.hstack([Rk, Rc])])
    H_desc = np.linalg.solve(s * E - A, Bd)
    As, Bs = model.state_space(V)
    H_ss = np.linalg.solve(s * np.eye(As.shape[0]) - As, Bs)
    assert np.allclose(model.dof_part(H_desc), model.dof_part(H_ss), rtol=1e-9, atol=1e-12)
    # and the 14 body coordinates satisfy the second-order equations
    assert model.state_labels[:14] == model.labels[:14]


def test_dof_part_checks_the_length(model):
    assert model.dof_part(np.arange(60.0)).shape == (14,)
    assert model.dof_part(np.arange(36.0)).shape == (14,)
    with pytest.raises(ValueError):
        model.dof_part(np.arange(30.0))


# ---- contact -----------------------------------------------------------------------------------------
def test_klingel_wavelength_of_a_free_wheelset(model, p):
    """Wheelset block of the model's contact alone, without the gravitational (diagonal) terms:
    at low speed it rolls on the kinematic wavelength 2 pi sqrt(r b / lambda)."""
    V = 1.0
    _, C, K, _, _ = model.matrices(V)
    Ks, Cs = model.suspension_matrices()
    idx = [model.labels.index("wheelset1.y"), model.labels.index("wheelset1.psi")]
    Kc, Cc = (K - Ks)[np.ix_(idx, idx)], (C - Cs)[np.ix_(idx, idx)]
    Kc = Kc - np.diag(np.diag(Kc))
    M = np.diag([p.M_w, p.I_w])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, Kc), -np.linalg.solve(M, Cc)]])
    ev = np.linalg.eigvals(A)
    kin = ev[(np.abs(ev) < 50) & (ev.imag > 1e-9)]
    assert kin.size == 1
    # measured 8e-9 off: a 1 % tolerance would hide any term below 1 % (e.g. the gravitational
    # diagonal, 3e-6 here), so the check is as tight as the eigenvalue solver allows
    assert 2 * np.pi * V / kin[0].imag == pytest.approx(2 * np.pi * np.sqrt(p.r * p.b / p["lambda"]), rel=1e-6)
    assert abs(kin[0].real) < 0.05 * kin[0].imag     # neutrally stable kinematic oscillation


def test_creep_uses_the_named_coefficients_of_the_seed_wheel_load(model, p):
    from cosim.physics.hertz_kalker import creep_coefficients

    ref = creep_coefficients(wheel_load(p), p.E, p.nu, p.R_w1, p.R_w2, p.R_r1, p.R_r2)
    assert model.creep == ref
    _, C1, _, _, _ = model.matrices(10.0)
    _, C2, _, _, _ = model.matrices(20.0)
    Ks, Cs = model.suspension_matrices()
    i = model.labels.index("wheelset2.psi")
    assert (C1 - Cs)[i, i] == pytest.approx(2 * (C2 - Cs)[i, i])           # creep damping ~ 1/V
    assert (C1 - Cs)[i, i] == pytest.approx(2 * ref.lon * p.b**2 / 10.0)   # longitudinal: f11 of the seed
