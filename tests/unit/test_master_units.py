"""Unit checks of connections on every path, as docs/master.md states the rules.

Both declared (same string, same dimension written otherwise, different dimension), one
missing (either end), both missing, factor 1 and not 1, offset, unit definitions with a
factor or an offset, names that cannot be resolved, non-Real connections with a factor.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from master_fakes import Recorder

from cosim.errors import ConfigurationError
from cosim.master import CoSystem, Execution, Jacobi
from cosim.master.ssp import Connection


def _md(*units):
    """A modelDescription stand-in with UnitDefinitions ``(name, {base: exp}, factor, offset)``."""
    defs = []
    for name, exps, factor, offset in units:
        base = SimpleNamespace(kg=0, m=0, s=0, A=0, K=0, mol=0, cd=0, rad=0, factor=factor, offset=offset)
        for k, v in exps.items():
            setattr(base, k, v)
        defs.append(SimpleNamespace(name=name, baseUnit=base))
    return SimpleNamespace(unitDefinitions=defs)


def system(us, ud, factor=1.0, offset=0.0, md_src=None, md_dst=None):
    src = Recorder("src", [], ["y"], s0=2.0, units={"y": us}, md=md_src)
    dst = Recorder("dst", ["u"], ["y"], units={"u": ud}, md=md_dst)
    return CoSystem({"src": src, "dst": dst}, [Connection("src", "y", "dst", "u", factor, offset)])


def received(sysm):
    """The value the end received at the first step (the start's output is 2.0)."""
    Execution(sysm, Jacobi(), step=0.1).run(0.1)
    return sysm.slaves["dst"].calls[0].inputs["u"]


@pytest.mark.parametrize("us,ud,factor,offset,expect", [
    ("N", "N", 1.0, 0.0, 2.0),                 # both declared, same
    ("N", "kg m/s2", 1.0, 0.0, 2.0),           # same dimension, written otherwise
    ("N m", "J", 1.0, 0.0, 2.0),
    ("m", None, 1.0, 0.0, 2.0),                # end without unit: accepts any
    (None, None, 1.0, 0.0, 2.0),               # both missing
    ("m", "m", 0.5, 0.0, 1.0),                 # factor not 1 on matching units: applied
    ("m", "m", 1.0, 0.25, 2.25),               # offset: applied
    ("m", None, 3.0, -1.0, 5.0),
    ("furlong", "furlong", 1.0, 0.0, 2.0),     # unresolvable, but the same name
])
def test_accepted_connections_deliver_the_transformed_value(us, ud, factor, offset, expect):
    assert received(system(us, ud, factor, offset)) == expect


@pytest.mark.parametrize("us,ud,factor,offset,match", [
    ("N", "N m", 1.0, 0.0, r"unit mismatch 'N' -> 'N m' \(base-unit exponents kg m s-2 vs kg m2 s-2\)"),
    ("N", "N m", 1.0000001, 0.0, "unit mismatch 'N' -> 'N m'"),     # a factor does not hide it
    ("N", "N m", 1.0, 0.5, "unit mismatch 'N' -> 'N m'"),           # nor an offset
    ("m", "1", 1.0, 0.0, "unit mismatch 'm' -> '1'"),
    ("N/m", "N/rad", 1.0, 0.0, "unit mismatch"),                    # rad is a base unit
    (None, "m", 1.0, 0.0, "unit mismatch: the start declares no unit, the end expects 'm'"),
    (None, "m", 2.0, 0.0, "unit mismatch: the start declares no unit"),
    ("furlong", "m", 1.0, 0.0, "unit mismatch .*'furlong' is not defined"),
    ("m", "furlong", 1.0, 0.0, "unit mismatch .*'furlong' is not defined"),
])
def test_refused_connections_name_both_units(us, ud, factor, offset, match):
    with pytest.raises(ConfigurationError, match=r"connection src\.y -> dst\.u: " + match):
        system(us, ud, factor, offset)


def test_unit_definitions_with_factor_and_offset_are_converted():
    mm = _md(("mm", {"m": 1}, 1e-3, 0.0))
    assert received(system("mm", "m", md_src=mm)) == pytest.approx(2e-3, rel=1e-15)
    # unit conversion first, then the connection's own factor and offset
    assert received(system("mm", "m", 10.0, 1.0, md_src=mm)) == pytest.approx(1.02, rel=1e-15)
    temps = _md(("degC", {"K": 1}, 1.0, 273.15), ("K", {"K": 1}, 1.0, 0.0))
    assert received(system("degC", "K", md_src=temps, md_dst=temps)) == pytest.approx(275.15, rel=1e-15)
    with pytest.raises(ConfigurationError, match="unit mismatch 'mm' -> 's'"):
        system("mm", "s", md_src=mm)


def test_non_real_connections_take_no_transformation():
    src = Recorder("src", [], ["y"])
    dst = Recorder("dst", ["u"], ["y"])
    src.variables["y"].type = dst.variables["u"].type = "Integer"
    CoSystem({"src": src, "dst": dst}, [Connection("src", "y", "dst", "u")])
    with pytest.raises(ConfigurationError, match="LinearTransformation .* applies to Real connections only, not Integer"):
        CoSystem({"src": src, "dst": dst}, [Connection("src", "y", "dst", "u", 2.0, 0.0)])
    dst.variables["u"].type = "Boolean"
    with pytest.raises(ConfigurationError, match="types Integer -> Boolean are incompatible"):
        CoSystem({"src": src, "dst": dst}, [Connection("src", "y", "dst", "u")])


@pytest.mark.parametrize("kind,value,ok", [
    ("Real", 2.5, True), ("Real", 3, True), ("Real", True, False), ("Real", "1.0", False),
    ("Integer", 3, True), ("Integer", 3.0, True), ("Integer", 2.7, False), ("Integer", False, False),
    ("Integer", 2**31, False), ("Boolean", True, True), ("Boolean", np.bool_(False), True),
    ("Boolean", "false", False), ("Boolean", 0, False), ("String", "x", True), ("String", 1, False),
])
def test_bindings_are_checked_against_the_variable_type(kind, value, ok):
    s = Recorder("s", ["p"], ["y"])
    s.variables["p"].type = kind
    s.variables["p"].causality = "parameter"
    if ok:
        CoSystem({"s": s}, [], {"s": {"p": value}})
    else:
        with pytest.raises(ConfigurationError, match=rf"parameter binding s\.p = .* does not fit the {kind} variable"):
            CoSystem({"s": s}, [], {"s": {"p": value}})
