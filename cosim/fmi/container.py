"""A whole system as one co-simulation FMU, built with FMPy's container FMU (``fmpy.container_fmu``).

FMPy ships the container as a prebuilt, maintained binary (``container_fmu.so/.dll/.dylib``)
that reads ``resources/container.json``; here we only describe the system to it: the component
FMUs (unpacked to ``resources/<fmu stem>/``), their connections and which component variables
the container exposes, under which names, with which start values and units.

What the container does per step (its ``doStep``, fmpy 0.3.32): the communication step must be
a whole multiple of the fixed step; per fixed step it calls ``fmi2DoStep`` on every component
with the inputs of the previous fixed step, then copies every connection's output to its input
(Jacobi). Before ``fmi2ExitInitializationMode`` it copies the connections once.

What it does not do (stated precisely, from its configuration format): no unit conversion and
no linear transformation on connections (values are copied), FMI 2 components without binary
variables, no FMU state (``canGetAndSetFMUstate`` stays false). Units appear on the container's
variables because we declare them (taken from the component FMUs' own UnitDefinitions).
"""
from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..errors import CosimError


class ContainerError(CosimError):
    """A container FMU cannot be built as asked (unknown component or variable)."""


def _container_variable(name: str, source, vr: int, start=None, description=None):
    from fmpy.model_description import ModelVariable
    v = ModelVariable(name=name, valueReference=vr, type=source.type, causality=source.causality,
                      variability=source.variability, description=description or source.description)
    v.unit = getattr(source, "unit", None)
    if source.causality == "parameter":
        v.initial = "exact"
        v.start = str(start if start is not None else source.start)
    elif source.causality == "output":
        v.initial = None
    return v


# fmpy 0.3.32's write_configuration converts FMI 2 type names for the container's variables but
# not for connections, which the binary then refuses ("unknown variant `Real`"): connections get
# copies of the variables carrying the FMI 3 names (only type and value reference are read).
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32"}


def _typed(variable):
    import copy
    v = copy.copy(variable)
    v.type = _FMI3_TYPE.get(v.type, v.type)
    return v


def _shift_value_references(fmu: Path) -> None:
    """Value reference k + 1 for the k-th variable, as the container binary serves them.

    The binary answers value reference 0 with the time and variable k of its configuration
    with k + 1, while ``create_container_fmu`` numbers the model variables from 0 (so a host
    reading ``carbody.y`` would get the variable before it). A leading time variable would fix
    the numbering too, but its causality "independent" crashes libcosim when it loads the FMU.
    """
    import zipfile
    from lxml import etree
    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i.filename) for i in zf.infolist()}
    root = etree.fromstring(entries["modelDescription.xml"])
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        sv.set("valueReference", str(int(sv.get("valueReference")) + 1))
    entries["modelDescription.xml"] = etree.tostring(root, xml_declaration=True, encoding="UTF-8",
                                                     pretty_print=True)
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)


def write_container(path: str | os.PathLike, name: str,
                    components: Sequence[tuple[str, str | os.PathLike]],
                    connections: Sequence[Sequence[str]],
                    exposed: Sequence[tuple[str, str, str]],
                    starts: Mapping[str, Mapping[str, Any]] | None = None,
                    step: float = 1e-3, description: str = "") -> Path:
    """Write a container FMU (FMI 2.0 co-simulation).

    Parameters
    ----------
    path : path-like
        The ``.fmu`` to write.
    name : str
        Model name.
    components : sequence of (instance, fmu path)
    connections : sequence of (start instance, output, end instance, input)
    exposed : sequence of (container variable name, instance, variable)
        Parameters and outputs of the components that the container shows.
    starts : mapping instance -> {variable: value}, optional
        Start values of exposed parameters (e.g. an SSP's parameter bindings).
    step : float
        The container's fixed internal step (s); communication steps are multiples of it.

    Returns
    -------
    pathlib.Path
    """
    from fmpy import read_model_description
    from fmpy.container_fmu import Configuration
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Connection
    from fmpy.model_description import (CoSimulation, DefaultExperiment, ModelDescription,
                                        Unknown)

    starts = starts or {}
    comps, variables, units = {}, {}, {}
    for inst, fmu in components:
        md = read_model_description(str(fmu))
        comps[inst] = Component(name=inst, filename=Path(fmu), modelDescription=md)
        variables[inst] = {v.name: v for v in md.modelVariables}
        units.update({u.name: u for u in md.unitDefinitions})

    def lookup(inst, var):
        if inst not in variables or var not in variables[inst]:
            raise ContainerError(f"{name}: no variable '{var}' in component '{inst}'")
        return variables[inst][var]

    md = ModelDescription(fmiVersion="2.0", modelName=name, description=description,
                          generationTool="rail-cosim with fmpy.container_fmu",
                          instantiationToken="{" + str(uuid.uuid4()) + "}")
    md.coSimulation = CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=step,
                                   canHandleVariableCommunicationStepSize=True)
    md.defaultExperiment = DefaultExperiment(startTime="0.0", stepSize=repr(step))
    mappings = {}
    for vr, (exposed_name, inst, var) in enumerate(exposed):
        source = lookup(inst, var)
        v = _container_variable(exposed_name, source, vr, starts.get(inst, {}).get(var),
                                f"{inst}.{var}: {source.description or ''}".strip(": "))
        md.modelVariables.append(v)
        mappings[v] = [(comps[inst], source)]
    used = {v.unit for v in md.modelVariables if v.unit}
    md.unitDefinitions = [units[u] for u in sorted(used) if u in units]
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    md.outputs = [Unknown(variable=v, dependencies=[]) for v in outputs]
    md.initialUnknowns = [Unknown(variable=v, dependencies=[]) for v in outputs]
    links = [Connection(startElement=comps[a], startConnectors=[_typed(lookup(a, x))],
                        endElement=comps[b], endConnectors=[_typed(lookup(b, y))])
             for a, x, b, y in connections]
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=list(comps.values()), connections=links,
                           variableMappings=mappings)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cosim-container-") as tmp:
        work = Path(tmp) / "unzip"
        work.mkdir()
        target = Path(tmp) / "out.fmu"
        create_container_fmu(config, work, target)
        _shift_value_references(target)
        shutil.move(str(target), path)
    os.chmod(path, 0o644)
    return path
