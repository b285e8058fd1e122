"""Complete the modelDescription.xml that pythonfmu 0.7 writes.

pythonfmu writes no units, no UnitDefinitions, no output dependencies and no InitialUnknowns,
so ``fmpy.validation.validate_fmu`` rejects its FMUs and a master cannot tell direct
feedthrough from integrated outputs. :func:`complete_model_description` rewrites the file
inside a built ``.fmu`` from our :class:`~cosim.fmi.ports.Port` list, which is the single
source of truth for units, descriptions and dependencies.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Iterable, Mapping
from xml.etree import ElementTree as ET

from ..errors import CosimError
from .ports import Port, check_ports
from .units import BASE_UNITS, base_exponents

MODEL_DESCRIPTION = "modelDescription.xml"

# FMI 2.0 schema order of the children of fmiModelDescription.
_ROOT_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
               "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
               "ModelStructure")


class ModelDescriptionError(CosimError):
    """The modelDescription and the port list do not match."""


def _format_start(port: Port) -> str:
    # repr gives the shortest string that reads back to the same double.
    if port.type == "Boolean":
        return "true" if port.start else "false"
    if port.type == "String":
        return str(port.start)
    return repr(float(port.start)) if port.is_real else str(int(port.start))


def unit_definitions(unit_names: Iterable[str]) -> ET.Element:
    """``<UnitDefinitions>`` with one ``<Unit>`` and its ``<BaseUnit>`` exponents per unit.

    Parameters
    ----------
    unit_names : iterable of str
        Unit strings (see :mod:`cosim.fmi.units`); duplicates are merged.

    Returns
    -------
    xml.etree.ElementTree.Element
    """
    node = ET.Element("UnitDefinitions")
    for name in sorted(set(unit_names)):
        unit = ET.SubElement(node, "Unit", name=name)
        exps = base_exponents(name)
        ET.SubElement(unit, "BaseUnit", {b: str(exps[b]) for b in BASE_UNITS if b in exps})
    return node


def _complete_variable(sv: ET.Element, port: Port) -> None:
    """Make one ScalarVariable agree with its port (attributes, unit, start)."""
    sv.set("causality", port.causality)
    sv.set("variability", port.variability)
    if port.initial is None:
        sv.attrib.pop("initial", None)  # FMI 2.0: inputs carry no initial attribute
    else:
        sv.set("initial", port.initial)
    if port.description:
        sv.set("description", port.description)
    type_node = sv.find(port.type)
    if type_node is None:
        raise ModelDescriptionError(f"variable '{port.name}' is not of type {port.type} "
                                    f"in the modelDescription")
    if port.is_real:
        type_node.set("unit", port.unit)
    if port.initial == "calculated":
        type_node.attrib.pop("start", None)
    elif port.start is not None:
        type_node.set("start", _format_start(port))


def _dependency_indices(port: Port, input_index: Mapping[str, int]) -> list[int] | None:
    """1-based indices of the inputs an output depends on; None if unknown."""
    if port.depends_on is None:
        return None
    if port.depends_on == "all":
        return sorted(input_index.values())
    return sorted(input_index[name] for name in port.depends_on)


def _unknown(parent: ET.Element, index: int, deps: list[int] | None) -> None:
    attrib = {"index": str(index)}
    if deps is not None:
        attrib["dependencies"] = " ".join(map(str, deps))
    ET.SubElement(parent, "Unknown", attrib)


def model_structure(ports: list[Port], index: Mapping[str, int]) -> ET.Element:
    """``<ModelStructure>`` with Outputs and InitialUnknowns for a co-simulation FMU.

    Outputs: every output, with the inputs it depends on. InitialUnknowns: exactly the set
    FMI 2.0 (and fmpy.validation) requires for co-simulation -- outputs with initial
    ``approx``/``calculated`` and calculated parameters. At initialisation they may also
    depend on the exact parameters, which are therefore listed with their inputs.

    Parameters
    ----------
    ports : list of Port
    index : mapping name -> 1-based ScalarVariable index

    Returns
    -------
    xml.etree.ElementTree.Element
    """
    inputs = {p.name: index[p.name] for p in ports if p.causality == "input"}
    params = sorted(index[p.name] for p in ports
                    if p.causality == "parameter" and p.initial == "exact")
    node = ET.Element("ModelStructure")
    outputs = sorted((index[p.name], p) for p in ports if p.causality == "output")
    if outputs:
        out_node = ET.SubElement(node, "Outputs")
        for i, p in outputs:
            _unknown(out_node, i, _dependency_indices(p, inputs))
    initial = sorted((index[p.name], p) for p in ports
                     if (p.causality == "output" and p.initial in ("approx", "calculated"))
                     or p.causality == "calculatedParameter")
    if initial:
        init_node = ET.SubElement(node, "InitialUnknowns")
        for i, p in initial:
            deps = params if p.causality == "calculatedParameter" else _dependency_indices(p, inputs)
            _unknown(init_node, i, None if deps is None else sorted(set(deps) | set(params)))
    return node


def _insert_in_order(root: ET.Element, child: ET.Element) -> None:
    """Insert ``child`` at its schema position among the root's children."""
    rank = _ROOT_ORDER.index(child.tag)
    for pos, existing in enumerate(list(root)):
        if existing.tag in _ROOT_ORDER and _ROOT_ORDER.index(existing.tag) > rank:
            root.insert(pos, child)
            return
    root.append(child)


def complete_xml(root: ET.Element, ports: Iterable[Port],
                 capabilities: Mapping[str, bool] | None = None) -> ET.Element:
    """Complete a parsed modelDescription in place (idempotent).

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        The ``fmiModelDescription`` element.
    ports : iterable of Port
        Must name exactly the model's variables.
    capabilities : mapping, optional
        CoSimulation attributes to set, e.g. ``{"canGetAndSetFMUstate": True}``.

    Returns
    -------
    xml.etree.ElementTree.Element
        ``root``.

    Raises
    ------
    ModelDescriptionError
        If ports and variables differ.
    """
    ports = check_ports(ports)
    by_name = {p.name: p for p in ports}
    variables = root.find("ModelVariables")
    svs = list(variables) if variables is not None else []
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    missing, extra = set(by_name) - set(index), set(index) - set(by_name)
    if missing or extra:
        raise ModelDescriptionError(f"ports without variable: {sorted(missing)}; "
                                    f"variables without port: {sorted(extra)}")
    for sv in svs:
        _complete_variable(sv, by_name[sv.get("name")])
    for tag in ("UnitDefinitions", "ModelStructure"):
        for old in root.findall(tag):
            root.remove(old)
    real_units = [p.unit for p in ports if p.is_real]
    if real_units:
        _insert_in_order(root, unit_definitions(real_units))
    root.append(model_structure(ports, index))
    cosim_node = root.find("CoSimulation")
    for key, value in (capabilities or {}).items():
        if cosim_node is None:
            raise ModelDescriptionError("no CoSimulation element to set capabilities on")
        cosim_node.set(key, str(bool(value)).lower())
    return root


def read_xml(fmu_path: Path) -> ET.Element:
    """Parse the modelDescription.xml of an ``.fmu`` archive."""
    with zipfile.ZipFile(fmu_path) as zf:
        return ET.fromstring(zf.read(MODEL_DESCRIPTION))


def _rewrite_member(zip_path: Path, member: str, data: bytes) -> None:
    """Replace one member of a zip archive, keeping the others byte for byte."""
    fd, tmp = tempfile.mkstemp(suffix=".fmu", dir=zip_path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(zip_path) as src, zipfile.ZipFile(tmp, "w") as dst:
            for info in src.infolist():
                if info.filename != member:
                    dst.writestr(info, src.read(info.filename))
            dst.writestr(member, data, compress_type=zipfile.ZIP_DEFLATED)
        shutil.move(tmp, zip_path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def complete_model_description(fmu_path: str | os.PathLike, ports: Iterable[Port],
                               capabilities: Mapping[str, bool] | None = None) -> Path:
    """Rewrite modelDescription.xml inside a built ``.fmu`` from its ports.

    Adds UnitDefinitions (BaseUnit exponents, ``rad`` kept), a ``unit`` on every Real,
    descriptions, FMI-consistent causality/variability/initial, ModelStructure Outputs with
    dependencies and InitialUnknowns. Afterwards ``fmpy.validation.validate_fmu`` reports no
    problem.

    Parameters
    ----------
    fmu_path : path-like
        The ``.fmu`` archive, modified in place.
    ports : iterable of Port
        The FMU's ports (names must match its variables).
    capabilities : mapping, optional
        CoSimulation attributes, e.g. ``{"canGetAndSetFMUstate": True}``.

    Returns
    -------
    pathlib.Path
        ``fmu_path``.
    """
    fmu_path = Path(fmu_path)
    root = complete_xml(read_xml(fmu_path), ports, capabilities)
    ET.indent(root)
    data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    _rewrite_member(fmu_path, MODEL_DESCRIPTION, data)
    return fmu_path
