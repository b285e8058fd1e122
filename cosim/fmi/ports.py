"""Port declarations of our FMUs (see ``docs/ports.md``) and helpers for vector ports.

A :class:`Port` is one FMI 2.0 scalar variable with everything the modelDescription needs:
causality, variability, initial, SI unit, description, start and, for outputs, the inputs it
depends on (direct feedthrough), which ``ModelStructure/Outputs`` declares.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

from ..errors import CosimError
from . import units as _units

CAUSALITIES = ("input", "output", "parameter", "calculatedParameter", "local")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
TYPES = ("Real", "Integer", "Boolean", "String")
INITIALS = ("exact", "approx", "calculated")

# FMI 2.0 table of legal (causality, variability, initial); inputs carry no initial.
LEGAL = {
    ("parameter", "fixed", "exact"), ("parameter", "tunable", "exact"),
    ("calculatedParameter", "fixed", "calculated"), ("calculatedParameter", "fixed", "approx"),
    ("calculatedParameter", "tunable", "calculated"), ("calculatedParameter", "tunable", "approx"),
    ("input", "discrete", None), ("input", "continuous", None),
    ("output", "constant", "exact"),
    ("output", "discrete", "calculated"), ("output", "discrete", "exact"),
    ("output", "discrete", "approx"),
    ("output", "continuous", "calculated"), ("output", "continuous", "exact"),
    ("output", "continuous", "approx"),
    ("local", "constant", "exact"),
    ("local", "fixed", "calculated"), ("local", "fixed", "approx"),
    ("local", "tunable", "calculated"), ("local", "tunable", "approx"),
    ("local", "discrete", "calculated"), ("local", "discrete", "exact"),
    ("local", "discrete", "approx"),
    ("local", "continuous", "calculated"), ("local", "continuous", "exact"),
    ("local", "continuous", "approx"),
}


#: start value of an input without one, and the cast of a start value, per type
_ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}
_CAST = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


class PortError(CosimError, ValueError):
    """A port declaration is inconsistent."""


@dataclass(frozen=True)
class Port:
    """One FMI 2.0 scalar variable of an FMU.

    Parameters
    ----------
    name : str
        Variable name, ``body.quantity`` (``docs/ports.md``).
    causality : str
        ``input``, ``output``, ``parameter``, ``calculatedParameter`` or ``local``.
    unit : str
        SI unit string (``"N/m"``, ``"N s/m"``, ``"rad/s"``, ``"kg m2"``, ``"1"``), see
        :mod:`cosim.fmi.units`. Integers, Booleans and Strings carry no unit and ignore it.
    description : str
        One line saying what the value is (frame, sign, body it acts on).
    start : float, int, bool or str, optional
        Start value. Required for parameters; inputs default to 0 (equilibrium); outputs and
        locals with a start become ``initial="exact"``.
    variability : str, optional
        Default: ``fixed`` for parameters, ``discrete`` for Integer, Boolean and String,
        ``continuous`` for Real.
    type : str
        ``Real``, ``Integer``, ``Boolean`` or ``String``.
    initial : str, optional
        Default: none for inputs, ``exact`` for parameters, ``calculated`` for outputs and
        locals without a start, ``exact`` with one.
    depends_on : sequence of str, "all" or None
        Outputs only: names of the inputs the output depends on at the same instant (direct
        feedthrough); ``"all"`` (default) for every input, ``[]`` for none (e.g. integrated
        states), ``None`` if unknown (the Outputs entry then has no ``dependencies``).
    """

    name: str
    causality: str
    unit: str = "1"
    description: str = ""
    start: float | int | bool | str | None = None
    variability: str | None = None
    type: str = "Real"
    initial: str | None = None
    depends_on: Sequence[str] | str | None = field(default="all")

    def __post_init__(self):
        _check_enum(self, "causality", CAUSALITIES)
        _check_enum(self, "type", TYPES)
        _set(self, "variability", self.variability or self._default_variability())
        _check_enum(self, "variability", VARIABILITIES)
        _set(self, "initial", self.initial if self.initial is not None else self._default_initial())
        if self.initial is not None:
            _check_enum(self, "initial", INITIALS)
        self._check_start_and_unit()
        self._normalise_dependencies()
        if (self.causality, self.variability, self.initial) not in LEGAL:
            raise PortError(f"port '{self.name}': causality={self.causality}, variability="
                            f"{self.variability}, initial={self.initial} is not allowed by FMI 2.0")
        if self.type != "Real" and self.variability == "continuous":
            raise PortError(f"port '{self.name}': a{'n' if self.type == 'Integer' else ''} {self.type} cannot be continuous")

    def _default_variability(self) -> str:
        if self.causality in ("parameter", "calculatedParameter"):
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    def _default_initial(self) -> str | None:
        if self.causality == "input":
            return None
        if self.causality == "parameter" or self.variability == "constant":
            return "exact"
        return "calculated" if self.start is None else "exact"

    def _check_start_and_unit(self):
        if not self.name or self.name != self.name.strip():
            raise PortError(f"port name {self.name!r} is empty or has surrounding blanks")
        if self.causality == "input" and self.start is None:
            _set(self, "start", _ZERO[self.type])
        if self.initial in ("exact", "approx") and self.start is None:
            raise PortError(f"port '{self.name}': initial={self.initial} needs a start value")
        if self.initial == "calculated" and self.start is not None:
            raise PortError(f"port '{self.name}': initial=calculated must not have a start value")
        if self.start is not None:
            _set(self, "start", _CAST[self.type](self.start))
        if self.type != "Real":
            _set(self, "unit", "1")
        try:
            _units.base_exponents(self.unit)
        except _units.UnitError as exc:
            raise PortError(f"port '{self.name}': {exc}") from None

    def _normalise_dependencies(self):
        deps = self.depends_on
        if self.causality != "output":
            _set(self, "depends_on", None)
        elif isinstance(deps, str):
            if deps != "all":
                raise PortError(f"port '{self.name}': depends_on must be a list of input "
                                f"names, 'all', [] or None, not {deps!r}")
        elif deps is not None:
            _set(self, "depends_on", tuple(deps))

    @property
    def is_real(self) -> bool:
        """True for ``Real`` ports."""
        return self.type == "Real"


def _set(port: Port, name: str, value) -> None:
    # The dataclass is frozen so that port lists can be shared between instances safely;
    # normalisation happens once, here.
    object.__setattr__(port, name, value)


def _check_enum(port: Port, name: str, allowed: Sequence[str]) -> None:
    value = getattr(port, name)
    if value not in allowed:
        raise PortError(f"port '{port.name}': {name}={value!r}; allowed: {', '.join(allowed)}")


def check_ports(ports: Iterable[Port]) -> list[Port]:
    """Check a port list as a whole and return it as a list.

    Names must be unique and every ``depends_on`` entry must name an input of the list.

    Parameters
    ----------
    ports : iterable of Port

    Returns
    -------
    list of Port

    Raises
    ------
    PortError
        On a duplicate name or a dependency that is not an input.
    """
    ports = list(ports)
    seen: set[str] = set()
    for p in ports:
        if not isinstance(p, Port):
            raise PortError(f"not a Port: {p!r}")
        if p.name in seen:
            raise PortError(f"duplicate port name '{p.name}'")
        seen.add(p.name)
    inputs = {p.name for p in ports if p.causality == "input"}
    for p in ports:
        if isinstance(p.depends_on, tuple):
            unknown = [d for d in p.depends_on if d not in inputs]
            if unknown:
                raise PortError(f"output '{p.name}' depends on {unknown}, which are not inputs")
    return ports


def vector_ports(prefix: str, names: Sequence[str], causality: str,
                 units: str | Sequence[str] = "1", description: str = "{name}",
                 **common) -> list[Port]:
    """Ports ``prefix + name`` for each name, sharing causality and the other fields.

    Parameters
    ----------
    prefix : str
        E.g. ``"wheelset."``.
    names : sequence of str
        E.g. ``["y", "z", "phi", "psi"]``.
    causality : str
    units : str or sequence of str
        One unit for all or one per name.
    description : str
        Format string with ``{name}`` (the short name) and ``{full}`` (the port name).
    **common
        Further :class:`Port` fields (start, variability, depends_on, ...).

    Returns
    -------
    list of Port
    """
    unit_list = [units] * len(names) if isinstance(units, str) else list(units)
    if len(unit_list) != len(names):
        raise PortError(f"vector_ports('{prefix}'): {len(names)} names but {len(unit_list)} units")
    return [Port(prefix + n, causality, unit=u,
                 description=description.format(name=n, full=prefix + n), **common)
            for n, u in zip(names, unit_list)]


def jacobian_name(prefix: str, force: str, coordinate: str) -> str:
    """Name of the Jacobian entry d force / d coordinate: ``f"{prefix}J_{force}_{coordinate}"``."""
    return f"{prefix}J_{force}_{coordinate}"


def jacobian_ports(prefix: str, forces: Sequence[tuple[str, str]],
                   coordinates: Sequence[tuple[str, str]], causality: str = "output",
                   description: str = "d {force} / d {coordinate}", **common) -> list[Port]:
    """Ports of a Jacobian block ``J_<F>_<q>``, row-major (forces outer, coordinates inner).

    Parameters
    ----------
    prefix : str
        E.g. ``"contact."``.
    forces : sequence of (name, unit)
        E.g. ``[("Fy", "N"), ("Mz", "N m")]``.
    coordinates : sequence of (name, unit)
        E.g. ``[("y", "m"), ("psi", "rad"), ("y_dot", "m/s")]``.
    causality : str
        ``output`` for the force element, ``input`` for the body that receives it.
    description : str
        Format string with ``{force}`` and ``{coordinate}``.
    **common
        Further :class:`Port` fields.

    Returns
    -------
    list of Port
        Units are force unit / coordinate unit, e.g. ``N s/rad`` for ``J_Fy_psi_dot``.
    """
    return [Port(jacobian_name(prefix, f, q), causality, unit=_units.ratio(fu, qu),
                 description=description.format(force=f, coordinate=q), **common)
            for f, fu in forces for q, qu in coordinates]


def names(ports: Iterable[Port], causality: str | None = None) -> list[str]:
    """Names of ``ports``, optionally only those of one causality."""
    return [p.name for p in ports if causality is None or p.causality == causality]
