"""Generic FMI 2.0 co-simulation master on FMPy (knows nothing about trains).

``load_system(path)`` reads an SSP file and returns a checked :class:`CoSystem` of
:class:`FMUSlave` objects (nothing instantiated yet); :class:`Execution` runs it with an
algorithm from :mod:`cosim.master.algorithms`.
"""
from __future__ import annotations

from cosim.errors import ConfigurationError
from cosim.master.algorithms import ALGORITHMS, GaussSeidel, Jacobi, JacobiFeedthrough, StepDoubling, make_algorithm
from cosim.master.execution import Execution, Observer, RunResult
from cosim.master.slave import FMUSlave
from cosim.master.ssp import SystemDescription, read_ssp
from cosim.master.system import CoSystem


def load_system(path, parameters=None, replace=None, record=None) -> CoSystem:
    """Read an SSP (``.ssp``/``.ssd``/folder) into a checked, not yet instantiated system.

    Parameters
    ----------
    path : path-like or SystemDescription
        The SSP, or a description already read with :func:`read_ssp`.
    parameters : dict, optional
        ``{instance: {variable: value}}`` applied after the SSP's own bindings.
    replace : dict, optional
        ``{instance: fmu_path}``: swap the FMU of some instances (e.g. another contact law).
    record : dict, optional
        ``{instance: [output names]}`` to record besides the connected outputs.
    """
    desc = path if isinstance(path, SystemDescription) else read_ssp(path)
    names = [c.name for c in desc.components]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigurationError(f"{desc.path}: component name(s) {', '.join(repr(n) for n in twice)} used more "
                                 "than once; every component needs its own name")
    replace = replace or {}
    slaves = {c.name: FMUSlave(c.name, replace.get(c.name, c.source)) for c in desc.components}
    params = {c.name: dict(c.parameters) for c in desc.components}
    dropped = []
    for inst in replace:  # a swapped-in FMU keeps only the SSP bindings it declares
        keep = {n: v for n, v in params.get(inst, {}).items() if n in slaves[inst].variables}
        dropped += [f"{inst}.{n}" for n in params.get(inst, {}) if n not in keep]
        params[inst] = keep
    for inst, values in (parameters or {}).items():
        params.setdefault(inst, {}).update(values)
    system = CoSystem(slaves, desc.connections, params, record)
    system.dropped_bindings = dropped
    system.description = desc  # keeps the unpacked SSP (the FMU files) as long as the system
    return system


__all__ = ["ALGORITHMS", "CoSystem", "Execution", "FMUSlave", "GaussSeidel", "Jacobi", "JacobiFeedthrough", "Observer",
           "RunResult", "StepDoubling", "load_system", "make_algorithm", "read_ssp"]
