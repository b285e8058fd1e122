"""Ride-comfort metrics of car body accelerations: EN 12299 weightings, Sperling's Wz, statistics.

Plain numpy/scipy. Every acceleration is in m/s^2, every displacement in m, every frequency in Hz
(``s`` of a transfer function in rad/s). Conventions, constants and their sources are in
``docs/ride_comfort.md``; the short version:

* weightings (EN 12299 / ISO 2631-1 / ISO 2631-4 / ISO 8041 form): band limit (2nd order
  Butterworth high pass f1 and low pass f2, Q = 1/sqrt(2)) x acceleration-velocity transition
  (f3, f4, Q4) x, for Wb and Wk, an upward step (f5, Q5, f6, Q6, gain K);
* time-domain weighting: bilinear transform of each 2nd-order section prewarped at its own
  corner, run at >= 2 kHz (the signal is interpolated up first), so the digital magnitude stays
  within 0.4 % of the analog one up to 80 Hz at any input rate;
* Sperling: Wz = (2 * integral (100 B(f))^2 G(f) df)^0.15 over 0.5-30 Hz, G the one-sided Welch
  PSD in (m/s^2)^2/Hz; the factor 2 makes it equal the classic amplitude formula
  Wz = 0.896 (a^3 F(f) / f)^0.1 (a in cm/s^2) for a sinusoid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from cosim.errors import AnalysisError

_TWO_PI = 2.0 * math.pi
_Q_BUTTER = 1.0 / math.sqrt(2.0)
#: the digital weighting filters run at least this fast (Hz): bilinear warping stays < 0.4 % at 80 Hz
_FS_FILTER_MIN = 2000.0


@dataclass(frozen=True)
class WeightingParameters:
    """Constants of one frequency weighting (frequencies in Hz).

    ``k_low`` is the gain of the upward step below f5, the EN 12299 way of writing K
    (ISO 8041 writes the high-frequency gain ``k_low * (f6 / f5)**2`` instead, 1.024 for Wb).
    """

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None
    k_low: float = 1.0
    source: str = ""


#: the weightings available; 'Wb' is EN 12299's, 'Wb_iso' the ISO 2631-4 / ISO 8041 variant
WEIGHTINGS = {
    "Wb": WeightingParameters(0.4, 100.0, 16.0, 16.0, 0.63, 2.5, 0.8, 4.0, 0.8, 0.4,
                              "EN 12299:2009 Annex A (vertical, railway comfort)"),
    "Wb_iso": WeightingParameters(0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.9, 4.0, 0.95, 0.4,
                                  "ISO 2631-4:2001 Table A.1 / ISO 8041 (vertical, railway)"),
    "Wc": WeightingParameters(0.4, 100.0, 8.0, 8.0, 0.63, source="ISO 2631-1:1997 (seat back, x)"),
    "Wd": WeightingParameters(0.4, 100.0, 2.0, 2.0, 0.63, source="ISO 2631-1:1997 / EN 12299 (horizontal)"),
    "Wk": WeightingParameters(0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, (2.37 / 3.35) ** 2,
                              "ISO 2631-1:1997 (vertical, seated)"),
}
SPERLING_DIRECTIONS = ("vertical", "lateral")
#: EN 12299 mean-comfort scale N_MV (upper bounds and words)
COMFORT_SCALE = ((1.0, "very comfortable"), (2.0, "comfortable"), (4.0, "medium"),
                 (5.0, "uncomfortable"), (math.inf, "very uncomfortable"))


# ---------------------------------------------------------------------------------------------
# input checks: every failure names the argument, the value and what is allowed
# ---------------------------------------------------------------------------------------------
def _fail(arg: str, value, allowed: str):
    raise AnalysisError(f"{arg} = {value!r} is invalid; allowed: {allowed}")


def _check_fs(fs) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        _fail("fs", fs, "a sampling rate in Hz, finite and > 0")
    if not (math.isfinite(fs) and fs > 0.0):
        _fail("fs", fs, "a sampling rate in Hz, finite and > 0")
    return fs


def _check_choice(arg: str, value, allowed) -> str:
    if value not in allowed:
        _fail(arg, value, ", ".join(repr(a) for a in allowed))
    return value


def _check_signal(x, arg: str, fs: float, min_s: float = 0.0, why: str = "") -> np.ndarray:
    """A finite 1-D float array of at least ``min_s`` seconds (and 2 samples)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        _fail(arg, f"array of shape {x.shape}", "a 1-D time history")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise AnalysisError(f"{arg} contains {bad.size} NaN/inf value(s), the first at index {bad[0]}; "
                            "allowed: finite values only")
    need = max(2, int(math.ceil(min_s * fs - 1e-9)))
    if x.size < need:
        raise AnalysisError(f"{arg} has {x.size} samples ({x.size / fs:.4g} s at fs = {fs:g} Hz), too short"
                            f"{' for ' + why if why else ''}; allowed: at least {need} samples ({min_s:g} s)")
    return x


def _check_discard(discard_s, duration: float) -> float:
    try:
        d = float(discard_s)
    except (TypeError, ValueError):
        d = math.nan
    if not (math.isfinite(d) and 0.0 <= d < duration):
        _fail("discard_s", discard_s, f"0 <= discard_s < signal duration {duration:.4g} s")
    return d


# ---------------------------------------------------------------------------------------------
# weightings
# ---------------------------------------------------------------------------------------------
def _sections(name: str):
    """Analog 2nd-order sections ``(b, a, w_corner)`` in s (rad/s), descending powers."""
    p = WEIGHTINGS[_check_choice("name", name, tuple(WEIGHTINGS))]
    w1, w2, w3, w4 = (_TWO_PI * f for f in (p.f1, p.f2, p.f3, p.f4))
    secs = [
        ([1.0, 0.0, 0.0], [1.0, w1 / _Q_BUTTER, w1 * w1], w1),           # high pass (band limit)
        ([0.0, 0.0, w2 * w2], [1.0, w2 / _Q_BUTTER, w2 * w2], w2),       # low pass (band limit)
        ([0.0, 1.0 / w3, 1.0], [1.0 / w4**2, 1.0 / (p.q4 * w4), 1.0], w4),  # a-v transition
    ]
    if p.f5 is not None:                                                 # upward step
        w5, w6 = _TWO_PI * p.f5, _TWO_PI * p.f6
        secs.append(([p.k_low / w5**2, p.k_low / (p.q5 * w5), p.k_low],
                     [1.0 / w6**2, 1.0 / (p.q6 * w6), 1.0], w6))
    return secs


def en12299_weighting(name: str):
    """Analog transfer function of a comfort frequency weighting.

    Parameters
    ----------
    name : {'Wb', 'Wb_iso', 'Wc', 'Wd', 'Wk'}
        'Wb' (EN 12299, vertical) and 'Wd' (horizontal) are the railway comfort weightings;
        'Wb_iso' is ISO 2631-4's Wb (other Q values), 'Wc' and 'Wk' are ISO 2631-1's.

    Returns
    -------
    num, den : ndarray
        Polynomial coefficients in s (rad/s), descending powers, for ``scipy.signal.freqs``.
    """
    num, den = np.array([1.0]), np.array([1.0])
    for b, a, _ in _sections(name):
        num, den = np.polymul(num, b), np.polymul(den, a)
    num = np.trim_zeros(num, "f")
    return num / den[0], den / den[0]


def weighting_gain(name: str, f_hz):
    """Magnitude |W(j 2 pi f)| of a weighting.

    Parameters
    ----------
    name : str
        See :func:`en12299_weighting`.
    f_hz : float or array_like
        Frequencies, Hz, >= 0.

    Returns
    -------
    float or ndarray
        Dimensionless gain (1 on Wd's 0.5-2 Hz plateau).
    """
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        _fail("f_hz", f_hz if f.size < 6 else f"array of {f.size}", "finite frequencies >= 0 Hz")
    s = 1j * _TWO_PI * f
    h = np.ones_like(s)
    for b, a, _ in _sections(name):       # product of sections: better conditioned than polyval
        h = h * np.polyval(b, s) / np.polyval(a, s)
    g = np.abs(h)
    return float(g) if g.ndim == 0 else g


def _digital_sos(name: str, fs: float) -> np.ndarray:
    """Second-order sections at rate ``fs``: bilinear, each prewarped at its own corner."""
    rows = []
    for b, a, w0 in _sections(name):
        fs_warp = w0 / (2.0 * math.tan(w0 / (2.0 * fs)))   # maps w0 exactly onto the unit circle
        bz, az = signal.bilinear(b, a, fs=fs_warp)
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    return np.array(rows)


def weighted_signal(acc, fs, name: str) -> np.ndarray:
    """Frequency-weighted acceleration time history (causal filter, like an instrument).

    The mean is removed first (every weighting has zero DC gain; this avoids the start-up
    transient of the 0.4 Hz high pass). Below 2 kHz the signal is interpolated up by an
    integer factor (``scipy.signal.resample_poly``), filtered, and taken back at ``fs``: the
    bilinear transform then stays within 0.4 % of the analog magnitude up to 80 Hz. Content
    above 0.8 fs/2 is attenuated by the interpolation filter.

    Parameters
    ----------
    acc : array_like
        Acceleration, m/s^2, sampled at ``fs``; at least 1/f1 = 2.5 s long.
    fs : float
        Sampling rate, Hz.
    name : str
        Weighting, see :func:`en12299_weighting`.

    Returns
    -------
    ndarray
        Weighted acceleration, m/s^2, same length and rate as ``acc``.
    """
    fs = _check_fs(fs)
    _check_choice("name", name, tuple(WEIGHTINGS))
    x = _check_signal(acc, "acc", fs, 1.0 / WEIGHTINGS[name].f1, f"the {name} band limit (one 0.4 Hz period)")
    x = x - x.mean()
    up = max(1, int(math.ceil(_FS_FILTER_MIN / fs)))
    if up > 1:
        x = signal.resample_poly(x, up, 1)
    y = signal.sosfilt(_digital_sos(name, fs * up), x)
    return y[::up]    # band-limited below the input Nyquist, so picking samples does not alias


def weighted_rms(acc, fs, name: str, discard_s: float = 0.0) -> float:
    """Frequency-weighted RMS acceleration (EN 12299 / ISO 2631-1 a_w).

    Parameters
    ----------
    acc : array_like
        Acceleration, m/s^2, sampled at ``fs`` (>= 2.5 s).
    fs : float
        Sampling rate, Hz.
    name : str
        Weighting: 'Wd' for lateral / longitudinal, 'Wb' for vertical (EN 12299).
    discard_s : float
        Seconds of the weighted signal left out at the start (filter settling), s.

    Returns
    -------
    float
        RMS of the weighted signal, m/s^2.
    """
    y = weighted_signal(acc, fs, name)
    d = _check_discard(discard_s, y.size / float(fs))
    y = y[int(round(d * float(fs))):]
    return float(np.sqrt(np.mean(y * y)))


def _window_rms(y: np.ndarray, fs: float, window_s: float) -> np.ndarray:
    n = int(round(window_s * fs))
    m = y.size // n
    return np.sqrt(np.mean(y[: m * n].reshape(m, n) ** 2, axis=1))


def comfort_class(n_mv: float) -> str:
    """EN 12299 words for a mean comfort index N_MV (dimensionless)."""
    return next(word for bound, word in COMFORT_SCALE if n_mv < bound)


def en12299_comfort(acc_y, acc_z, fs, acc_x=None, window_s: float = 5.0, discard_s: float = 0.0) -> dict:
    """EN 12299 weighted RMS values and the simplified mean comfort index N_MV.

    Lateral (and longitudinal) accelerations are weighted with Wd, vertical with Wb; each
    weighted signal is cut into consecutive ``window_s`` blocks, the RMS of each block taken,
    and the 95th percentile (numpy's linear interpolation) of the block values used in
    ``N_MV = 6 sqrt(a_XP95^2 + a_YP95^2 + a_ZP95^2)``. The standard evaluates 5-minute
    records (60 blocks); shorter records give a less settled percentile (``n_windows``).

    Parameters
    ----------
    acc_y, acc_z : array_like
        Lateral and vertical floor accelerations, m/s^2, sampled at ``fs``, equal lengths.
    fs : float
        Sampling rate, Hz.
    acc_x : array_like, optional
        Longitudinal acceleration, m/s^2; left out of N_MV (term 0) when not given.
    window_s : float
        Block length, s (EN 12299: 5 s).
    discard_s : float
        Seconds left out at the start of every weighted signal, s.

    Returns
    -------
    dict
        ``a_wx_rms``, ``a_wy_rms``, ``a_wz_rms`` (whole record, m/s^2; x is None without
        ``acc_x``), ``a_xp95``, ``a_yp95``, ``a_zp95`` (m/s^2), ``n_mv`` (dimensionless),
        ``comfort`` (EN 12299 words), ``n_windows``.
    """
    fs = _check_fs(fs)
    w = float(window_s)
    if not (math.isfinite(w) and w > 0):
        _fail("window_s", window_s, "a block length in s, > 0 (EN 12299: 5)")
    chans = {"y": (acc_y, "Wd"), "z": (acc_z, "Wb")}
    if acc_x is not None:
        chans["x"] = (acc_x, "Wd")
    n = None
    out = {"a_wx_rms": None, "a_xp95": 0.0}
    for axis, (acc, wname) in chans.items():       # y first: its length is the reference
        x = _check_signal(acc, f"acc_{axis}", fs, max(w, 2.5), f"one {w:g} s comfort block")
        n = x.size if n is None else n
        if x.size != n:
            _fail(f"acc_{axis}", f"{x.size} samples", f"the length of acc_y ({n} samples)")
        y = weighted_signal(x, fs, wname)
        d = _check_discard(discard_s, y.size / fs)
        y = y[int(round(d * fs)):]
        blocks = _window_rms(y, fs, w)
        if blocks.size == 0:
            _fail("discard_s", discard_s, f"a value leaving at least one {w:g} s block")
        out[f"a_w{axis}_rms"] = float(np.sqrt(np.mean(y * y)))
        out[f"a_{axis}p95"] = float(np.percentile(blocks, 95))
        out["n_windows"] = int(blocks.size)
    out["n_mv"] = 6.0 * math.sqrt(out["a_xp95"] ** 2 + out["a_yp95"] ** 2 + out["a_zp95"] ** 2)
    out["comfort"] = comfort_class(out["n_mv"])
    return out


# ---------------------------------------------------------------------------------------------
# spectra and Sperling
# ---------------------------------------------------------------------------------------------
def acceleration_psd(acc, fs, nperseg=None):
    """One-sided Welch power spectral density of an acceleration.

    Hann window, 50 % overlap, mean removed per segment, ``scaling='density'``: the sum of
    ``G * df`` is the mean square of the signal.

    Parameters
    ----------
    acc : array_like
        Acceleration, m/s^2, sampled at ``fs``.
    fs : float
        Sampling rate, Hz.
    nperseg : int, optional
        Segment length, samples, 8..len(acc). Default: 10 s of samples (0.1 Hz resolution)
        or the whole record if shorter.

    Returns
    -------
    f : ndarray
        Frequencies, Hz, from 0 to fs/2.
    G : ndarray
        PSD, (m/s^2)^2/Hz.
    """
    fs = _check_fs(fs)
    x = _check_signal(acc, "acc", fs, 8.0 / fs, "a Welch PSD (8 samples)")
    if nperseg is None:
        nperseg = min(x.size, int(round(10.0 * fs)))
    elif not (isinstance(nperseg, (int, np.integer)) and 8 <= nperseg <= x.size):
        _fail("nperseg", nperseg, f"an integer from 8 to len(acc) = {x.size}")
    return signal.welch(x, fs=fs, window="hann", nperseg=int(nperseg), detrend="constant",
                        return_onesided=True, scaling="density")


def sperling_weighting(f_hz, direction: str):
    """Sperling's frequency weighting B(f) (dimensionless).

    ``B = 0.588 sqrt((1.911 f^2 + (0.25 f^2)^2) / ((1 - 0.277 f^2)^2 + (1.563 f - 0.0368 f^3)^2))``
    for vertical, 1.25 times that for lateral (f in Hz).

    Parameters
    ----------
    f_hz : float or array_like
        Frequency, Hz.
    direction : {'vertical', 'lateral'}
    """
    _check_choice("direction", direction, SPERLING_DIRECTIONS)
    f = np.asarray(f_hz, dtype=float)
    b = 0.588 * np.sqrt((1.911 * f**2 + (0.25 * f**2) ** 2)
                        / ((1.0 - 0.277 * f**2) ** 2 + (1.563 * f - 0.0368 * f**3) ** 2))
    return b * (1.25 if direction == "lateral" else 1.0)


def sperling_index(acc, fs, direction: str, band=(0.5, 30.0), nperseg=None) -> float:
    """Sperling ride index Wz from the acceleration spectrum.

    ``Wz = (2 * sum over band of (100 B(f))^2 G(f) df)^0.15``, G the one-sided Welch PSD
    (m/s^2)^2/Hz, 100 converting to cm/s^2. For a sinusoid of amplitude a (cm/s^2) the sum
    is a^2/2 B^2, so the factor 2 turns it into the amplitude a^2 B^2 of Sperling's classic
    formula ``Wz = 0.896 (a^3 F(f) / f)^0.1 = (a B)^0.3``.

    Parameters
    ----------
    acc : array_like
        Car body acceleration, m/s^2, at least 4 s (PSD resolution <= 0.25 Hz).
    fs : float
        Sampling rate, Hz; fs/2 must reach the top of ``band``.
    direction : {'vertical', 'lateral'}
    band : (float, float)
        Frequency range integrated, Hz (Sperling: 0.5-30).
    nperseg : int, optional
        Welch segment length, see :func:`acceleration_psd`; at least 4 s of samples.

    Returns
    -------
    float
        Wz, dimensionless (about 1 just noticeable ... 4 very uncomfortable).
    """
    fs = _check_fs(fs)
    _check_choice("direction", direction, SPERLING_DIRECTIONS)
    lo, hi = _check_band(band, fs)
    x = _check_signal(acc, "acc", fs, 4.0, "a Sperling PSD (0.25 Hz resolution)")
    if nperseg is not None and isinstance(nperseg, (int, np.integer)) and nperseg < 4.0 * fs:
        _fail("nperseg", nperseg, f"at least 4 s of samples ({int(math.ceil(4 * fs))}) and at most len(acc)")
    f, G = acceleration_psd(x, fs, nperseg)
    keep = (f >= lo) & (f <= hi)
    df = f[1] - f[0]
    integral = 2.0 * np.sum((100.0 * sperling_weighting(f[keep], direction)) ** 2 * G[keep]) * df
    return float(integral ** 0.15)


def _check_band(band, fs: float):
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        _fail("band", band, "(f_low, f_high) in Hz")
    if not (0.0 < lo < hi <= fs / 2.0):
        _fail("band", band, f"0 < f_low < f_high <= fs/2 = {fs / 2:g} Hz")
    return lo, hi


# ---------------------------------------------------------------------------------------------
# statistics (seed 001 DOE outputs)
# ---------------------------------------------------------------------------------------------
def ride_statistics(acc, disp, fs, discard_s: float = 0.0) -> dict:
    """Standard deviations and peaks of a lateral acceleration and displacement.

    Seed 001's DOE outputs are ``std(y_c_ddot)`` (comfort) and ``std(y_c)`` (stroke) of the car
    body. ``std`` uses ``ddof=1`` like MATLAB's (the seed's tool); for long records the
    difference from ddof=0 is negligible.

    Parameters
    ----------
    acc : array_like
        Lateral acceleration, m/s^2.
    disp : array_like
        Lateral displacement, m, same length as ``acc``.
    fs : float
        Sampling rate, Hz.
    discard_s : float
        Seconds left out at the start (transient from rest), s.

    Returns
    -------
    dict
        ``std_acc`` (m/s^2), ``std_disp`` (m), ``max_abs_acc`` (m/s^2), ``max_abs_disp`` (m),
        ``rms_acc`` (m/s^2), ``duration_s`` (s, after the discard), ``n_samples``.
    """
    fs = _check_fs(fs)
    a = _check_signal(acc, "acc", fs)
    y = _check_signal(disp, "disp", fs)
    if y.size != a.size:
        _fail("disp", f"{y.size} samples", f"the length of acc ({a.size} samples)")
    d = _check_discard(discard_s, a.size / fs)
    i0 = int(round(d * fs))
    a, y = a[i0:], y[i0:]
    if a.size < 2:
        _fail("discard_s", discard_s, "a value leaving at least 2 samples")
    return {"std_acc": float(np.std(a, ddof=1)), "std_disp": float(np.std(y, ddof=1)),
            "max_abs_acc": float(np.max(np.abs(a))), "max_abs_disp": float(np.max(np.abs(y))),
            "rms_acc": float(np.sqrt(np.mean(a * a))), "duration_s": a.size / fs, "n_samples": int(a.size)}


# ---------------------------------------------------------------------------------------------
# plots
# ---------------------------------------------------------------------------------------------
#: seed 001 Fig. 7 rows: lateral displacement and yaw of a wheelset, a bogie and the car body
FIG7_SIGNALS = ("wheelset1.y", "bogie1.y", "carbody.y", "wheelset1.psi", "bogie1.psi", "carbody.psi")


def _display(column: str):
    """Scale and unit a column is drawn in (mm, mrad, m/s^2 ...)."""
    q = column.rsplit(".", 1)[-1]
    if q.endswith("_ddot"):
        return 1.0, "m/s^2" if q[0] in "xyz" else "rad/s^2"
    if q.endswith("_dot"):
        return 1.0, "m/s" if q[0] in "xyz" else "rad/s"
    return (1e3, "mm") if q in ("x", "y", "z") else (1e3, "mrad")


def plot_time_histories(tables_by_speed, path, signals=FIG7_SIGNALS) -> Path:
    """Seed 001 Fig. 7-like grid: one column per speed, one row per signal.

    Rows whose column is in none of the tables are dropped (e.g. a vehicle without
    ``bogie1``); a panel whose table lacks the column says so.

    Parameters
    ----------
    tables_by_speed : mapping of float to cosim.results.Table
        Speed (km/h) to a response table with a ``time`` column (s).
    path : str or Path
        PNG file to write.
    signals : sequence of str
        Column names, e.g. ``carbody.y`` (m, drawn in mm) or ``carbody.psi`` (rad, in mrad).

    Returns
    -------
    Path
        The PNG written.
    """
    if not tables_by_speed:
        _fail("tables_by_speed", tables_by_speed, "a non-empty mapping speed (km/h) -> Table")
    speeds = sorted(tables_by_speed)
    rows = [s for s in signals if any(s in tables_by_speed[v] for v in speeds)]
    if not rows:
        _fail("signals", list(signals), "column names present in the tables, e.g. 'carbody.y'")
    from cosim.studies.plots import _save, plt   # Agg backend, files only
    fig, axes = plt.subplots(len(rows), len(speeds), figsize=(3.6 * len(speeds), 1.7 * len(rows)),
                             sharex="col", squeeze=False)
    for j, v in enumerate(speeds):
        table = tables_by_speed[v]
        for i, col in enumerate(rows):
            ax = axes[i, j]
            if col in table:
                scale, unit = _display(col)
                ax.plot(table["time"], scale * table[col], lw=0.7)
                ax.set_ylabel(f"{col} ({unit})", fontsize=7)
            else:
                ax.text(0.5, 0.5, f"no {col}", ha="center", va="center", transform=ax.transAxes)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
        axes[0, j].set_title(f"{v:g} km/h", fontsize=9)
        axes[-1, j].set_xlabel("time (s)", fontsize=8)
    return _save(fig, path)


def plot_psds(psds_by_speed, path, weighting: str = "Wd",
              quantity: str = "car body lateral acceleration", title: str | None = None) -> Path:
    """Acceleration PSDs per speed (log-log), with a weighting's gain on a second axis.

    Parameters
    ----------
    psds_by_speed : mapping of float to (ndarray, ndarray)
        Speed (km/h) to ``(f, G)``: frequency (Hz) and one-sided PSD ((m/s^2)^2/Hz), as
        returned by :func:`acceleration_psd`.
    path : str or Path
        PNG file to write.
    weighting : str
        Weighting drawn (dashed) on the right axis, see :func:`en12299_weighting`.
    quantity : str
        What the PSDs are of (axis label).
    title : str, optional
        Figure title (e.g. the speeds and the track class).

    Returns
    -------
    Path
        The PNG written.
    """
    if not psds_by_speed:
        _fail("psds_by_speed", psds_by_speed, "a non-empty mapping speed (km/h) -> (f, G)")
    _check_choice("weighting", weighting, tuple(WEIGHTINGS))
    from cosim.studies.plots import _save, plt   # Agg backend, files only
    fig, ax = plt.subplots(figsize=(7, 4.5))
    f_all, peak = [], 0.0
    for v in sorted(psds_by_speed):
        f, G = (np.asarray(a, dtype=float) for a in psds_by_speed[v])
        pos = (f > 0) & (G > 0)                 # log axes: drop DC and exact zeros
        ax.loglog(f[pos], G[pos], lw=0.9, label=f"{v:g} km/h")
        f_all.append(f[pos])
        peak = max(peak, float(G[pos].max(initial=0.0)))
    if peak > 0:                                # nine decades: numerical floor off the plot
        ax.set_ylim(peak * 1e-9, peak * 10)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"PSD of {quantity} ((m/s^2)^2/Hz)", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left")
    if title:
        ax.set_title(title, fontsize=9)
    fg = np.concatenate(f_all)
    if fg.size:
        fw = np.geomspace(max(fg.min(), 0.05), fg.max(), 300)
        ax2 = ax.twinx()
        ax2.loglog(fw, weighting_gain(weighting, fw), "k--", lw=1.0)
        ax2.set_ylabel(f"|{weighting}(f)| (dashed)", fontsize=8)
    return _save(fig, path)
