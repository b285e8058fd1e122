"""Study search ranges that fit the vehicles' critical speeds (issue 9: metro 367.5 km/h)."""
import pytest

from cosim import cli, params
from cosim.reference import build_model
from cosim.reference.stability import critical_speed
from cosim.studies.nonlinear import AUTO_RANGE, auto_range


def test_nonlinear_default_range_is_a_band_around_the_linear_critical_speed():
    assert auto_range(367.48) == (185.0, 405.0)
    assert auto_range(None) == (50.0, 1000.0)
    lo, hi = auto_range(7.0)
    assert lo == 5.0 and hi == 10.0          # clipped to the allowed speeds, rounded to 5 km/h
    assert AUTO_RANGE[0] < 0.86 < 1 < AUTO_RANGE[1]    # holds a subcritical cycle at 0.86 x linear


@pytest.mark.parametrize("vehicle", ["metro", "power-bogie"])
def test_cosim_critical_default_range_brackets_the_linear_critical_speed(vehicle):
    args = cli.build_parser().parse_args(["cosim-critical", "dist/X.ssp"])
    v = critical_speed(build_model(params.load(vehicle)), 5.0, 1000.0).speed_kmh
    assert args.vmin < v < args.vmax
    nl = cli.build_parser().parse_args(["nonlinear-critical", "dist/X.ssp"])
    assert nl.vmin is None and nl.vmax is None           # derived from the linear critical speed
    lo, hi = auto_range(v)
    assert lo < v < hi
