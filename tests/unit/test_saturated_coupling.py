"""Saturating contact laws at a 1 ms macro step: the secant coupling Jacobian (docs/coupling.md).

The metro system runs in-process (``metro_jacobi.JacobiMetro``: the FMUs' physics objects
exchanging the same data at the same points as the Jacobi master) at 15 km/h on FRA class 5
track, where the creep forces are stiffest (h 2 f11/(V m_w) = 4.6 at 1 ms). The reference
is the same system at 0.1 ms (measured: within 0.01 % of 0.05 ms, docs/coupling.md).

* With the true (tangent) Jacobian the saturated law falls into a step-period oscillation
  once a kick drives the creep forces into saturation: most of the wheelset yaw-rate content
  is above 100 Hz and the lateral creepage is hundreds of times too large (the failure this
  scheme fixes). The kick is the track starting with a step at t = 0 (``fade_in = 0``, the
  setup of docs/coupling.md's table before the track's 10 m fade-in): with the fade-in the
  creepages stay below saturation and the tangent runs clean (hf 3e-4, measured), and a 12 mm
  offset alone does not saturate the creep forces either (hf 3e-4, max lateral creepage 1e-3).
  The secant Jacobian in that same kicked start does not cycle.
* With the secant Jacobian our saturated law and a user's cubic law written from the
  template stay within 2 % of the fine run on std(carbody.y_ddot), max |wheelset y| and the
  creepage statistics, with less than 1e-3 of the yaw-rate RMS above 100 Hz.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from cosim import params
from cosim.errors import ParameterError
from cosim.physics.contact import Saturated, contact_params_metro
from cosim.physics.track import RailStream

from coupling_metrics import relative_differences, statistics
from metro_jacobi import JacobiMetro, TangentLawContact, TemplateContact, law_contacts
from user_laws import load_user_law, write_user_laws

KMH = 15.0
V = KMH / 3.6
STOP, T_FROM = 0.3, 0.1          # s: short runs, statistics after the start transient
HF_LEVEL = 1e-3                  # stated level: RMS fraction of wheelset psi_dot above 100 Hz


@pytest.fixture(scope="module")
def user_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user_laws")
    write_user_laws(folder)
    return folder


def _contacts(kind, folder):
    if kind == "saturated":
        return law_contacts("saturated", V)
    if kind == "tangent":
        return [TangentLawContact(c.law) for c in law_contacts("saturated", V)]
    return [TemplateContact(load_user_law(folder, "CubicContact", V=V)) for _ in range(4)]


_RUNS = {}


def _run(kind, h, folder, offset=0.0, fade_in=None):
    """Statistics of one run (cached: the fine references serve several tests). ``fade_in``
    (m): the track's fade-in distance if not the default, 0 for a step at t = 0 (a kick)."""
    key = (kind, h, offset, fade_in)
    if key not in _RUNS:
        metro = JacobiMetro(V, h, _contacts(kind, folder), track_class=5, seed=1, offset=offset)
        if fade_in is not None:                   # the same realisation, another taper
            track = copy.copy(metro.stream.track)
            track.fade_in = float(fade_in)
            metro.stream = RailStream(track, 0.0)
        _RUNS[key] = statistics(V, *metro.run(STOP, every=int(round(1e-3 / h))), T_FROM)
    return _RUNS[key]


def test_secant_slope_is_the_chord_and_the_tangent_vanishes_at_saturation():
    """Pure lateral creep, deep in saturation (u ~ 10): the tangent's d Fy/d y_dot is ~0, the
    secant one is Fy/Fy_lin times the linear slope, and both agree at small creepage."""
    law = Saturated(contact_params_metro(params.load("metro"), V))
    lin_slope = -2 * law.p.f_lat / V
    q = np.zeros(8)
    q[4] = 3e-2 * V                                              # y_dot: lateral creepage 0.03
    F, J_tan, _, _ = law.linearisation(q, np.zeros(4))
    _, J_sec, _, _ = law.coupling(q, np.zeros(4))
    Fy_lin = lin_slope * q[4]
    assert abs(J_tan[0, 4]) < 1e-3 * abs(lin_slope)
    assert J_sec[0, 4] == pytest.approx(F[0] / Fy_lin * lin_slope, rel=1e-9)
    assert 0 < J_sec[0, 4] / lin_slope < 0.2
    small = np.full(8, 1e-9)
    np.testing.assert_allclose(law.coupling(small, np.zeros(4))[1], law.linearisation(small, np.zeros(4))[1],
                               rtol=1e-5, atol=1e-6 * np.abs(lin_slope))


def test_tangent_jacobian_falls_into_a_step_period_cycle(user_folder):
    """Track starting with a step (``fade_in = 0``): the kick saturates the creep forces, and
    the tangent scheme locks into the cycle (measured: hf 0.94, std lateral creepage 6.4e-3 vs
    9.5e-6 at 0.1 ms, max 1.4e-2)."""
    tangent, fine = _run("tangent", 1e-3, user_folder, fade_in=0.0), _run("saturated", 1e-4, user_folder, fade_in=0.0)
    assert tangent["hf_psi_dot"] > 0.5
    assert tangent["std_xi_lat"] > 10 * fine["std_xi_lat"]


def test_secant_jacobian_does_not_cycle_after_the_same_kick(user_folder):
    """The same kicked start with the secant Jacobian (our saturated law): no cycle, within 2 %
    of the 0.1 ms run (measured: hf 2.9e-4, std(carbody.y_ddot) +0.9 %, the rest < 0.4 %)."""
    coarse, fine = _run("saturated", 1e-3, user_folder, fade_in=0.0), _run("saturated", 1e-4, user_folder, fade_in=0.0)
    diff = relative_differences(coarse, fine)
    assert max(diff.values()) < 0.02, diff
    assert coarse["hf_psi_dot"] < HF_LEVEL and fine["hf_psi_dot"] < HF_LEVEL


@pytest.mark.parametrize("kind", ["saturated", "cubic"])
def test_secant_coupling_at_1ms_agrees_with_fine_steps(user_folder, kind):
    coarse, fine = _run(kind, 1e-3, user_folder), _run(kind, 1e-4, user_folder)
    diff = relative_differences(coarse, fine)
    assert max(diff.values()) < 0.02, diff
    assert coarse["hf_psi_dot"] < HF_LEVEL and fine["hf_psi_dot"] < HF_LEVEL


def test_cubic_law_from_a_12mm_offset(user_folder):
    coarse, fine = _run("cubic", 1e-3, user_folder, 0.012), _run("cubic", 1e-4, user_folder, 0.012)
    diff = relative_differences(coarse, fine)
    assert max(diff.values()) < 0.02, diff
    assert coarse["hf_psi_dot"] < HF_LEVEL


def _fd(slave, x, h=1e-9):
    """Central differences of the user law's forces w.r.t. [q, rail] (4, 12)."""
    def force(z):
        return slave.law(z[:8], np.concatenate([z[8:], np.zeros(2)]))[0]
    return np.array([(force(x + e) - force(x - e)) / (2 * h) for e in np.eye(12) * h]).T


def test_user_cubic_law_jacobians(user_folder):
    """The user law of these tests: tangent variant = finite differences everywhere; secant
    variant = tangent at small creepage, and ``J x = F - F_normal`` (the chord from zero creep)."""
    secant = load_user_law(user_folder, "CubicContact", V=V)
    tangent = load_user_law(user_folder, "TangentCubicContact", V=V)
    small = np.full(12, 1e-8)
    big = np.array([2e-3, 0, 0, 1e-3, 5e-3 * V, 0, 0, 2e-3 * V, 0, 0, 0, 0])
    for x in (small, big):
        F, J, Jr = tangent.law(x[:8], np.concatenate([x[8:], np.zeros(2)]))
        fd = _fd(tangent, x)
        np.testing.assert_allclose(np.hstack([J, Jr]), fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    F, J, Jr = secant.law(small[:8], np.zeros(6))
    np.testing.assert_allclose(np.hstack([J, Jr]), _fd(tangent, small), rtol=1e-4, atol=1e-6 * np.abs(J).max())
    F, J, Jr = secant.law(big[:8], np.zeros(6))
    np.testing.assert_allclose(np.hstack([J, Jr]) @ big, F, rtol=1e-10)
    linear = _fd(tangent, small) @ big                      # the linear law's force at the same point
    assert abs(F[3]) < 0.9 * abs(linear[3])                  # the point is saturated


def test_template_saturate_tangent_is_the_derivative(user_folder):
    """``saturate(..., secant=False)`` (docs/contact_template.py): central differences of its
    own forces, below and beyond saturation; the default stays the secant ``r J_lin``."""
    saturate = _template_saturate(user_folder)
    shape = lambda u: u - u**2 / 3 + u**3 / 27 if u < 3 else 1.0      # noqa: E731 (SHE)
    rng = np.random.default_rng(3)
    J_lin = rng.normal(size=(3, 5)) * 1e6
    limit = 2e4
    us = []
    for scale in (2e-3, 1.5e-2, 8e-2):                                # u below 1, about 1-3, beyond 3
        x = rng.normal(size=5) * scale
        F, J = saturate(J_lin @ x, J_lin, limit, shape, secant=False)
        step = 1e-7 * scale
        fd = np.array([(saturate(J_lin @ (x + d), J_lin, limit, shape)[0]
                        - saturate(J_lin @ (x - d), J_lin, limit, shape)[0]) / (2 * step)
                       for d in np.eye(5) * step]).T
        np.testing.assert_allclose(J, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
        F_sec, J_sec = saturate(J_lin @ x, J_lin, limit, shape)
        u = np.hypot(*(J_lin @ x)[:2]) / limit
        np.testing.assert_allclose(J_sec, shape(u) / u * J_lin, rtol=1e-12)
        us.append(u)
    assert min(us) < 1 < 3 < max(us), us


def _template_saturate(folder):
    import importlib.util
    import sys
    sys.path.insert(0, str(folder))
    try:
        spec = importlib.util.spec_from_file_location("MyContact", folder / "MyContact.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(folder))
    return module.saturate


def test_coupling_jacobian_parameter():
    """``coupling_jacobian = 0``: ``coupling`` is the tangent (``linearisation``); only 0 and 1."""
    p = contact_params_metro(params.load("metro"), V)
    q = np.array([2e-3, 0, 0, 1e-3, 3e-2 * V, 0, 0, 0.02])          # saturated
    tangent = Saturated(p.with_values(coupling_jacobian=0))
    for a, b in zip(tangent.coupling(q, np.zeros(4)), Saturated(p).linearisation(q, np.zeros(4))):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(Saturated(p).coupling(q, np.zeros(4))[1], tangent.coupling(q, np.zeros(4))[1])
    for bad in (2, -1, 1.0, True):
        with pytest.raises(ParameterError, match="coupling_jacobian"):
            p.with_values(coupling_jacobian=bad)
