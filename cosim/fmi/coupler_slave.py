"""Slave base of the Coupler FMU: a linear coupler between two car bodies (docs/ports.md).

The coupler sits on one secondary-suspension connection of each car (front car: its rear
bogie's, rear car: its front bogie's). It takes both bogies' interfaces and both cars'
motion in, and hands each car its bogie's interface with the coupler's force added
(:meth:`cosim.physics.coupler.LinearCoupler.hand_on`). Its outputs are computed in the step,
for the step's end (no direct feedthrough, declared so in ModelStructure), like a body's.
"""
from __future__ import annotations

import math

import numpy as np

from cosim.fmi import contract as c
from cosim.fmi.ports import Port
from cosim.fmi.vehicle_slaves import VehicleSlave, interface_ports, motion_ports
from cosim.physics.coupler import CouplerParams, LinearCoupler
from cosim.physics.interface import ForceInterface

ENDS = ("front", "rear")
N_Q = len(c.CARBODY_Q)
#: parameter -> (unit, description); defaults from CouplerParams
PARAMETERS = {
    "k_y": ("N/m", "lateral stiffness of the coupler"),
    "k_z": ("N/m", "vertical stiffness of the coupler"),
    "c_y": ("N s/m", "lateral damping of the coupler"),
    "c_z": ("N s/m", "vertical damping of the coupler"),
    "L_front": ("m", "coupling point behind the front car body's centre of mass"),
    "L_rear": ("m", "coupling point ahead of the rear car body's centre of mass"),
    "h": ("m", "height of the coupling points above the car bodies' centres of mass"),
}
DIAGNOSTICS = [("coupler.Fy", "N", "lateral coupler force on the front car's coupling point"),
               ("coupler.Fz", "N", "vertical coupler force on the front car's coupling point"),
               ("coupler.dy", "m", "lateral deflection (front car's point minus rear car's)"),
               ("coupler.dz", "m", "vertical deflection (front car's point minus rear car's)")]


class CouplerSlave(VehicleSlave):
    """A linear coupler between a front and a rear car body, on their bogies' interfaces."""

    PARAM_RANGES = {**{n: (0.0, math.inf, f"{n} >= 0") for n in ("k_y", "k_z", "c_y", "c_z", "L_front", "L_rear")},
                    "h": (-5.0, 5.0, "-5 <= h <= 5 m")}

    def build_ports(self):
        ports = []
        for end in ENDS:
            ports += interface_ports(f"{end}.bogie", c.SECONDARY_F, c.CARBODY_Q, "input",
                                     what=f"secondary of the {end} car's bogie on that car body:")
            ports += motion_ports(f"{end}.carbody", c.CARBODY_Q, "input", accelerations=True, what=f"{end} car body")
        for end in ENDS:
            ports += interface_ports(f"{end}.secondary", c.SECONDARY_F, c.CARBODY_Q, "output", depends_on=[],
                                     what=f"bogie and coupler on the {end} car body (at its CG):")
        ports += [Port(n, "output", u, d, start=0.0, depends_on=[]) for n, u, d in DIAGNOSTICS]
        defaults = CouplerParams()
        ports += [Port(n, "parameter", u, d, start=float(getattr(defaults, n))) for n, (u, d) in PARAMETERS.items()]
        return ports

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.i_bogie = {e: self.span(c.flat(c.force_interface(f"{e}.bogie", c.SECONDARY_F, c.CARBODY_Q)))
                        for e in ENDS}
        self.i_car = {e: self.span(c.motion(f"{e}.carbody", c.CARBODY_Q, True)) for e in ENDS}
        self.i_out = {e: self.span(c.flat(c.force_interface(f"{e}.secondary", c.SECONDARY_F, c.CARBODY_Q)))
                      for e in ENDS}
        self.i_diag = self.span([d[0] for d in DIAGNOSTICS])
        self.coupler = None

    def setup(self):
        self.coupler = LinearCoupler(CouplerParams(**{n: float(self.get(n)) for n in PARAMETERS}))
        self._hand_on(0.0)

    def step(self, t, h):
        self._hand_on(h)

    def _hand_on(self, h: float) -> None:
        """Outputs for ``h`` after the inputs' time (the step's end; 0 at initialisation)."""
        v = self.values
        motion = {e: v[self.i_car[e]] for e in ENDS}          # q, q_dot, q_ddot
        x = {e: m[:2 * N_Q] for e, m in motion.items()}
        xdot = {e: m[N_Q:] for e, m in motion.items()}
        for end, other in zip(ENDS, ENDS[::-1]):
            bogie = ForceInterface.from_vector(v[self.i_bogie[end]], N_Q, N_Q)
            v[self.i_out[end]] = self.coupler.hand_on(end, bogie, x[other], xdot[other], h).vector()
        x_end = {e: x[e] + h * xdot[e] for e in ENDS}
        v[self.i_diag] = np.concatenate([self.coupler.force(x_end["front"], x_end["rear"]),
                                         self.coupler.deflection(x_end["front"], x_end["rear"])])
