"""Reading SSP 1.0 system descriptions (``.ssp`` archives, ``.ssd`` files or folders).

Only what the master needs: components (name, FMU source), connections (with
``LinearTransformation``), inline or external ``ParameterBindings`` and the
``DefaultExperiment``. No FMU is touched here.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import CosimError
from cosim.master.archive import ArchiveError, Extraction, extract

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
    #: the unpacked archive the component sources point into (None for .ssd files and folders);
    #: removed by :meth:`close`, or when the description is garbage, or at exit
    workdir: Extraction | None = field(default=None, repr=False, compare=False)

    def close(self) -> None:
        """Remove the unpacked archive now (the components' FMU files go with it)."""
        if self.workdir is not None:
            self.workdir.cleanup()

    def __enter__(self) -> "SystemDescription":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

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


def _open(path: Path) -> tuple[Path, Path, Extraction | None]:
    """Return (ssd file, base folder, extraction); archives are checked and extracted to a
    temporary folder that the returned :class:`~cosim.master.archive.Extraction` removes."""
    if not path.exists():
        raise SSPError(f"{path}: no such SSP file or folder")
    if path.is_dir():
        return path / "SystemStructure.ssd", path, None
    if path.suffix == ".ssd":
        return path, path.parent, None
    try:
        tmp = extract(path, prefix="cosim-ssp-")
    except ArchiveError as exc:
        raise SSPError(f"{exc} (an .ssp must be a zip archive within the limits)") from None
    return tmp.path / "SystemStructure.ssd", tmp.path, tmp


def read_ssp(path) -> SystemDescription:
    """Read an ``.ssp``, ``.ssd`` or SSP folder into a :class:`SystemDescription`."""
    path = Path(path)
    ssd, base, workdir = _open(path)
    try:
        desc = _read(path, ssd, base)
    except BaseException:
        if workdir is not None:
            workdir.cleanup()
        raise
    desc.workdir = workdir
    return desc


def _read(path: Path, ssd: Path, base: Path) -> SystemDescription:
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
