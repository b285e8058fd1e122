"""Design of experiments: design order, main effects, levels validation (seed 001 Table 3)."""
import itertools

import numpy as np
import pytest

from cosim.errors import ConfigurationError, CosimError, ParameterError
from cosim.studies import doe


def test_design_is_table3_order_and_a_full_factorial():
    rows = doe.design(3)
    signs = ["".join("+" if s > 0 else "-" for s in r) for r in rows]
    assert signs == [row[0] for row in doe.SEED001_TABLE3]
    for n in (1, 2, 4, 5):
        d = doe.design(n)
        assert sorted(d) == sorted(itertools.product((-1, 1), repeat=n))   # every combination once
        assert np.allclose(np.asarray(d).sum(axis=0), 0)                     # balanced columns


def test_main_effects_recover_a_linear_model_exactly():
    """y = b0 + sum b_i x_i (+ an interaction, orthogonal to the main effects) -> effect_i = 2 b_i."""
    rng = np.random.default_rng(4)
    b = rng.normal(size=5)
    x = np.asarray(doe.design(4), float)
    y = b[0] + x @ b[1:] + 0.7 * x[:, 0] * x[:, 1]
    assert doe.main_effects(x, y) == pytest.approx(2 * b[1:], rel=1e-12)


def test_seed_effects_from_table3_by_hand():
    eff = doe.seed_effects()
    hi = [0.383800, 0.312300, 0.484500, 0.338670]   # K_sy high: tests 3, 5, 7, 8
    lo = [0.074482, 0.288860, 0.136450, 0.296290]
    assert eff["std_acc_lateral"]["K_sy"] == pytest.approx(np.mean(hi) - np.mean(lo), rel=1e-12)
    assert all(v < 0 for v in eff["std_stroke_lateral"].values())


def test_default_and_given_levels():
    lv = doe.resolve_levels("metro", ["C_sy", "K_sy"])
    assert lv["C_sy"] == (4.5e4, 5.5e4) and lv["K_sy"] == (4.5e5, 5.5e5)
    lv = doe.resolve_levels("metro", ["C_sy"], doe.parse_levels("C_sy=1e4:3e4"))
    assert lv["C_sy"] == (1e4, 3e4)


@pytest.mark.parametrize("factors, levels, exc, match", [
    (["C_sy", "K_nope"], None, ParameterError, "K_nope"),
    (["C_sy", "C_sy"], None, ConfigurationError, "repeats"),
    (["C_sy"], "C_sy=-1:3e4", ParameterError, "C_sy"),
    (["C_sy"], "C_sy=3e4:1e4", ParameterError, "LOW < HIGH"),
    (["C_sy"], "K_sy=1:2", ConfigurationError, "not among --factors"),
    ([], None, ConfigurationError, "allowed: 1..8"),
])
def test_bad_factors_and_levels(factors, levels, exc, match):
    with pytest.raises(exc, match=match):
        doe.resolve_levels("metro", factors, doe.parse_levels(levels))


def test_malformed_levels_text():
    with pytest.raises(CosimError, match="NAME=LOW:HIGH"):
        doe.parse_levels("C_sy=1e4")


def test_doe_study_monolithic_writes_table3_and_checks_linearity(tmp_path):
    """Two factors, monolithic engine, serial: the table, effects, claims and plot are written,
    and every case's response is the one a separate ride case gives (second path)."""
    from cosim.studies.ride import RideCase, ride_case
    res = doe.doe_study(["K_sy", "K_cpy"], speeds=[90.0], engine="monolithic", ssp=None, stop=5.0,
                        out=tmp_path, scheduler="serial")
    assert [t["signs"] for t in res["tests"]] == ["--", "+-", "-+", "++"]
    r4 = res["tests"][3]
    one = ride_case(RideCase(90.0, "monolithic", None, 5, 1, 5.0, parameters=r4["levels"]))["metrics"]
    assert r4["responses"]["90"]["std_acc_lateral"] == pytest.approx(one["std_acc_lateral"], rel=1e-12)
    eff = res["main_effects"]["90"]["std_acc_lateral"]
    ys = [t["responses"]["90"]["std_acc_lateral"] for t in res["tests"]]
    assert eff["K_sy"]["effect"] == pytest.approx((ys[1] + ys[3] - ys[0] - ys[2]) / 2)
    for f in ("table3.md", "claims.md", "doe.json"):
        assert (tmp_path / f).stat().st_size > 100
    assert (tmp_path / "doe_effects.png").read_bytes()[:4] == b"\x89PNG"
    assert len(res["claims"]) == 2 and not res["failures"]
    # the seed's signs per factor: the effects above, with the tests unstable at that speed
    signs = {r["factor"]: r for r in res["signs"]}
    assert set(signs) == {"K_sy", "K_cpy"} and signs["K_sy"]["acc_effect"] == eff["K_sy"]["effect"]
    assert signs["K_sy"]["acc_as_seed"] == (eff["K_sy"]["effect"] > 0)
    stroke = res["main_effects"]["90"]["std_stroke_lateral"]["K_cpy"]["effect"]
    assert signs["K_cpy"]["stroke_as_seed"] == (stroke < 0)
    assert signs["K_sy"]["unstable_tests"] == [t["test"] for t in res["tests"]
                                               if not t["metrics"]["90"]["linearly_stable"]]
    assert "linearly unstable tests" in (tmp_path / "claims.md").read_text()


def test_seed_relative_effects_are_the_effects_over_the_mean_response():
    absolute, relative = doe.seed_effects(), doe.seed_effects(relative=True)
    for i, key in enumerate(doe.RESPONSES):
        mean = np.mean([row[1 + i] for row in doe.SEED001_TABLE3])
        for n in doe.SEED001_FACTORS:
            assert relative[key][n] * mean == pytest.approx(absolute[key][n], rel=1e-12)
    assert relative["std_stroke_lateral"]["K_cpy"] == pytest.approx(-0.0051 / 0.00675, rel=0.02)   # Table 3 by hand
