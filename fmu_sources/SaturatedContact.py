"""FMU: wheel-rail contact, creep forces saturated by friction (Shen-Hedrick-Elkins or Polach), flange included. Thin wrapper; the law is in cosim.physics.contact."""
from cosim.fmi.vehicle_slaves import ContactSlave


class SaturatedContact(ContactSlave):
    """Wheel-rail contact: creep forces saturated by friction (Shen-Hedrick-Elkins or Polach), flange included."""

    description = "rail-cosim contact: creep forces saturated by friction (Shen-Hedrick-Elkins or Polach), flange included"
    LAW = "saturated"
    JACOBIAN_CONSTANT = False
