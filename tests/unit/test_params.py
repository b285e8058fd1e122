"""Parameter sets: completeness, units, sources and every kind of bad input."""
import math

import pytest

from cosim import params
from cosim.errors import ParameterError


@pytest.mark.parametrize("vehicle", list(params.VEHICLES))
def test_builtin_sets_are_complete(vehicle):
    p = params.load(vehicle)
    for rec in p.records():
        assert rec.unit and rec.source and rec.description
        assert rec.kind in params.KINDS
        if rec.assumed:
            assert any(w in rec.source.lower() for w in ("assumed", "taken as", "erratum", "identified"))


def test_seed_values_and_symbols():
    m = params.load("metro")
    assert m.K_sy == 5.0e5 and m["lambda"] == 0.05 and m.f33 == 1.023e7 and m.r0 == 0.42
    pb = params.load("power-bogie")
    assert pb.K_my == 1.0e5 and pb.I_g == 23.7 and pb.C_s == 2.53e5
    assert math.isinf(pb.R_w2)


def test_seed_printed_variants_restore_the_printed_tables():
    """The corrected / identified values differ from the seeds; the printed ones stay reachable."""
    m = params.load("metro", variant="seed-printed")
    assert m.f33 == 10.23e7 and "as printed" in m.meta("f33").source
    pb = params.load("power-bogie", variant="seed-printed")
    assert (pb.C_s, pb.K_ds, pb["lambda"]) == (25300, 1.0e7, 0.15)
    # a variant changes only what it names
    d, v = params.load("metro").to_dict(), m.to_dict()
    assert {k for k in d if d[k] != v[k]} == {"f33"}
    assert params.variant_values("metro", "seed-printed") == {"f33": 10.23e7}
    assert params.variant_values("metro", None) == {} == params.variant_values("metro", "default")
    # --set still goes on top of a variant
    assert params.load("metro", variant="seed-printed", overrides={"f33": 2e7}).f33 == 2e7


def test_unknown_variant_is_refused_with_the_choices():
    with pytest.raises(ParameterError) as exc:
        params.load("metro", variant="printed")
    assert "printed" in str(exc.value) and "seed-printed" in str(exc.value) and "default" in str(exc.value)


def test_metro_f33_erratum_from_hertz_kalker():
    """Seed 001 Table 4's f33 = 10.23e7 N is a misprint for 10.23e6 N.

    Evidence computed by our own Hertz/Kalker code at the metro's wheel load (not typed in):
    Kalker's longitudinal / lateral ratio for this near-circular contact is about 1.1, the
    printed f33 / f11 is 10.85; the printed f11 and the corrected f33 both sit within 15 % of
    the computed coefficients, the printed f33 is ten times off.
    """
    from cosim.physics.hertz_kalker import creep_coefficients
    m = params.load("metro")
    wheel_load = (m.m_c / 4 + m.m_b / 2 + m.m_w) * m.g / 2          # N, per wheel
    c = creep_coefficients(wheel_load, 2.06e11, 0.25, m.r0, math.inf, math.inf, 0.30)
    assert 1.0 < c.lon / c.lat < 1.25
    printed = params.load("metro", variant="seed-printed")
    assert printed.f33 / printed.f11 > 5 * c.lon / c.lat
    assert m.f11 == pytest.approx(c.lat, rel=0.15)
    assert m.f33 == pytest.approx(c.lon, rel=0.15)
    assert printed.f33 / c.lon > 8


def _write(tmp_path, text):
    f = tmp_path / "mine.toml"
    f.write_text(text)
    return f


def _full_file(tmp_path, vehicle, change=None, drop=None, extra=None):
    p = params.load(vehicle).to_dict()
    p.update(change or {})
    for k in drop or []:
        p.pop(k)
    p.update(extra or {})
    lines = [f'{k} = {"inf" if math.isinf(v) else repr(v)}' if isinstance(v, float) else f"{k} = {v}"
             for k, v in p.items()]
    return _write(tmp_path, "\n".join(lines))


def test_user_file_roundtrip(tmp_path):
    f = _full_file(tmp_path, "metro", change={"K_sy": 4e5})
    p = params.load("metro", path=f)
    assert p.K_sy == 4e5 and p.m_c == 48200


@pytest.mark.parametrize("change,key,allowed", [
    ({"K_sy": -1.0}, "K_sy", ">= 0"),
    ({"m_c": 0.0}, "m_c", "> 0"),
    ({"l_p": -1.08}, "l_p", "> 0"),
    ({"C_sz": "'soft'"}, "C_sz", "number"),
    ({"I_cx": "nan"}, "I_cx", "finite"),
    ({"K_pz": "inf"}, "K_pz", "finite"),
    ({"lambda": 0.0}, "lambda", "0 < value"),
])
def test_bad_values_in_file_name_file_key_value_range(tmp_path, change, key, allowed):
    p = params.load("metro").to_dict()
    lines = [f"{k} = {change[k] if k in change else repr(v)}" for k, v in p.items()]
    f = _write(tmp_path, "\n".join(lines))
    with pytest.raises(ParameterError) as exc:
        params.load("metro", path=f)
    msg = str(exc.value)
    assert str(f) in msg and f"'{key}'" in msg and allowed in msg


def test_missing_and_unknown_keys(tmp_path):
    with pytest.raises(ParameterError, match="missing: K_sy"):
        params.load("metro", path=_full_file(tmp_path, "metro", drop=["K_sy"]))
    with pytest.raises(ParameterError, match=r"unknown parameter 'K_sx_'.*did you mean K_sx"):
        params.load("metro", path=_full_file(tmp_path, "metro", extra={"K_sx_": 1.0}))


def test_unit_mismatch(tmp_path):
    p = params.load("metro").to_dict()
    lines = [f"{k} = {v!r}" for k, v in p.items() if k != "K_sy"] + ['K_sy = { value = 5e5, unit = "kN/m" }']
    with pytest.raises(ParameterError, match="unit 'N/m'"):
        params.load("metro", path=_write(tmp_path, "\n".join(lines)))


def test_overrides_are_validated_the_same_way():
    assert params.load("power-bogie", overrides={"K_my": "2e5"}).K_my == 2e5
    with pytest.raises(ParameterError, match=r"--set: parameter 'K_my' = .*>= 0"):
        params.load("power-bogie", overrides={"K_my": "-2e5"})
    with pytest.raises(ParameterError, match="did you mean K_my"):
        params.load("power-bogie", overrides={"Kmy": "2e5"})
    with pytest.raises(ParameterError, match="NAME=VALUE"):
        params.parse_overrides(["K_my:2e5"])
    assert params.parse_overrides(["K_my = 2e5"]) == {"K_my": "2e5"}


def test_geometry_consistency_is_enforced():
    with pytest.raises(ParameterError, match="b5 \\+ b6"):
        params.load("power-bogie", overrides={"b5": 0.5})
    assert params.load("power-bogie", overrides={"b5": 0.5, "b6": 0.2}).b5 == 0.5


def test_unknown_vehicle():
    with pytest.raises(ParameterError, match="metro or power-bogie"):
        params.load("tram")
