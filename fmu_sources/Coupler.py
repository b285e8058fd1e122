"""FMU: a linear coupler between two metro car bodies (lateral and vertical spring-damper). Thin wrapper; the element is in cosim.physics.coupler."""
from cosim.fmi.slave import pythonfmu_guard as _pythonfmu_guard
from cosim.fmi.coupler_slave import CouplerSlave


# pythonfmu 0.7.0's findClass drops a borrowed reference to this module's dict once per
# instantiation (PyModule_GetDict followed by Py_DECREF), which frees the dict after a few
# instances in one process (FMPy, libcosim) and crashes. Take references that are never
# given back (a list of them would be released at interpreter exit, freeing the dict early).
_pythonfmu_guard()


class Coupler(CouplerSlave):
    """A linear coupler between two metro car bodies, on their bogies' secondary interfaces."""

    description = "rail-cosim: linear coupler between two car bodies (lateral and vertical spring-damper)"
