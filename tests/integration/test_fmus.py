"""Our seven FMUs, built by build_fmus.py (fixture ``dist``) and loaded through FMPy, no mocks.

1. modelDescription: FMPy's validation, units and descriptions, declared feedthrough, FMU state.
2. FMU state: get, step, set, step again gives bit-identical outputs.
3. Standalone runs (``simulate_fmu`` with input signals) against independent computations:
   the reference contact matrices, the flange law, the friction bound, a free body under
   constant forces, the physics objects stepped directly, the track realisation.
4. Bad parameters: initialisation fails and the FMU log names the parameter and its value.
5. Parameter start values are the parameter sets' values.

In-process FMUs use the host's already imported ``cosim`` (imported here at the top).
"""
from __future__ import annotations

import functools

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim import params
from cosim.fmi import contract as c
from cosim.master.slave import FMUSlave
from cosim.physics.contact import contact_params_metro, contact_params_power_bogie, make_law
from cosim.physics.interface import ForceInterface
from cosim.physics.power_bogie import PowerBogie
from cosim.physics.track import track_from_parameters
from cosim.physics.trailer_bogie import TrailerBogie
from cosim.reference.metro import contact_matrices, wheelset_load
from fmu_helpers import signal

CONTACTS = ["KalkerContact", "FlangeContact", "SaturatedContact"]
BODIES = ["CarBody", "TrailerBogie", "PowerBogie"]
FMUS = BODIES + CONTACTS + ["TrackIrregularity"]
H = 1e-3
METRO = params.load("metro")
POWER = params.load("power-bogie")
V_METRO, V_POWER = 90 / 3.6, 200 / 3.6
Q8 = c.with_rates(c.WHEELSET_Q)
CAR_MASS = np.array([METRO.m_c, METRO.m_c, METRO.I_cx, METRO.I_cy, METRO.I_cz])
T_IN = np.linspace(0.0, 0.05, 11)  # samples of the contacts' input signals (runs of 0.05 s)


# --------------------------------------------------------------------------- helpers
@functools.lru_cache(maxsize=None)
def _description(path: str):
    return read_model_description(path)


def describe(dist, name):
    return _description(str(dist / f"{name}.fmu"))


def names(md, causality):
    return [v.name for v in md.modelVariables if v.causality == causality]


def parameter_starts(md) -> dict:
    return {v.name: (int(v.start) if v.type == "Integer" else float(v.start))
            for v in md.modelVariables if v.causality == "parameter"}




def run(dist, name, columns=None, stop=0.05, start_values=None):
    """``simulate_fmu`` with communication step H, input columns sampled at 11 points over
    [0, stop]. Inputs are recorded too: FMPy samples the outputs before it applies the next
    input, so the checks use the recorded inputs."""
    md = describe(dist, name)
    t = np.linspace(0.0, stop, 11)
    return simulate_fmu(str(dist / f"{name}.fmu"), stop_time=stop, output_interval=H,
                        input=signal(t, columns) if columns else None,
                        start_values=start_values or {},
                        output=names(md, "input") + names(md, "output"))


def stack(res, cols):
    return np.column_stack([res[n] for n in cols])


def assert_close(actual, expected, rtol):
    """Relative to each column's scale (components cross zero)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = np.abs(expected).max(axis=0, keepdims=True)
    assert np.all(np.abs(actual - expected) <= rtol * np.maximum(np.abs(expected), scale)), \
        np.abs(actual - expected).max(axis=0) / np.where(scale > 0, scale, 1)


def contact_columns(**override):
    """Wheelset motion and rail inputs of a contact: distinct sinusoids (SI units)."""
    amp = {"y": 3e-3, "z": 1e-4, "phi": 1e-3, "psi": 2e-3, "y_dot": 0.05, "z_dot": 0.01,
           "phi_dot": 0.02, "psi_dot": 0.03}
    t = T_IN
    cols = {f"wheelset.{q}": a * np.sin(40 * (i + 1) * t + i) for i, (q, a) in enumerate(amp.items())}
    rail = {"y": 2e-3, "z": 1e-3, "y_dot": 0.05, "z_dot": 0.02, "y_ddot": 1.0, "z_ddot": 0.5}
    cols.update({f"rail.{r}": a * np.cos(30 * (i + 1) * t + i) for i, (r, a) in enumerate(rail.items())})
    cols.update(override)
    return cols


# --------------------------------------------------------------------------- 1. modelDescription
@pytest.mark.parametrize("name", FMUS)
def test_model_description(dist, name):
    path = dist / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    md = describe(dist, name)
    assert md.coSimulation.canGetAndSetFMUstate
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit, v.name
    inputs = set(names(md, "input"))
    assert names(md, "output")
    for out in md.outputs:
        assert out.dependencies is not None, out.variable.name  # declared, not unknown
        deps = {d.name for d in out.dependencies}
        if name not in CONTACTS:
            expected = set()     # bodies and track publish their state at the end of a step
        elif name == "KalkerContact" and ".J_" in out.variable.name:
            expected = set()     # the linear law's Jacobians are constants
        else:
            expected = inputs    # pure feedthrough
        assert deps == expected, out.variable.name
    if name in CONTACTS:
        assert len(inputs) == 14


# --------------------------------------------------------------------------- 2. FMU state
_SCALE = {"N": 1e3, "N m": 1e3, "N/s": 1e4, "N m/s": 1e4, "m": 1e-3, "rad": 1e-3, "m/s": 1e-2,
          "rad/s": 1e-2, "m/s2": 0.1, "rad/s2": 0.1}


def constant_jacobians(name) -> dict:
    """Non-zero Jacobian inputs so that the bodies' implicit integration matters."""
    out = {}
    if name == "CarBody":
        for b in ("bogie1", "bogie2"):
            for f, q in zip(c.SECONDARY_F, c.CARBODY_Q):
                out[f"{b}.secondary.J_{f}_{q}"] = -2e6
                out[f"{b}.secondary.J_{f}_{q}_dot"] = -4e4
    elif name in ("TrailerBogie", "PowerBogie"):
        cp = contact_params_metro(METRO, V_METRO) if name == "TrailerBogie" else \
            contact_params_power_bogie(POWER, V_POWER)
        law = make_law("kalker", cp)
        J, Jr = law.jacobian(np.zeros(8), np.zeros(4)), law.rail_jacobian(np.zeros(8), np.zeros(4))
        for w in ("wheelset1", "wheelset2"):
            for i, f in enumerate(c.CONTACT_F):
                out.update({f"{w}.contact.J_{f}_{q}": J[i, j] for j, q in enumerate(Q8)})
                out.update({f"{w}.contact.J_{f}_rail.{r}": Jr[i, j] for j, r in enumerate(c.RAIL)})
    return out


@pytest.mark.parametrize("name", FMUS)
def test_fmu_state_restores_bit_identically(dist, name):
    md = describe(dist, name)
    units = {v.name: v.unit for v in md.modelVariables}
    ins, outs = names(md, "input"), names(md, "output")
    jac = constant_jacobians(name)
    assert set(jac) <= set(ins)
    scale = np.array([_SCALE.get(units[n], 1.0) for n in ins])

    def inputs(k):
        u = scale * np.sin(0.37 * k + np.arange(len(ins)))
        return [jac.get(n, x) for n, x in zip(ins, u)]

    slave = FMUSlave(name, dist / f"{name}.fmu", md)
    slave.instantiate()
    try:
        slave.enter_initialization()
        slave.exit_initialization()
        u_block, y_block = slave.block(ins), slave.block(outs)

        def steps(k0, n):
            rows = []
            for k in range(k0, k0 + n):
                u_block.set(inputs(k))
                slave.do_step(k * H, H)
                rows.append(y_block.get().copy())
            return np.array(rows)

        steps(0, 3)
        state = slave.get_state()
        first = steps(3, 5)
        slave.set_state(state, 3 * H)
        again = steps(3, 5)
        slave.free_state(state)
    finally:
        slave.free()
    assert np.all(np.isfinite(first))
    assert not np.array_equal(first[0], first[-1])  # something moved
    assert np.array_equal(first, again)


# --------------------------------------------------------------------------- 3. standalone runs
def test_kalker_contact_matches_reference_matrices(dist):
    res = run(dist, "KalkerContact", contact_columns())
    Kc, Cc, Rk, Rc = contact_matrices(METRO, V_METRO)
    q = stack(res, [f"wheelset.{q}" for q in c.WHEELSET_Q])
    qd = stack(res, [f"wheelset.{q}_dot" for q in c.WHEELSET_Q])
    u, ud, udd = (stack(res, [f"rail.{r}{s}" for r in ("y", "z")]) for s in ("", "_dot", "_ddot"))
    F = stack(res, [f"contact.{f}" for f in c.CONTACT_F])
    assert np.abs(F).max() > 1e3
    assert_close(F, -q @ Kc.T - qd @ Cc.T + u @ Rk.T + ud @ Rc.T, 1e-9)
    J = stack(res, [f"contact.J_{f}_{q}" for f in c.CONTACT_F for q in Q8])
    assert_close(J, np.broadcast_to(-np.hstack([Kc, Cc]).reshape(-1), J.shape), 1e-9)
    Fdot = stack(res, [f"contact.Fdot_{f}" for f in c.CONTACT_F])
    assert_close(Fdot, ud @ Rk.T + udd @ Rc.T, 1e-9)
    assert_close(stack(res, [f"contact.lin.{q}" for q in Q8]), np.hstack([q, qd]), 0)


def test_flange_contact_adds_the_dead_band_spring(dist):
    delta, K_ry = parameter_starts(describe(dist, "FlangeContact"))["delta"], METRO.K_ry
    t = T_IN
    # lateral excursion through both flanges; no relative lateral velocity (C_ry idle)
    cols = contact_columns(**{"wheelset.y": 2.5 * delta * np.sin(2 * np.pi * 20 * t),
                              "rail.y": 2e-3 * np.cos(2 * np.pi * 15 * t),
                              "wheelset.y_dot": 0.0, "rail.y_dot": 0.0})
    fl, ka = run(dist, "FlangeContact", cols), run(dist, "KalkerContact", cols)
    forces = [f"contact.{f}" for f in c.CONTACT_F]
    inputs = [f"wheelset.{q}" for q in Q8] + [f"rail.{r}" for r in c.RAIL_PORTS]
    assert np.array_equal(stack(fl, inputs), stack(ka, inputs))
    extra = stack(fl, forces) - stack(ka, forces)
    d = fl["wheelset.y"] - fl["rail.y"]
    outside = np.abs(d) > delta
    assert outside.sum() > 5 and (~outside).sum() > 5
    expected = np.where(outside, -np.sign(d) * K_ry * (np.abs(d) - delta), 0.0)
    np.testing.assert_allclose(extra[:, 0], expected, rtol=0, atol=1e-9 * K_ry * delta)
    assert np.all(extra[~outside] == 0.0)
    np.testing.assert_allclose(extra[:, 1:], 0.0, atol=1e-9 * K_ry * delta)  # h_fl = 0: Fy only


@pytest.mark.parametrize("law", [1, 2])
def test_saturated_contact_respects_friction_and_is_kalker_when_small(dist, law):
    md = describe(dist, "SaturatedContact")
    p = parameter_starts(md)
    mu_W = p["mu"] * p["W"]
    t = T_IN
    zero = {f"wheelset.{q}": 0.0 for q in Q8} | {f"rail.{r}": 0.0 for r in c.RAIL_PORTS}
    # large creepages from yaw (lateral) and yaw rate (longitudinal, spin) only: no flange and no
    # normal-force terms (a lateral velocity would add the normal damper's lateral component)
    psi = {"wheelset.psi": 0.02 * np.sin(2 * np.pi * 20 * t)}
    for cols, reach in ((psi, 0.95), (psi | {"wheelset.psi_dot": 0.5 * np.cos(2 * np.pi * 30 * t)}, 0.5)):
        Fy = run(dist, "SaturatedContact", zero | cols, start_values={"saturation_law": law})["contact.Fy"]
        assert reach * mu_W <= np.abs(Fy).max() <= mu_W * (1 + 1e-12)
    # tiny creepage: the linear Kalker force within 1 %
    small = contact_columns(**{k: 1e-6 * v for k, v in contact_columns().items()})
    sat = run(dist, "SaturatedContact", small, start_values={"saturation_law": law})
    ka = run(dist, "KalkerContact", small)
    for f in c.CONTACT_F:
        ref = ka[f"contact.{f}"]
        assert np.abs(ref).max() > 0
        np.testing.assert_allclose(sat[f"contact.{f}"], ref, rtol=0.01, atol=0.01 * np.abs(ref).max())


def test_car_body_under_constant_forces(dist):
    F1 = dict(zip(c.SECONDARY_F, (1200.0, -3000.0, 800.0, 4000.0, -600.0)))
    F2 = dict(zip(c.SECONDARY_F, (-200.0, 1000.0, 700.0, -1500.0, 900.0)))
    cols = {f"bogie1.secondary.{f}": v for f, v in F1.items()} | {f"bogie2.secondary.{f}": v for f, v in F2.items()}
    res = run(dist, "CarBody", cols, stop=0.1)
    a = (np.array(list(F1.values())) + np.array(list(F2.values()))) / CAR_MASS
    t = res["time"][:, None]
    assert_close(stack(res, [f"carbody.{q}" for q in c.CARBODY_Q]), a * t ** 2 / 2, 1e-10)
    assert_close(stack(res, [f"carbody.{q}_dot" for q in c.CARBODY_Q]), a * t, 1e-10)
    assert_close(stack(res, [f"carbody.{q}_ddot" for q in c.CARBODY_Q]), np.broadcast_to(a, (len(t), 5)), 1e-10)


def physics_bogie(name, y0):
    """The physics object the bogie FMU wraps, built from the same parameter set and defaults."""
    if name == "TrailerBogie":
        body = TrailerBogie(METRO, METRO.l_s, V_METRO)
        x = body.x
        x[body.labels.index("wheelset1.y")] = y0
        return TrailerBogie(METRO, METRO.l_s, V_METRO, x0=x)
    body = PowerBogie(POWER, V_POWER)
    x = body.state
    x[body.index("wheelset1.y")] = y0
    return PowerBogie(POWER, V_POWER, x0=x)


@pytest.mark.parametrize("name", ["TrailerBogie", "PowerBogie"])
def test_bogie_fmu_is_its_physics_object(dist, name):
    y0 = 2e-3
    jac = constant_jacobians(name)
    cols = {n: v for n, v in jac.items() if "_rail." not in n}  # rail J zero: contacts as given
    res = run(dist, name, cols, stop=0.1, start_values={"y0_wheelset1": y0})
    body = physics_bogie(name, y0)
    J = np.array([[jac[f"wheelset1.contact.J_{f}_{q}"] for q in Q8] for f in c.CONTACT_F])
    contacts = [ForceInterface(np.zeros(4), J, np.zeros(8), np.zeros(4)) for _ in range(2)]
    car = np.zeros(5)
    body.initialize(car, car, contacts, car)
    rows = [body.outputs()]
    times = res["time"]
    for t0, t1 in zip(times[:-1], times[1:]):
        body.step(t0, t1 - t0, car, car, contacts, car)
        rows.append(body.outputs())
    outs = names(describe(dist, name), "output")
    assert set(outs) <= set(rows[0])
    expected = np.array([[r[n] for n in outs] for r in rows])
    actual = stack(res, outs)
    assert np.abs(res["wheelset1.y"]).max() == pytest.approx(y0)
    assert np.abs(np.diff(res["wheelset1.y"])).max() > 1e-6        # the offset relaxes
    assert_close(actual, expected, 1e-12)


@pytest.mark.parametrize("track_class", [4, 8])     # FRA class 4; German high disturbance
def test_track_outputs_are_the_realisation(dist, track_class):
    md = describe(dist, "TrackIrregularity")
    values = parameter_starts(md) | {"seed": 7, "track_class": track_class}
    res = run(dist, "TrackIrregularity", start_values={"seed": 7, "track_class": track_class}, stop=0.1)
    track = track_from_parameters(values)
    assert track.track_class == (4 if track_class == 4 else "german_high")
    expected = np.array([track.rails_with_accelerations_at(t).reshape(-1) for t in res["time"]])
    outs = [f"wheelset{k}.rail.{r}" for k in range(1, 5) for r in c.RAIL_PORTS]
    actual = stack(res, outs)
    assert np.abs(actual[:, 0]).max() > 1e-4          # millimetres
    assert not np.array_equal(actual[:, 0], actual[:, 6])  # wheelsets see different places
    assert_close(actual, expected, 1e-9)


# --------------------------------------------------------------------------- 4. bad parameters
# pythonfmu 0.7.0 maps any Python exception to fmi2Fatal: an FMU cannot return fmi2Error, so
# a refused parameter makes fmi2ExitInitializationMode fatal. Its own fatal message has no
# detail ("unknown error"); ours, logged before the exception, reaches the logger callback
# only when the FMU was instantiated with loggingOn (debug_logging=True). A fatal instance is
# not freed: pythonfmu's fmi2FreeInstance after a fatal error releases the Python objects a
# second time and corrupts the interpreter (simulate_fmu does not free it either).
@pytest.mark.parametrize("name, parameter, value", [
    ("CarBody", "m_c", -1.0),
    ("KalkerContact", "lambda", 0.7),
    ("SaturatedContact", "W", -1.0),
    ("TrackIrregularity", "track_class", 9),
    ("TrailerBogie", "K_sy", -5.0),
    ("PowerBogie", "K_my", -5.0),
])
def test_bad_parameter_fails_initialisation_with_a_log(dist, name, parameter, value):
    log = []

    def logger(env, instance, status, category, message):
        log.append((status, message.decode("utf-8", "replace")))

    with pytest.raises(Exception, match="fmi2ExitInitializationMode failed with status 4"):
        simulate_fmu(str(dist / f"{name}.fmu"), stop_time=0.01, output_interval=H,
                     start_values={parameter: value}, debug_logging=True, logger=logger)
    assert any(status == 4 for status, _ in log)   # fmi2Fatal reported by pythonfmu
    ours = [m for status, m in log if status == 3]  # fmi2Error: our message
    assert any(f"'{parameter}' = {value!r}" in m for m in ours), log


# --------------------------------------------------------------------------- 5. start values
def expected_starts(name) -> dict:
    if name == "TrailerBogie":
        return {r.name: r.value for r in METRO.records()} | {"K_sy": METRO.K_sy, "V": V_METRO, "x_b": METRO.l_s}
    if name == "PowerBogie":
        return {r.name: r.value for r in POWER.records()} | {"K_my": 1e5, "V": V_POWER}
    if name == "CarBody":
        return {n: METRO[n] for n in ("m_c", "I_cx", "I_cy", "I_cz")}
    if name == "TrackIrregularity":
        xs = [METRO.l_s + METRO.l_p, METRO.l_s - METRO.l_p, -METRO.l_s + METRO.l_p, -METRO.l_s - METRO.l_p]
        return {f"x_wheelset{k}": x for k, x in enumerate(xs, start=1)} | {"V": V_METRO}
    # seed 001 symbols: f11 lateral, f12 lateral/spin, f22 spin, f33 longitudinal
    out = {"f_lat": METRO.f11, "f_lat_spin": METRO.f12, "f_spin": METRO.f22, "f_lon": METRO.f33,
           "lambda": METRO["lambda"], "a": METRO.a, "r0": METRO.r0, "K_rz": METRO.K_rz,
           "C_rz": METRO.C_rz, "W": wheelset_load(METRO), "V": V_METRO, "normal_model": 1}
    if name != "KalkerContact":
        out |= {"K_ry": METRO.K_ry, "C_ry": METRO.C_ry, "delta": METRO.delta}
    if name == "SaturatedContact":
        out |= {"mu": 0.3, "saturation_law": 1}  # mu: assumed dry rail (neither seed gives one)
    return out


@pytest.mark.parametrize("name", FMUS)
def test_parameter_starts_are_the_parameter_sets(dist, name):
    starts = parameter_starts(describe(dist, name))
    expected = {k: v for k, v in expected_starts(name).items() if np.isfinite(v)}
    assert set(expected) <= set(starts), set(expected) - set(starts)
    assert {k: starts[k] for k in expected} == expected


def test_saturated_contact_coupling_jacobian_switch(dist):
    """``coupling_jacobian``: 1 (default) exports the law's secant Jacobian, 0 its tangent (the
    physics object's ``coupling`` and ``linearisation``), with the same force."""
    md = describe(dist, "SaturatedContact")
    p = parameter_starts(md)
    assert p["coupling_jacobian"] == 1
    t = T_IN
    cols = {f"wheelset.{q}": 0.0 for q in Q8} | {f"rail.{r}": 0.0 for r in c.RAIL_PORTS}
    cols |= {"wheelset.psi": 0.01 * np.sin(2 * np.pi * 20 * t), "wheelset.y_dot": 0.3 * np.cos(2 * np.pi * 20 * t)}
    out = {cj: run(dist, "SaturatedContact", cols, start_values={"coupling_jacobian": cj}) for cj in (0, 1)}
    law = make_law("saturated", contact_params_metro(params.load("metro"), p["V"], K_ry=p["K_ry"], C_ry=p["C_ry"],
                                                     delta=p["delta"], W=p["W"], mu=p["mu"]))
    k = int(np.argmax(np.abs(out[1]["contact.Fy"])))           # a saturated point
    q = np.array([out[1][f"contact.lin.{n}"][k] for n in Q8])
    J_sec, J_tan = law.coupling(q, np.zeros(4))[1], law.linearisation(q, np.zeros(4))[1]
    assert np.abs(J_sec - J_tan).max() > 0.1 * np.abs(J_sec).max()   # saturated: they differ
    for cj, method in ((1, law.coupling), (0, law.linearisation)):
        F0, J, _, _ = method(q, np.zeros(4))
        got = np.array([[out[cj][f"contact.J_{f}_{n}"][k] for n in Q8] for f in c.CONTACT_F])
        np.testing.assert_allclose(got, J, rtol=1e-6, atol=1e-6 * np.abs(J).max())
        np.testing.assert_allclose(out[cj]["contact.Fy"][k], F0[0], rtol=1e-9)
