"""Which window the ride statistics cover (after the settle time and the track's fade-in)."""
import pytest

from cosim.errors import ConfigurationError
from cosim.physics.track import FADE_IN_M
from cosim.studies.ride import RideCase, validate


@pytest.mark.parametrize("kmh", [15.0, 50.0, 90.0])
def test_window_starts_after_the_fade_in_and_the_settle_time(kmh):
    case = RideCase(kmh, engine="monolithic", ssp=None)
    start, stop = case.window()
    assert start == pytest.approx(max(case.settle_s, FADE_IN_M / (kmh / 3.6)))
    assert stop == case.stop and start >= 1.0


def test_too_short_a_run_for_the_window_is_an_error_before_work():
    case = RideCase(5.0, engine="monolithic", ssp=None, stop=10.0)    # fade-in ends at 7.2 s
    with pytest.raises(ConfigurationError, match="--stop 10.0 s is too short at 5 km/h"):
        validate(case)
