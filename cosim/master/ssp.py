"""Reading SSP 1.0 system descriptions (``.ssp`` archives, ``.ssd`` files or folders).

Only what the master needs: components (name, FMU source), connections (with
``LinearTransformation``), inline or external ``ParameterBindings`` and the
``DefaultExperiment``. No FMU is touched here.
"""
from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import CosimError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}


class SSPError(CosimError):
    """An SSP file is missing, malformed or refers to something that does not exist."""


@dataclass
class Component:
    """One FMU instance of the system."""

    name: str
    source: Path
    parameters: dict = field(default_factory=dict)   # variable name -> value (float/int/bool/str)


@dataclass
class Connection:
    """``start.connector -> end.connector`` with ``value = factor * x + offset``."""

    start: str
    start_connector: str
    end: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class SystemDescription:
    name: str
    path: Path
    components: list
    connections: list
    start_time: float | None = None
    stop_time: float | None = None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise SSPError(f"{self.path}: no component '{name}'; components: {', '.join(c.name for c in self.components)}")


def _boolean(text: str) -> bool:
    if text not in ("true", "false", "1", "0"):   # xs:boolean
        raise ValueError(f"{text!r} is not an xs:boolean (true, false, 1, 0)")
    return text in ("true", "1")


def _value(el) -> object:
    """The typed value of an ``ssv:Parameter`` (the master checks it against the variable)."""
    for tag, conv in (("Real", float), ("Integer", int), ("Boolean", _boolean), ("String", str)):
        node = el.find(f"ssv:{tag}", NS)
        if node is not None:
            try:
                return conv(node.get("value"))
            except (TypeError, ValueError) as exc:
                raise SSPError(f"parameter '{el.get('name')}': {tag} value {node.get('value')!r} is invalid "
                               f"({exc})") from None
    raise SSPError(f"parameter '{el.get('name')}' has no Real/Integer/Boolean/String value")


def _parameter_set(root) -> dict:
    return {p.get("name"): _value(p) for p in root.iterfind(".//ssv:Parameter", NS)}


def _bindings(comp_el, base: Path) -> dict:
    params = {}
    for binding in comp_el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        prefix = binding.get("prefix", "")
        src = binding.get("source")
        if src:
            path = base / src
            if not path.exists():
                raise SSPError(f"{path}: parameter values file referenced by component '{comp_el.get('name')}' does not exist")
            values = _parameter_set(ET.parse(path).getroot())
        else:
            values = _parameter_set(binding)
        params.update({prefix + k: v for k, v in values.items()})
    return params


def _open(path: Path) -> tuple[Path, Path]:
    """Return (ssd file, base folder); archives are extracted to a temporary folder."""
    if not path.exists():
        raise SSPError(f"{path}: no such SSP file or folder")
    if path.is_dir():
        return path / "SystemStructure.ssd", path
    if path.suffix == ".ssd":
        return path, path.parent
    try:
        tmp = Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
    except zipfile.BadZipFile:
        raise SSPError(f"{path}: not a zip archive (an .ssp must be one)") from None
    return tmp / "SystemStructure.ssd", tmp


def read_ssp(path) -> SystemDescription:
    """Read an ``.ssp``, ``.ssd`` or SSP folder into a :class:`SystemDescription`."""
    path = Path(path)
    ssd, base = _open(path)
    if not ssd.exists():
        raise SSPError(f"{path}: no SystemStructure.ssd inside")
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise SSPError(f"{ssd}: malformed XML ({exc})") from None
    system = root.find("ssd:System", NS)
    if system is None:
        raise SSPError(f"{ssd}: no ssd:System element")
    comps = []
    for el in system.iterfind("ssd:Elements/ssd:Component", NS):
        src = el.get("source")
        if not src:
            raise SSPError(f"{ssd}: component '{el.get('name')}' has no source")
        comps.append(Component(el.get("name"), base / src, _bindings(el, base)))
    conns = []
    for el in system.iterfind("ssd:Connections/ssd:Connection", NS):
        if el.get("startElement") is None or el.get("endElement") is None:
            raise SSPError(f"{ssd}: connection {el.get('startConnector')} -> {el.get('endConnector')} "
                           "uses a system-level connector; only component-to-component connections are supported")
        lt = el.find("ssc:LinearTransformation", NS)
        conns.append(Connection(el.get("startElement"), el.get("startConnector"), el.get("endElement"),
                                el.get("endConnector"),
                                float(lt.get("factor", 1.0)) if lt is not None else 1.0,
                                float(lt.get("offset", 0.0)) if lt is not None else 0.0))
    exp = root.find("ssd:DefaultExperiment", NS)
    start = float(exp.get("startTime")) if exp is not None and exp.get("startTime") else None
    stop = float(exp.get("stopTime")) if exp is not None and exp.get("stopTime") else None
    return SystemDescription(system.get("name", path.stem), path, comps, conns, start, stop)
