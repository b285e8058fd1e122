"""FMU: the seed 000 power bogie (frame, motors, gearboxes, wheelsets, dampers with end stiffness). Thin wrapper; the physics is in cosim.physics."""
from cosim.fmi.vehicle_slaves import PowerBogieSlave


class PowerBogie(PowerBogieSlave):
    """the seed 000 power bogie (frame, motors, gearboxes, wheelsets, dampers with end stiffness)."""

    description = "rail-cosim: the seed 000 power bogie (frame, motors, gearboxes, wheelsets, dampers with end stiffness)"
