"""Template of a user wheel-rail contact FMU for the rail-cosim vehicles.

Copy this file, edit the sections marked ``EDIT HERE`` and build it (docs/user_contact.md):

    python -c "import cosim, pathlib; from cosim.fmi.build import build_fmu; \
    print(build_fmu('MyContact.py', 'out', bundle=[pathlib.Path(cosim.__file__).parent]))"

The FMU then replaces every ``contact<k>`` instance of our systems:

    python -m cosim run dist/MetroVehicle.ssp --contact out/MyContact.fmu

What the FMU has to do (the port contract, docs/ports.md, "Contact FMUs"): one instance per
wheelset; from the wheelset motion ``q = [y, z, phi, psi, y_dot, z_dot, phi_dot, psi_dot]``
and the rail under it ``[y_r, z_r, y_r_dot, z_r_dot, y_r_ddot, z_r_ddot]`` it publishes, at
every communication point,

    contact.Fy, Fz, Mx, Mz     F0: the contact force on the wheelset (N, N m)
    contact.J_<F>_<q>          J = dF/dq (4 x 8): the Jacobian w.r.t. the 8 wheelset inputs
    contact.lin.<q>            the 8 wheelset inputs at which F0 and J were evaluated
    contact.Fdot_<F>           dF/d(rail) * (rail rate, rail acceleration)
    contact.J_<F>_rail.<r>     J_rail = dF/d(rail) (4 x 4), r in y, z, y_dot, z_dot
    contact.lin.rail.<r>       the 4 rail inputs at which F0 was evaluated

and the bogie FMU integrates ``F(t) = F0 + J (x(t) - lin) + Fdot (t - t_n)`` implicitly with
its own states, after re-basing F0 on the rail value it reads from the track at the start of
its own step: ``F0 + J_rail (r - lin_rail)``, ``Fdot = J_rail (r_dot, r_ddot)``.

The Jacobians are not optional decoration. J is what keeps the 1 ms co-simulation stable
(the creep forces act on time scales of 0.02-1.3 ms): a wrong J makes the run inaccurate or
diverge. J_rail is what makes the track input second-order accurate: a wrong J_rail costs
accuracy, not stability (docs/user_contact.md, "Why the Jacobians must be right").

Conventions (docs/ports.md): x forward, y left, z up; roll phi about x, yaw psi about z;
every displacement is measured from the static equilibrium on perfect straight track and
every force is the dynamic increment about it (no static wheel loads), acting ON the
wheelset, reduced to its centre, both wheels summed.

Worked example (the law of our ``KalkerContact``, docs/metro_model.md "Wheel-rail contact"):
conical wheels (conicity lambda) on knife-edge rails at +-a, an elastic normal contact
K_rz / C_rz per wheel with axle load W, and linear Kalker creep,

    F = -(K q + C q_dot) + Rk [y_r, z_r] + Rc [y_r_dot, z_r_dot]
    J = -[K  C],   lin = [q, q_dot],   Fdot = Rk [y_r_dot, z_r_dot] + Rc [y_r_ddot, z_r_ddot]
    J_rail = [Rk  Rc],   lin_rail = [y_r, z_r, y_r_dot, z_r_dot]

It uses plain numpy only: the file depends on ``cosim`` for the FMU plumbing
(``ArraySlave``: ports with units and dependencies, fast array access, FMU state), not for
the physics.
"""
from __future__ import annotations

import math

import numpy as np

from cosim.fmi.ports import Port
from cosim.fmi.slave import ArraySlave

# pythonfmu 0.7.0's findClass drops a borrowed reference to this module's dict once per
# instantiation (PyModule_GetDict followed by Py_DECREF), which frees the dict after a few
# instances in one process (FMPy, libcosim) and crashes. These references keep it alive.
# Keep this line in every slave file you build (the vehicle has 4 contact instances).
_PYTHONFMU_GUARD = [globals()] * 100_000

# ---- the port contract (do not edit: the bogie FMUs connect to these names and units) ------
Q = ("y", "z", "phi", "psi")                   # wheelset coordinates
Q_UNIT = {"y": "m", "z": "m", "phi": "rad", "psi": "rad"}
QS = list(Q) + [f"{q}_dot" for q in Q]         # the 8 wheelset inputs, in J's column order
FORCES = ("Fy", "Fz", "Mx", "Mz")              # J's row order
F_UNIT = {"Fy": "N", "Fz": "N", "Mx": "N m", "Mz": "N m"}
RAIL = (("y", "m"), ("z", "m"), ("y_dot", "m/s"), ("z_dot", "m/s"), ("y_ddot", "m/s2"), ("z_ddot", "m/s2"))
RAIL_J = ("y", "z", "y_dot", "z_dot")          # J_rail's column order (rail displacement and rate)


def _q_unit(q: str) -> str:
    return Q_UNIT[q] if not q.endswith("_dot") else f"{Q_UNIT[q[:-4]]}/s"


def _jacobian_unit(f: str, q: str, units=Q_UNIT) -> str:
    # Connections are checked by unit STRING: these must read exactly as the bogie's inputs,
    # e.g. "N/m", "N s/rad", "N m/m" (not simplified to "N"), "N m s/rad".
    fu, base = F_UNIT[f], units[q[:-4]] if q.endswith("_dot") else units[q]
    return f"{fu} s/{base}" if q.endswith("_dot") else f"{fu}/{base}"


# ==== EDIT HERE (1): the parameters of your law ==============================================
# (FMI name, unit, start value, description). Start values: the metro of seed 001 at 90 km/h.
# The runner sets V to the running speed; an SSP binding for a name you do not declare is
# dropped (reported as 'dropped_bindings'), a binding for a name you do declare is applied.
# Units: coherent SI strings (cosim/fmi/units.py): "N", "N m", "N m2", "N/m", "N s/m", "1".
PARAMETERS = [
    ("V", "m/s", 25.0, "running speed"),
    ("f_lat", "N", 9.43e6, "lateral creep coefficient per wheel (seed 001 f11)"),
    ("f_lat_spin", "N m", 1.2e3, "lateral/spin creep coefficient per wheel (seed 001 f12)"),
    ("f_spin", "N m2", 1.0e3, "spin creep coefficient per wheel (seed 001 f22)"),
    ("f_lon", "N", 1.023e7, "longitudinal creep coefficient per wheel (seed 001 f33, erratum: docs/assumptions.md)"),
    ("lambda", "1", 0.05, "equivalent conicity"),
    ("a", "m", 0.7175, "half distance between the contact points"),
    ("r0", "m", 0.42, "nominal rolling radius"),
    ("K_rz", "N/m", 1.617e7, "normal contact stiffness per wheel"),
    ("C_rz", "N s/m", 2.0e3, "normal contact damping per wheel"),
    ("W", "N", (48200.0 / 4 + 3000.0 / 2 + 981.0) * 9.81, "static axle load (m_c/4 + m_b/2 + m_w) g"),
]
# Inclusive ranges checked when initialisation ends (a violation fails the FMU with a message).
PARAM_RANGES = {
    "V": (1e-6, 1000.0, "0 < V <= 1000 m/s"),
    "lambda": (0.0, 0.5, "0 <= lambda <= 0.5"),
    "a": (1e-6, math.inf, "a > 0 m"),
    "r0": (1e-6, math.inf, "r0 > 0 m"),
    "W": (1e-6, math.inf, "W > 0 N"),
    **{n: (0.0, math.inf, f"{n} >= 0") for n in ("f_lat", "f_lat_spin", "f_spin", "f_lon", "K_rz", "C_rz")},
}
# True if dF/dq does not depend on the inputs (a linear law). The modelDescription then
# declares the J outputs free of direct feedthrough. Set False for a nonlinear law.
JACOBIAN_CONSTANT = True
# =============================================================================================


def finite_difference_jacobian(force, x: np.ndarray, columns, rel: float = 1e-6, abs_: float = 1e-9) -> np.ndarray:
    """Central-difference derivatives of ``force(x)`` (4,) w.r.t. ``x[columns]``.

    A fallback for a law without analytic derivatives (the worked example does not need it).
    Error O(step^2) plus rounding; measured 3e-11 relative on the worked example, plenty for
    the coupling. Central differences straddle kinks (flange contact, saturation, wheel
    lift): near one, difference one-sidedly on the branch you are on.
    """
    x = np.asarray(x, dtype=float)
    out = np.empty((4, len(columns)))
    for k, i in enumerate(columns):
        d = rel * abs(x[i]) + abs_
        xp, xm = x.copy(), x.copy()
        xp[i] += d
        xm[i] -= d
        out[:, k] = (np.asarray(force(xp)) - np.asarray(force(xm))) / (2 * d)
    return out


def saturate(F_lin, J_lin, limit: float, shape, secant: bool = True):
    """Saturate the creep forces of one wheel, with the *secant* Jacobian the coupling needs.

    A nonlinear creep law of the usual form scales the linear (Kalker) forces of a wheel
    by one factor: ``F = r F_lin`` with ``r = f(u)/u``, ``u = |(F_lin[0], F_lin[1])| / limit``.
    Export ``J = r J_lin`` (the slope of the chord from zero creep to the current point), not
    the tangent: on the saturated branch the tangent along the force tends to 0, the force
    is then held explicitly over the 1 ms macro step and the wheelset falls into a
    step-period oscillation (docs/user_contact.md, section 6; docs/coupling.md).
    ``secant=False`` returns the tangent instead: for a master that refreshes the contact's
    outputs at the communication point (docs/coupling.md, "The fix"), not for ours.

    Parameters
    ----------
    F_lin : ndarray (k,)
        Linear creep forces of one wheel; the first two (longitudinal, lateral force, N)
        share the friction limit, further ones (e.g. the spin moment, N m) are scaled alike.
    J_lin : ndarray (k, n)
        Their derivatives w.r.t. your inputs (e.g. the 8 wheelset and 4 rail inputs).
    limit : float
        ``mu N`` of the wheel, N; ``<= 0`` (wheel lifted): no creep force. Taken as constant:
        if yours depends on the inputs, the tangent misses that term (add it yourself).
    shape : callable
        ``f(u) = F / limit`` for ``u >= 0``: ``f(0) = 0``, ``f'(0) = 1``, increasing, concave,
        ``f <= 1`` (e.g. ``u - u**2/3 + u**3/27`` up to ``u = 3``, then 1).
    secant : bool
        True (default): the secant Jacobian; False: the tangent (``f'`` by central differences).

    Returns
    -------
    F : ndarray (k,)
        ``r F_lin``.
    J : ndarray (k, n)
        ``r J_lin``, the secant Jacobian (or the tangent ``r J_lin + F_lin (dr/du) du/dx``).
    """
    F_lin, J_lin = np.asarray(F_lin, dtype=float), np.asarray(J_lin, dtype=float)
    if limit <= 0:
        return 0.0 * F_lin, 0.0 * J_lin
    m = math.hypot(F_lin[0], F_lin[1])
    u = m / limit
    r = 1.0 if u < 1e-12 else float(shape(u)) / u
    if secant or u < 1e-12:
        return r * F_lin, r * J_lin
    e = 1e-6 * max(u, 1.0)
    lo = max(u - e, 0.0)
    df = (float(shape(u + e)) - float(shape(lo))) / (u + e - lo)     # f'(u)
    du = (F_lin[0] * J_lin[0] + F_lin[1] * J_lin[1]) / (m * limit)   # du/dx
    return r * F_lin, r * J_lin + np.outer(F_lin, (df - r) / u * du)


class MyContact(ArraySlave):
    """User contact FMU: linear Kalker creep and elastic normal contact (worked example)."""

    # ==== EDIT HERE (2): name and one-line description of your FMU ===========================
    # The FMU file is named after the class (MyContact.fmu). Rename the class for your law;
    # keep exactly one ArraySlave subclass defined in the file (the builder picks it).
    description = "user contact: linear Kalker creep and elastic normal contact (docs/contact_template.py)"
    # =========================================================================================

    PARAM_RANGES = PARAM_RANGES

    # ---- ports (do not edit) --------------------------------------------------------------
    def build_ports(self):
        ports = [Port(f"wheelset.{q}", "input", _q_unit(q), f"wheelset {q} about static equilibrium", start=0.0)
                 for q in QS]
        ports += [Port(f"rail.{r}", "input", u, f"rail {r} under this wheelset", start=0.0) for r, u in RAIL]
        # outputs: every one is direct feedthrough of every input ("all") ...
        ports += [Port(f"contact.{f}", "output", F_UNIT[f], f"contact force {f} on the wheelset (dynamic increment)",
                       start=0.0) for f in FORCES]
        jdeps = [] if JACOBIAN_CONSTANT else "all"     # ... except a constant Jacobian
        ports += [Port(f"contact.J_{f}_{q}", "output", _jacobian_unit(f, q), f"d{f}/d{q} of the contact force",
                       start=0.0, depends_on=jdeps) for f in FORCES for q in QS]
        ports += [Port(f"contact.lin.{q}", "output", _q_unit(q), f"linearisation point: wheelset {q}", start=0.0)
                  for q in QS]
        ports += [Port(f"contact.Fdot_{f}", "output", F_UNIT[f] + "/s", f"rate of {f} due to the rail motion",
                       start=0.0) for f in FORCES]
        rail_units = {"y": "m", "z": "m"}
        ports += [Port(f"contact.J_{f}_rail.{r}", "output", _jacobian_unit(f, r, rail_units), f"d{f}/d rail {r}",
                       start=0.0, depends_on=jdeps) for f in FORCES for r in RAIL_J]
        ports += [Port(f"contact.lin.rail.{r}", "output", u, f"linearisation point: rail {r}", start=0.0)
                  for r, u in RAIL[:4]]
        ports += [Port(n, "parameter", u, d, start=s) for n, u, s, d in PARAMETERS]
        return ports

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # positions of the port groups in self.values (computed once)
        self.i_q = self.indices([f"wheelset.{q}" for q in QS])
        self.i_rail = self.indices([f"rail.{r}" for r, _ in RAIL])
        self.i_F = self.indices([f"contact.{f}" for f in FORCES])
        self.i_J = self.indices([f"contact.J_{f}_{q}" for f in FORCES for q in QS])
        self.i_lin = self.indices([f"contact.lin.{q}" for q in QS])
        self.i_Fdot = self.indices([f"contact.Fdot_{f}" for f in FORCES])
        self.i_Jr = self.indices([f"contact.J_{f}_rail.{r}" for f in FORCES for r in RAIL_J])
        self.i_linr = self.indices([f"contact.lin.rail.{r}" for r in RAIL_J])
        self.ready = False
        # Attributes that change during the run and are not ports go in self.state_attrs
        # (FMU state save/restore). A pure feedthrough law like this one has none.
        self.state_attrs = []

    def setup(self):
        """Called once the parameters are final (after PARAM_RANGES were checked)."""
        self.p = {n: self.get(n) for n, *_ in PARAMETERS}
        self.prepare(self.p)
        self.ready = True
        self.compute_outputs()

    def compute_outputs(self):
        """Refresh every output from the current inputs (runs whenever an input changed)."""
        if not self.ready:
            return
        v = self.values
        q = v[self.i_q]              # [y, z, phi, psi, y_dot, z_dot, phi_dot, psi_dot]
        rail = v[self.i_rail]        # [y_r, z_r, y_r_dot, z_r_dot, y_r_ddot, z_r_ddot]
        F, J, J_rail = self.law(q, rail)
        J_rail = np.asarray(J_rail)
        v[self.i_F] = F
        v[self.i_J] = np.asarray(J).reshape(-1)      # row-major: Fy row first, y column first
        v[self.i_lin] = q                              # the point F and J belong to: the inputs
        v[self.i_Fdot] = J_rail @ rail[2:6]            # dF/d(r, r_dot) . (r_dot, r_ddot)
        v[self.i_Jr] = J_rail.reshape(-1)
        v[self.i_linr] = rail[:4]

    # ==== EDIT HERE (3): your law ===========================================================
    def prepare(self, p: dict) -> None:
        """Precompute what does not change during the run, from the parameters ``p``.

        Worked example: the constant matrices of docs/metro_model.md, "Wheel-rail contact".
        """
        V, lam, a, r0 = p["V"], p["lambda"], p["a"], p["r0"]
        f11, f12, f22, f33 = p["f_lat"], p["f_lat_spin"], p["f_spin"], p["f_lon"]
        Krz, Crz, W = p["K_rz"], p["C_rz"], p["W"]
        s = r0 + a * lam                           # lever of the contact plane about the axle

        # Normal contact. Penetration of the left wheel, first order:
        #   delta_L = lam (y - y_r) - (z - z_r) - a phi     (right wheel: lam -> -lam, a -> -a)
        # normal load increments n = K_rz delta + C_rz delta_dot; forces on the wheelset
        #   Fy = -lam (n_L - n_R),  Fz = n_L + n_R,  Mx = a (n_L - n_R),
        # plus the preload W/2 per wheel times the Hessian of the second-order penetration
        # (gravitational stiffness): Fy -= W phi, Mx -= W (y - y_r) + W lam a phi.
        Kn = np.array([[2 * Krz * lam**2, 0.0, W - 2 * Krz * lam * a, 0.0],
                       [0.0, 2 * Krz, 0.0, 0.0],
                       [W - 2 * Krz * lam * a, 0.0, 2 * Krz * a**2 + W * lam * a, 0.0],
                       [0.0, 0.0, 0.0, 0.0]])
        Cn = np.array([[2 * Crz * lam**2, 0.0, -2 * Crz * lam * a, 0.0],
                       [0.0, 2 * Crz, 0.0, 0.0],
                       [-2 * Crz * lam * a, 0.0, 2 * Crz * a**2, 0.0],
                       [0.0, 0.0, 0.0, 0.0]])
        # rail displacement (y_r, z_r) and rate: the wheel sees q - rail in the penetration
        Rk_n = np.array([[2 * Krz * lam**2, 0.0], [0.0, 2 * Krz], [W - 2 * Krz * lam * a, 0.0], [0.0, 0.0]])
        Rc_n = np.array([[2 * Crz * lam**2, 0.0], [0.0, 2 * Crz], [-2 * Crz * lam * a, 0.0], [0.0, 0.0]])

        # Creep (linear Kalker, per wheel coefficients, both wheels summed). Creepages:
        #   lateral       xi_y  = (y_dot - y_r_dot + s phi_dot)/V - psi
        #   spin          phi_s = psi_dot/V - phi/r0
        #   longitudinal  xi_xL = -xi_xR = -lam (y - y_r)/r0 - a psi_dot/V
        # forces: Fy = -2 f11 xi_y - 2 f12 phi_s,  Mx = s Fy,
        #         Mz = 2 a f33 xi_xL + 2 f12 xi_y - 2 f22 phi_s.
        # As rows on [y, z, phi, psi | y_dot, z_dot, phi_dot, psi_dot | y_r, z_r | y_r_dot, z_r_dot]:
        xi_y = np.array([0, 0, 0, -1, 1 / V, 0, s / V, 0, 0, 0, -1 / V, 0])
        phi_s = np.array([0, 0, -1 / r0, 0, 0, 0, 0, 1 / V, 0, 0, 0, 0])
        xi_xl = np.array([-lam / r0, 0, 0, 0, 0, 0, 0, -a / V, lam / r0, 0, 0, 0])
        Fy = -2 * f11 * xi_y - 2 * f12 * phi_s
        creep = np.array([Fy, np.zeros(12), s * Fy, 2 * a * f33 * xi_xl + 2 * f12 * xi_y - 2 * f22 * phi_s])

        # kept for a nonlinear law (docs/user_contact.md, section 3): the creepages as rows
        # on [q, rail], the lever s and the normal contact part of F as a 4 x 12 matrix
        self.creepage_rows, self.s = np.array([xi_y, phi_s, xi_xl]), s
        self.G_normal = np.hstack([-Kn, -Cn, Rk_n, Rc_n])

        # F = -(K q + C q_dot) + Rk rail + Rc rail_dot
        self.K = Kn - creep[:, 0:4]
        self.C = Cn - creep[:, 4:8]
        self.Rk = Rk_n + creep[:, 8:10]
        self.Rc = Rc_n + creep[:, 10:12]
        self.J = -np.hstack([self.K, self.C])        # dF/d[q, q_dot], constant
        self.J_rail = np.hstack([self.Rk, self.Rc])  # dF/d[y_r, z_r, y_r_dot, z_r_dot], constant

    def law(self, q: np.ndarray, rail: np.ndarray):
        """The contact force and its Jacobians w.r.t. the wheelset and the rail.

        Parameters
        ----------
        q : ndarray (8,)
            ``[y, z, phi, psi, y_dot, z_dot, phi_dot, psi_dot]`` of the wheelset (m, rad, m/s, rad/s).
        rail : ndarray (6,)
            ``[y_r, z_r, y_r_dot, z_r_dot, y_r_ddot, z_r_ddot]`` under it (m, m/s, m/s2).

        Returns
        -------
        F : ndarray (4,)
            ``[Fy, Fz, Mx, Mz]`` on the wheelset (N, N, N m, N m).
        J : ndarray (4, 8)
            ``dF/dq``, rows ``FORCES``, columns ``QS``. The true derivative of F (analytic,
            or ``finite_difference_jacobian(...)``), except for a saturating creep law: there
            the secant Jacobian of ``saturate(...)`` (docs/user_contact.md, section 6).
        J_rail : ndarray (4, 4)
            ``dF/d[y_r, z_r, y_r_dot, z_r_dot]``, rows ``FORCES``. Also the true derivative
            (the secant one for a saturating law, like ``J``):
            the bogie re-bases F on the fresh rail value with it, and ``Fdot = J_rail .
            (rail rate, rail acceleration)`` is computed from it in ``compute_outputs``.
        """
        F = -(self.K @ q[:4] + self.C @ q[4:]) + self.Rk @ rail[0:2] + self.Rc @ rail[2:4]
        return F, self.J, self.J_rail
    # =========================================================================================
