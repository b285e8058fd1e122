"""FMU: the seed 001 metro car body (5 DOF). Thin wrapper; the physics is in cosim.physics."""
from cosim.fmi.vehicle_slaves import CarBodySlave


class CarBody(CarBodySlave):
    """the seed 001 metro car body (5 DOF)."""

    description = "rail-cosim: the seed 001 metro car body (5 DOF)"
