"""Chord coupling Jacobian of our saturated law towards a *known* future point (diagnosis only).

docs/coupling.md ("Known limit") explains the 12 mm / 15 km/h start error by what the contact
cannot know over the first macro steps: where the wheelset goes. This module gives a contact
that is told: at each communication point it exports the exact force ``F0`` and, instead of
the secant (our scheme) or the tangent, the Jacobian of the *chord* from its input point to the
state that a converged run reaches over the macro step in which the bogie uses it. With the
Jacobi data flow (``metro_jacobi.JacobiMetro``) the output computed from the input of ``t_k``
serves the step ``t_{k+1} -> t_{k+2}``, so the chord targets the middle of that step,
``t_k + 1.5 h`` (the first output, from ``t_0``, serves the step ``t_0 -> t_1``: target ``t_1``).

Per wheel the creep force is ``S = r(m) L`` with ``L = (Fx, Fy, Mz_spin)`` linear in the
inputs, ``m = |(Fx, Fy)|``, ``r`` the saturation ratio at the wheel load of the input point.
The chord Jacobian is ``dS = r_a dL + L_b (g . dL_xy) + (load term)`` with
``g = (r_b - r_a) dL_ab / |dL_ab|^2``: exact at the target (``S_a + dS (x_b - x_a) = S_b``),
the secant one across the motion. ``g = r'(u_a) n / (mu N)`` gives the tangent, ``g = 0`` the
secant; the load term and the flange keep their true derivatives. Not a test module.
"""
from __future__ import annotations

import numpy as np

from cosim.physics.contact import Saturated, _stack, saturation_ratio


def _ratio_slope(u, law):
    h = 1e-30
    return float(np.imag(saturation_ratio(u + 1j * h, law)) / h)


def chord_jacobian(law: Saturated, x: np.ndarray, target=None, tangent: bool = False):
    """``F0`` (4,), ``J`` (4, 8), ``J_rail`` (4, 4) of ``law`` at ``x = [q, rail]`` (12,), with
    the chord to ``target`` (12,); ``target=None``: the secant, ``tangent=True``: the tangent."""
    p = law.p
    F0 = np.real(law._force(x))
    J = law._G_normal + law._flange_gradient(x)
    xi_y, spin, xi_xl = law._creep_rows
    for w, side in enumerate((1.0, -1.0)):
        R = np.array([-p.f_lon * side * xi_xl, -p.f_lat * xi_y - p.f_lat_spin * spin,
                      p.f_lat_spin * xi_y - p.f_spin * spin])
        N = p.W / 2 + law._load_rows[w] @ x
        if N <= 0:
            continue
        La = R @ x
        ma = np.hypot(La[0], La[1])
        ua = ma / (p.mu * N)
        ra, rpa = float(np.real(saturation_ratio(ua, p.saturation_law))), _ratio_slope(ua, p.saturation_law)
        dS = ra * R + np.outer(La, rpa * (-ua / N) * law._load_rows[w])
        Lb, g = La, np.zeros(2)
        if tangent and ma > 0:
            g = rpa * La[:2] / (ma * p.mu * N)
        elif target is not None:
            Lb = R @ target
            dL = Lb[:2] - La[:2]
            if dL @ dL > 0:
                rb = float(np.real(saturation_ratio(np.hypot(Lb[0], Lb[1]) / (p.mu * N), p.saturation_law)))
                g = (rb - ra) * dL / (dL @ dL)
        dS = dS + np.outer(Lb, g @ R[:2])
        to_wheelset = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, p.s if p.normal_model == 1 else 0.0, 0.0],
                                [-side * p.a, 0.0, 1.0]])
        J = J + to_wheelset @ dS
    return F0, J[:, :8], J[:, 8:]


class OracleChordContact:
    """Contact part for ``JacobiMetro``: the chord to a known trajectory for the first
    ``n_told`` outputs, the tangent afterwards.

    Parameters
    ----------
    law : Saturated
    h : float
        Macro step of the run, s.
    t_ref, states : ndarray (n,), (n, 12)
        A converged trajectory of this wheelset ``[q, rail]`` on a grid that holds
        ``t_k + 1.5 h``.
    n_told : int
        How many outputs get the chord (the rest: the tangent).
    """

    def __init__(self, law: Saturated, h: float, t_ref, states, n_told: int):
        self.law, self.h, self.t_ref, self.states, self.n_told = law, h, t_ref, states, n_told
        self.calls = 0

    def outputs(self, q, rail6):
        x = _stack(q, rail6[:4])
        k, self.calls = self.calls, self.calls + 1
        if k >= self.n_told:
            return chord_jacobian(self.law, x, tangent=True)
        t_target = self.h if k == 0 else (k - 1 + 1.5) * self.h   # call k >= 1 has the input of t_{k-1}
        j = int(np.argmin(np.abs(self.t_ref - t_target)))
        return chord_jacobian(self.law, x, self.states[j])
