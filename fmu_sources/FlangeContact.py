"""FMU: wheel-rail contact, linear Kalker creep plus the seed 001 eq. 18 flange spring with dead band. Thin wrapper; the law is in cosim.physics.contact."""
from cosim.fmi.vehicle_slaves import ContactSlave


class FlangeContact(ContactSlave):
    """Wheel-rail contact: linear Kalker creep plus the seed 001 eq. 18 flange spring with dead band."""

    description = "rail-cosim contact: linear Kalker creep plus the seed 001 eq. 18 flange spring with dead band"
    LAW = "flange"
    JACOBIAN_CONSTANT = False
