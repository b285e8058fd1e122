"""FMU: wheel-rail contact, linear Kalker creep, gravitational stiffness and elastic normal contact. Thin wrapper; the law is in cosim.physics.contact."""
from cosim.fmi.vehicle_slaves import ContactSlave


class KalkerContact(ContactSlave):
    """Wheel-rail contact: linear Kalker creep, gravitational stiffness and elastic normal contact."""

    description = "rail-cosim contact: linear Kalker creep, gravitational stiffness and elastic normal contact"
    LAW = "kalker"
    JACOBIAN_CONSTANT = True
