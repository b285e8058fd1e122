"""FMU: random track irregularity (FRA classes) under four wheelsets. Thin wrapper; the physics is in cosim.physics."""
from cosim.fmi.vehicle_slaves import TrackSlave


class TrackIrregularity(TrackSlave):
    """random track irregularity (FRA classes) under four wheelsets."""

    description = "rail-cosim: random track irregularity (FRA classes) under four wheelsets"
