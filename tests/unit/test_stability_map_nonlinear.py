"""Stability maps (second path: one-parameter sweeps), limit-cycle classification, track PSD report."""
import numpy as np
import pytest

from cosim.errors import ConfigurationError, ParameterError
from cosim.studies import nonlinear, sweeps
from cosim.studies.track_psd import track_psd_check


def test_stability_map_columns_equal_one_parameter_sweeps(tmp_path):
    """Each map row is a sweep over x at a fixed y: the two code paths give the same speeds."""
    x, y = ("K_my", 1e4, 5e5, 3), ("C_s", 2e4, 2e5, 2)
    res = sweeps.stability_map("power-bogie", x, y, scheduler="serial")
    assert res["x"]["log"] and res["y"]["log"]
    for j, yv in enumerate(res["y"]["values"]):
        sw = sweeps.sweep("power-bogie", "K_my", res["x"]["values"], overrides={"C_s": yv}, scheduler="serial")
        assert res["critical_speed_kmh"][j] == pytest.approx(sw["critical_speed_kmh"], rel=1e-9)
    # a ten times stronger yaw damper raises the critical speed at every K_my (docs/assumptions.md)
    assert all(hi > lo for hi, lo in zip(res["critical_speed_kmh"][1], res["critical_speed_kmh"][0]))
    from cosim.studies.plots import stability_map
    assert stability_map(res, tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("text, match", [
    ("K_my=1e4:5e5", "NAME=LOW:HIGH:N"), ("K_my=5e5:1e4:3", "LOW < HIGH"), ("K_my=1:2:1", "2 <= N"),
    ("=1:2:3", "NAME=LOW:HIGH:N"),
])
def test_bad_map_axis(text, match):
    with pytest.raises(ConfigurationError, match=match):
        sweeps.parse_axis(text, "--x")


def test_map_values_out_of_range_fail_before_any_case():
    with pytest.raises(ParameterError, match="K_my"):
        sweeps.stability_map("power-bogie", ("K_my", -1.0, 5e5, 3), ("C_s", 2e4, 2e5, 2), scheduler="serial")
    with pytest.raises(ParameterError, match="K_nope"):
        sweeps.stability_map("power-bogie", ("K_nope", 1.0, 5.0, 3), ("C_s", 2e4, 2e5, 2), scheduler="serial")


def _sine(amp_of_t, f=4.0, fs=1000.0, T=6.0):
    t = np.arange(int(T * fs) + 1) / fs
    return t, amp_of_t(t) * np.sin(2 * np.pi * f * t)


def test_classify_limit_cycle_decay_growth():
    t, y = _sine(lambda t: 0.01 + 0 * t)
    c = nonlinear.classify(t, y, 1.0, 2e-4, 0.98)
    assert c["persists"] and c["amplitude"] == pytest.approx(0.01, rel=1e-3)
    assert c["frequency_hz"] == pytest.approx(4.0, rel=0.02)
    t, y = _sine(lambda t: 0.01 * np.exp(-0.1 * t))          # 10 % per second: dies out
    c = nonlinear.classify(t, y, 1.0, 2e-4, 0.98)
    assert not c["persists"] and nonlinear._inconclusive(c, 2e-4)
    t, y = _sine(lambda t: 0.001 * np.exp(0.3 * t))          # growing: persists
    assert nonlinear.classify(t, y, 1.0, 2e-4, 0.98)["persists"]
    t, y = _sine(lambda t: 1e-3 * np.exp(-3 * t))             # gone: decided at once
    c = nonlinear.classify(t, y, 1.0, 2e-4, 0.98)
    assert not c["persists"] and not nonlinear._inconclusive(c, 2e-4)


def test_bracket_from_runs():
    runs = [{"speed_kmh": v, "start": "large", "persists": p}
            for v, p in ((150, False), (200, False), (250, True), (300, True))]
    assert nonlinear._bracket(runs) == (200, 250)
    assert nonlinear._bracket([{**r, "persists": False} for r in runs]) is None
    # metro-like: persists over a middle range only (restabilises at higher speed)
    mid = [{"speed_kmh": v, "start": "large", "persists": p}
           for v, p in ((10, False), (25, True), (54, True), (76, False), (98, True))]
    assert nonlinear.persisting_ranges(mid) == [[25, 54], [98, 98]]
    assert nonlinear._bracket(mid) == (10, 25)


@pytest.mark.parametrize("kwargs, match", [
    ({"contact": "kalkerx"}, "--contact"), ({"v_lo": 300.0, "v_hi": 200.0}, "--vmax"),
    ({"n_grid": 1}, "--grid"), ({"offset": 0.2}, "--offset"), ({"stop": 2.0, "window_s": 1.0}, "--stop"),
    ({"small_offset": 0.02, "offset": 0.01}, "--small-offset"),
])
def test_nonlinear_bad_input_before_any_run(kwargs, match, tmp_path):
    ssp = tmp_path / "X.ssp"
    ssp.write_text("not used")
    with pytest.raises(ConfigurationError, match=match):
        nonlinear.nonlinear_critical_speed(ssp, **{"contact": "flange", **kwargs}, scheduler="serial")


def test_track_psd_report(tmp_path):
    res = track_psd_check(6, seed=3, out=tmp_path)
    assert res["passed"] and len(res["directions"]) == 2
    for r in res["directions"]:
        assert len(r["bands"]) == 8 and r["worst_octave_error"] < 0.2
    assert (tmp_path / "track_psd.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ParameterError, match="track_class"):
        track_psd_check(9)
