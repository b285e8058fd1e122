"""The known limit of the secant scheme (docs/coupling.md): a start from a 12 mm offset at 15 km/h.

Metro on perfect rails, wheelset 1 released from rest 12 mm off centre (flange contact,
45 kN): within the first macro step the wheel's creep forces go from u = 0.6 to full sliding
(u ~ 7 at 0.01 s in a 0.05 ms run) and the wheelset slides 1.7 mm towards the centre. Statistics
over 0.1-0.4 s (``coupling_metrics.statistics``) against a 0.1 ms tangent run (the tangent,
the secant and the chord schemes all converge to it; 0.1 ms is within 0.02 % of 0.05 ms,
measured). What the tests pin:

* the secant scheme at 1 ms is far off on the lateral creepage (measured +26 %): in sliding
  its slope ``r 2 f11/V`` (h r 2 f11/(V m_w) = 0.66 at u = 7) damps the wheelset's sliding
  motion that the true (flat) force does not; the tangent is off too (+6 %);
* the whole error comes from the sliding phase (0-30 ms): a contact told, for its first 30
  outputs, the chord to where the converged run goes over the step in which the bogie uses
  each output, and the tangent afterwards, is within 0.5 % of the fine run on every statistic
  (measured 0.15 %; told 5 outputs: 1.4 %, 2: 4.0 %). The first outputs are where a Jacobi
  contact has no information about the coming motion: the first two both come from the input
  of t = 0, at zero wheelset velocity (measured: a chord towards a linear extrapolation of the
  last two inputs gets 6 %, no better than the tangent).
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from cosim import params
from cosim.physics.contact import Saturated, _stack, contact_params_metro
from cosim.physics.track import RailStream

from chord_oracle import OracleChordContact, chord_jacobian
from coupling_metrics import relative_differences, statistics
from metro_jacobi import JacobiMetro, TangentLawContact, law_contacts

V = 15.0 / 3.6
OFFSET, STOP, T_FROM = 0.012, 0.4, 0.1
H, H_FINE = 1e-3, 1e-4


def _law():
    return Saturated(contact_params_metro(params.load("metro"), V))


def _stats(contacts, h=H):
    out = JacobiMetro(V, h, contacts, track_class=None, seed=1, offset=OFFSET).run(STOP, every=int(round(1e-3 / h)))
    return statistics(V, *out, T_FROM)


@pytest.fixture(scope="module")
def fine():
    """Statistics of the 0.1 ms tangent run (1 ms samples) and its trajectory ``[q, rail]``
    per wheelset at 0.1 ms, (n,), (n, 4, 12)."""
    t, ay, wheelsets, rails = JacobiMetro(V, H_FINE, [TangentLawContact(_law()) for _ in range(4)],
                                          track_class=None, seed=1, offset=OFFSET).run(STOP)
    every = int(round(1e-3 / H_FINE))
    stats = statistics(V, t[::every], ay[::every], wheelsets[::every], rails[::every], T_FROM)
    return stats, t, np.concatenate([wheelsets, rails[..., :4]], axis=-1)


def test_chord_jacobian_is_tangent_secant_and_exact_chord():
    """The diagnosis contact's Jacobian: the tangent and the secant of the law's own
    complex-step ones, and exact at the chord's end for a motion that keeps the wheel loads."""
    law = _law()
    x = _stack(np.array([2e-3, 0, 0, 1e-3, 0.03, 0, 0, 0.02]), np.zeros(4))      # saturated (u > 3)
    _, J_tan, Jr_tan, _ = law.linearisation(x[:8], x[8:])
    _, J_sec, Jr_sec, _ = law.coupling(x[:8], x[8:])
    F0, J, Jr = chord_jacobian(law, x, tangent=True)
    np.testing.assert_allclose(np.hstack([J, Jr]), np.hstack([J_tan, Jr_tan]), rtol=1e-7, atol=1e-6 * np.abs(J_tan).max())
    F0, J, Jr = chord_jacobian(law, x)
    np.testing.assert_allclose(np.hstack([J, Jr]), np.hstack([J_sec, Jr_sec]), rtol=1e-7, atol=1e-6 * np.abs(J_sec).max())
    target = x.copy()
    target[[3, 7]] = [-2e-3, 0.005]                   # yaw only: the wheel loads stay
    F0, J, Jr = chord_jacobian(law, x, target)
    np.testing.assert_allclose(F0 + np.hstack([J, Jr]) @ (target - x), law.evaluate(target[:8], target[8:]),
                               rtol=1e-9, atol=1e-9 * np.abs(F0).max())


def test_secant_and_tangent_at_1ms_miss_the_start_transient(fine):
    ref = fine[0]
    secant = relative_differences(_stats(law_contacts("saturated", V)), ref)
    tangent = relative_differences(_stats([TangentLawContact(_law()) for _ in range(4)]), ref)
    assert secant["std_xi_lat"] > 0.10, secant
    assert tangent["std_xi_lat"] > 0.02, tangent


def test_the_error_is_in_the_sliding_phase(fine):
    """Told the chord over the sliding phase (the tangent afterwards), the 1 ms run matches."""
    ref, t, states = fine
    contacts = [OracleChordContact(_law(), H, t, states[:, k], n_told=30) for k in range(4)]
    diff = relative_differences(_stats(contacts), ref)
    assert max(diff.values()) < 0.005, diff


# ---- the fix: contact feed-through resolved at the communication point, tangent -----------------
HF_LEVEL = 1e-3                  # stated level: RMS fraction of wheelset psi_dot above 100 Hz


def _feedthrough_tangent(h, **kw):
    """Our saturated law exporting its true derivative (``coupling_jacobian = 0``), the contacts
    evaluated on the state each bogie step starts from (``order="feedthrough"``)."""
    contacts = law_contacts("saturated", V, coupling_jacobian=0)
    return JacobiMetro(V, h, contacts, seed=1, order="feedthrough", **kw)


def test_feedthrough_tangent_passes_the_12mm_start(fine):
    """The case the secant scheme misses (+25 % on std lateral creepage under Jacobi): within 2 %
    of the converged run on every statistic, no step-period content (measured: +0.2 %)."""
    out = _feedthrough_tangent(H, track_class=None, offset=OFFSET).run(STOP)
    coarse = statistics(V, *out, T_FROM)
    diff = relative_differences(coarse, fine[0])
    assert max(diff.values()) < 0.02, diff
    assert coarse["hf_psi_dot"] < HF_LEVEL


def test_feedthrough_tangent_does_not_cycle_after_a_kick():
    """The start that sets the Jacobi tangent cycling (track with a step at t = 0, see
    test_saturated_coupling.py): with the contacts refreshed at the communication point the tangent stays within 2 % of
    a 0.1 ms run of the secant scheme (measured 0.25 %) with no high-frequency yaw."""
    def kicked(metro):
        track = copy.copy(metro.stream.track)
        track.fade_in = 0.0
        metro.stream = RailStream(track, 0.0)
        return metro
    stop, t_from = 0.3, 0.1
    fine_run = kicked(JacobiMetro(V, H_FINE, law_contacts("saturated", V), track_class=5, seed=1))
    ref = statistics(V, *fine_run.run(stop, every=int(round(1e-3 / H_FINE))), t_from)
    coarse = statistics(V, *kicked(_feedthrough_tangent(H, track_class=5)).run(stop), t_from)
    diff = relative_differences(coarse, ref)
    assert max(diff.values()) < 0.02, diff
    assert coarse["hf_psi_dot"] < HF_LEVEL
