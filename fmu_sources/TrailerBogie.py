"""FMU: a seed 001 trailer bogie with its two wheelsets and secondary suspension. Thin wrapper; the physics is in cosim.physics."""
from cosim.fmi.vehicle_slaves import TrailerBogieSlave


class TrailerBogie(TrailerBogieSlave):
    """a seed 001 trailer bogie with its two wheelsets and secondary suspension."""

    description = "rail-cosim: a seed 001 trailer bogie with its two wheelsets and secondary suspension"
