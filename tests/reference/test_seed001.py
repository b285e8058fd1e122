"""Seed 001 Table 3 (DOE on C_sy, K_sy, K_cpy) as a validation test: signs of the main effects.

Seed 001 Table 3 (its responses, :data:`cosim.studies.doe.SEED001_TABLE3`) says: a stiffer or
more damped secondary raises the car body's lateral acceleration (every main effect on
std(y_c_ddot) > 0) and lowers its lateral stroke (every effect on std(y_c) < 0). The seed does
not print its levels nor its speed; our DOE's are the defaults of ``rail-cosim doe`` (x0.5 / x2,
docs/studies.md "DOE"), class 5 track, seed 1, 10 s, as the study.

Our responses come from the monolithic linear model (exact zero-order-hold stepping; the same
track realisation for all eight tests of one speed), which is the co-simulation's reference
(``rail-cosim doe --engine monolithic``). A claim is only a claim about a stable vehicle: where
a test of the design is linearly unstable its response grows during the run and the sign of an
effect says nothing, so those speeds assert the instability instead (docs/studies.md: "At 50 and
90 km/h some level combinations are linearly unstable ... the claims fail there").

Where our model disagrees with the seed on a stable vehicle, the test asserts the disagreement
(named ``DISAGREE`` below), so that a change either way fails and docs/studies.md must follow.
"""
import numpy as np
import pytest

from cosim import params
from cosim.compare import default_track_values
from cosim.physics.track import track_from_parameters
from cosim.reference import build_model
from cosim.reference.response import simulate
from cosim.reference.stability import least_stable_mode
from cosim.studies import doe, ride

H, STOP = 5e-3, 10.0          # the responses agree to 3 digits with h = 2e-3 (measured)
SIGNS = doe.design(3)


def _levels(factor_low, factor_high):
    p = params.load("metro")
    return {n: (p[n] * factor_low, p[n] * factor_high) for n in doe.SEED001_FACTORS}


def _psets(levels):
    p = params.load("metro")
    return [p.with_values({n: levels[n][s > 0] for n, s in zip(doe.SEED001_FACTORS, row)}) for row in SIGNS]


def _relative_effects(speed_kmh, levels):
    """Main effects of the three factors on (std acc, std stroke), relative to the mean response,
    over the statistics window of ``rail-cosim doe`` (the ride's: from the later of the 1 s settle
    time and the end of the track's fade-in, 2.4 s at 15 km/h, to the stop time)."""
    V, n = speed_kmh / 3.6, int(round(STOP / H))
    p = params.load("metro")
    track = track_from_parameters({**default_track_values(p), "track_class": 5, "seed": 1, "V": V})
    rails = track.rails_at_times(np.arange(n + 1) * H + H / 2)          # as cosim.compare.monolithic_response
    start, stop = ride.RideCase(speed_kmh, engine="monolithic", ssp=None, stop=STOP).window()
    assert stop == STOP
    disp, rate = rails[:, :, [0, 1]].reshape(n + 1, -1), rails[:, :, [2, 3]].reshape(n + 1, -1)
    acc, stroke = [], []
    for pset in _psets(levels):
        m = ride.metrics(simulate(build_model(pset), V, H, n, rail=disp, rail_rate=rate), start)
        acc.append(m["std_acc_lateral"])
        stroke.append(m["std_stroke_lateral"])
    rel = lambda y: dict(zip(doe.SEED001_FACTORS, np.asarray(doe.main_effects(SIGNS, y)) / np.mean(y)))
    return rel(acc), rel(stroke)


def _unstable(speed_kmh, levels):
    return ["".join("+" if s > 0 else "-" for s in row) for row, pset in zip(SIGNS, _psets(levels))
            if least_stable_mode(build_model(pset), speed_kmh / 3.6).eigenvalue.real > 0]


def test_seed_table3_itself_has_the_claimed_signs():
    """The claims are the seed's own numbers: Table 3 gives acceleration effects > 0, stroke < 0."""
    eff = doe.seed_effects()
    assert all(v > 0 for v in eff["std_acc_lateral"].values())
    assert all(v < 0 for v in eff["std_stroke_lateral"].values())


def test_15_kmh_default_levels_signs():
    """15 km/h, default levels: every test linearly stable, and every sign as the seed's.
    Acceleration: C_sy (+6.4 %), K_sy (+41 %) and K_cpy (+18 %) > 0 (+0.00119, +0.00769,
    +0.00344 m/s^2, docs/results.md 1.5). At 15 km/h the excitation (kinematic 0.26 Hz, track
    up to 2.8 Hz) lies below the car body's lateral and yaw modes, where a stronger damper
    transmits more force. Before the track's 10 m fade-in the rails started with a step at
    t = 0: its free car-body transient, which a stronger damper cuts short, lasted into the
    analysed window and cancelled that trend (C_sy +0.9 % from 1 s, -0.05 % from 2.4 s, measured
    with fade_in = 0), so the sign was unresolved. With the fade-in it is +6.2 % from 1 s and
    +6.4 % over the ride's window (from 2.4 s): resolved, weaker than the seed's (+0.039 of
    0.29 m/s^2, 13 %).
    Stroke: all three < 0 as the seed (-1.3, -2.2, -1.3 %)."""
    lv = _levels(doe.DEFAULT_LOW, doe.DEFAULT_HIGH)
    assert _unstable(15.0, lv) == []
    acc, stroke = _relative_effects(15.0, lv)
    assert acc["K_sy"] > 0.10 and acc["K_cpy"] > 0.10
    assert 0.03 < acc["C_sy"] < acc["K_cpy"]                     # as the seed, docs/results.md 1.5
    assert all(stroke[n] < 0 for n in doe.SEED001_FACTORS)


def test_90_kmh_stable_levels_signs():
    """90 km/h: the default levels make tests -+- (marginal) and -++ unstable, so the stable
    design x0.8 / x1.25 is used. Acceleration: all three > 0 as the seed (+1.5, +25, +13 %).
    Stroke: C_sy < 0 as the seed (-3.3 %); K_sy (+4.8 %) and K_cpy (+2.5 %) > 0: DISAGREE with
    the seed (a stiffer secondary carries more of the bogie's lateral motion into the body at
    this speed), docs/studies.md."""
    assert "-++" in _unstable(90.0, _levels(doe.DEFAULT_LOW, doe.DEFAULT_HIGH))
    lv = _levels(0.8, 1.25)
    assert _unstable(90.0, lv) == []
    acc, stroke = _relative_effects(90.0, lv)
    assert all(acc[n] > 0 for n in doe.SEED001_FACTORS)
    assert acc["K_sy"] > 0.10 and acc["K_cpy"] > 0.05
    assert stroke["C_sy"] < -0.02
    assert stroke["K_sy"] > 0.02 and stroke["K_cpy"] > 0.01      # DISAGREE, docs/studies.md


def test_50_kmh_the_design_contains_unstable_vehicles():
    """50 km/h: a soft-damped, stiff secondary is linearly unstable (car-body lateral/yaw), so
    Table 3's signs are not a statement about a stable vehicle there (docs/studies.md); even
    x0.8 / x1.25 keeps two unstable tests. If this changes, the signs must be tested here."""
    assert set(_unstable(50.0, _levels(doe.DEFAULT_LOW, doe.DEFAULT_HIGH))) == {"-+-", "--+", "-++", "+++"}
    assert set(_unstable(50.0, _levels(0.8, 1.25))) == {"-+-", "-++"}
