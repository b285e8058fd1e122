"""Two-level full-factorial design of experiments (seed 001 section 3, Table 3, Fig. 6).

Every combination of low (-) and high (+) levels of the factors is a test; each test is a
ride response (:mod:`cosim.studies.ride`) at every requested speed, run as independent cases
through :mod:`cosim.studies.engine`. Tests are numbered in seed 001 Table 3's order: all low,
then one factor high (in factor order), then two, ... (Table 3: ---, +--, -+-, --+, ++-,
+-+, -++, +++).

Main effect of a factor on a response = mean over the tests with the factor high minus
mean over the tests with it low (two-level factorial analysis, e.g. Montgomery, *Design and
Analysis of Experiments*, ch. 6); it is also given relative to the mean response.

Default levels: seed 001 does not print its low/high values (Table 3 shows only signs), so
the default is a local design, 10 % below and above the parameter set's value. Wider designs
leave the region where the vehicle is linearly stable: at Table 4's values the car body yaw
mode has 1.7 % damping at 50 km/h (low-speed car body hunting near the wheelsets' kinematic
frequency), and a symmetric design of +-15 % already has an unstable test (-++), whose response
grows and whose standard deviation is no ride statistic (docs/results.md 1.5, docs/studies.md).
``levels`` overrides them per factor; the first round's x0.5 / x2 stays reachable that way.
"""
from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np

from cosim import params as _params
from cosim.errors import ConfigurationError, ParameterError
from cosim.studies.ride import RideCase, ride_case, validate as validate_case

SEED001_FACTORS = ("C_sy", "K_sy", "K_cpy")
#: default low and high levels as multiples of the parameter set's value
DEFAULT_LOW, DEFAULT_HIGH = 0.9, 1.1
#: the DOE's two responses (seed 001 Table 3): metric key -> label
RESPONSES = {"std_acc_lateral": "std(y_c_ddot) [m/s^2]", "std_stroke_lateral": "std(y_c) [m]"}
#: seed 001 Table 3, verbatim: signs of (C_sy, K_sy, K_cpy), std(y_c_ddot) m/s^2, std(y_c) m
SEED001_TABLE3 = [
    ("---", 0.074482, 0.010856), ("+--", 0.288860, 0.012735), ("-+-", 0.383800, 0.007668),
    ("--+", 0.136450, 0.006544), ("++-", 0.312300, 0.005885), ("+-+", 0.296290, 0.003636),
    ("-++", 0.484500, 0.004430), ("+++", 0.338670, 0.002235),
]
MAX_FACTORS = 8


def design(n: int) -> list[tuple[int, ...]]:
    """Sign vectors (+1/-1) of the 2^n tests in Table 3's order."""
    rows = []
    for r in range(n + 1):
        for high in itertools.combinations(range(n), r):
            rows.append(tuple(1 if i in high else -1 for i in range(n)))
    return rows


def parse_levels(text: str | None) -> dict[str, tuple[str, str]]:
    """``"C_sy=2.5e4:1e5,K_sy=2e5:8e5"`` -> ``{"C_sy": ("2.5e4", "1e5"), ...}`` (strings)."""
    out = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        if not (sep and sep2 and lo and hi):
            raise ConfigurationError(f"--levels {item.strip()!r} is invalid; allowed: NAME=LOW:HIGH, e.g. C_sy=2.5e4:1e5")
        out[name.strip()] = (lo.strip(), hi.strip())
    return out


def resolve_levels(vehicle: str, factors, levels: dict | None = None) -> dict[str, tuple[float, float]]:
    """Validated (low, high) per factor, in SI units; errors name the factor and range."""
    pset = _params.load(vehicle)
    factors = list(factors)
    if not 1 <= len(factors) <= MAX_FACTORS:
        raise ConfigurationError(f"--factors has {len(factors)} names; allowed: 1..{MAX_FACTORS}")
    if len(set(factors)) != len(factors):
        raise ConfigurationError(f"--factors {','.join(factors)} repeats a name; allowed: distinct parameters")
    levels = dict(levels or {})
    for name in levels:
        if name not in factors:
            raise ConfigurationError(f"--levels names {name!r}, which is not among --factors {','.join(factors)}")
    pset.require(factors, origin="--factors")
    out = {}
    for name in factors:
        # 12 significant digits: 5e4 x 1.1 is 55000, not 55000.00000000001, in tables and JSON
        lo, hi = levels.get(name, tuple(float(f"{pset[name] * f:.12g}") for f in (DEFAULT_LOW, DEFAULT_HIGH)))
        lo_v, hi_v = (float(pset.with_values({name: v}, origin=f"--levels ({name} {which})")[name])
                      for v, which in ((lo, "low"), (hi, "high")))
        if not lo_v < hi_v:
            raise ParameterError("--levels", name, f"{lo}:{hi}", "LOW < HIGH")
        out[name] = (lo_v, hi_v)
    return out


def main_effects(signs, values) -> list[float]:
    """Mean at + minus mean at - for every factor (columns of ``signs``)."""
    s, y = np.asarray(signs, float), np.asarray(values, float)
    return [float(y[s[:, j] > 0].mean() - y[s[:, j] < 0].mean()) for j in range(s.shape[1])]


def seed_effects(relative: bool = False) -> dict:
    """Main effects of C_sy, K_sy, K_cpy computed from seed 001 Table 3's own numbers.

    ``relative``: divided by the mean response over the eight tests (as ``main_effects``'
    ``relative`` entries of :func:`doe_study`), comparable between designs of different levels.
    """
    signs = [[1 if c == "+" else -1 for c in row[0]] for row in SEED001_TABLE3]
    out = {}
    for i, key in enumerate(RESPONSES):
        values = [row[1 + i] for row in SEED001_TABLE3]
        scale = float(np.mean(values)) if relative else 1.0
        out[key] = {n: e / scale for n, e in zip(SEED001_FACTORS, main_effects(signs, values))}
    return out


def doe_study(factors, *, levels=None, speeds=(15.0, 50.0, 90.0), engine: str = "cosim",
              ssp="dist/MetroVehicle.ssp", track_class: int = 5, seed: int = 1, stop: float = 10.0,
              step: float = 1e-3, out=None, scheduler=None, workers=None, progress=None) -> dict:
    """Run the full factorial; return Table 3-form rows, main effects and the claims.

    Parameters
    ----------
    factors : sequence of str
        Parameter names of the metro set (e.g. ``C_sy``, ``K_sy``, ``K_cpy``).
    levels : dict, optional
        ``{name: (low, high)}`` in SI units (strings accepted); default x0.9 / x1.1.
    speeds : sequence of float
        km/h; every test runs at each.
    engine, ssp, track_class, seed, stop, step :
        As :func:`cosim.studies.ride.ride_study` (same track realisation for every test).
    """
    lv = resolve_levels("metro", factors, levels)
    names = list(lv)
    signs = design(len(names))
    base = RideCase(0.0, engine, None if ssp is None else str(ssp), track_class, seed, stop, step)
    cases = [replace(base, speed_kmh=float(v), parameters={n: lv[n][s > 0] for n, s in zip(names, row)})
             for row in signs for v in speeds]
    if not cases:
        raise ConfigurationError("--speeds is empty; allowed: comma-separated speeds in km/h")
    for c in cases:
        validate_case(c)
    from cosim.studies.engine import run_cases
    rep = run_cases(ride_case, cases, labels=[f"test {i // len(speeds) + 1}, {c.label()}" for i, c in enumerate(cases)],
                    scheduler=scheduler, workers=workers, progress=progress)
    result = _analyse(names, lv, signs, list(map(float, speeds)), cases, rep)
    result.update(engine=engine, ssp=str(ssp), track_class=track_class, seed=seed, stop_s=stop, step_s=step,
                  where=rep.where)
    if out is not None:
        result.update(_write(Path(out), result))
    return result


def _analyse(names, lv, signs, speeds, cases, rep) -> dict:
    per = {}      # (test index, speed) -> metrics
    for i, o in enumerate(rep.outcomes):
        if o.ok:
            per[(i // len(speeds), speeds[i % len(speeds)])] = o.value["metrics"]
    tests = []
    for t, row in enumerate(signs):
        tests.append({"test": t + 1, "signs": "".join("+" if s > 0 else "-" for s in row),
                      "levels": {n: lv[n][s > 0] for n, s in zip(names, row)},
                      "responses": {f"{v:g}": {k: per[(t, v)][k] for k in RESPONSES} if (t, v) in per else None
                                    for v in speeds},
                      "metrics": {f"{v:g}": per.get((t, v)) for v in speeds}})
    effects = {}
    for v in speeds:
        rows = [t for t in range(len(signs)) if (t, v) in per]
        if len(rows) < len(signs):
            effects[f"{v:g}"] = None       # an incomplete design has no main effects
            continue
        effects[f"{v:g}"] = {}
        for k in RESPONSES:
            y = [per[(t, v)][k] for t in rows]
            eff = main_effects([signs[t] for t in rows], y)
            effects[f"{v:g}"][k] = {n: {"effect": e, "relative": e / float(np.mean(y))} for n, e in zip(names, eff)}
    result = {"factors": names, "levels": {n: list(lv[n]) for n in names}, "speeds_kmh": speeds,
              "responses": RESPONSES, "tests": tests, "main_effects": effects, "failures": rep.failures}
    result["claims"] = claims(result)
    result["signs"] = signs_by_factor(result)
    result["table3_markdown"] = table3_markdown(result)
    return result


#: the seed's signs: acceleration effect > 0, stroke effect < 0 for every factor
SEED_SIGNS = {"std_acc_lateral": 1, "std_stroke_lateral": -1}


def signs_by_factor(result: dict) -> list[dict]:
    """Seed 001's signs checked per factor and speed, with which tests are linearly unstable.

    One row per (speed, factor): ``acc_effect`` (m/s^2) and ``stroke_effect`` (m), whether
    each has the seed's sign (``acc_as_seed``: > 0, ``stroke_as_seed``: < 0), and per speed
    ``unstable_tests`` (test numbers whose linear model is unstable there).
    """
    rows = []
    for v, eff in result["main_effects"].items():
        if eff is None:
            continue
        unstable = [t["test"] for t in result["tests"] if not (t["metrics"][v] or {}).get("linearly_stable", True)]
        for n in result["factors"]:
            acc, stroke = eff["std_acc_lateral"][n]["effect"], eff["std_stroke_lateral"][n]["effect"]
            rows.append({"speed_kmh": float(v), "factor": n, "acc_effect": acc, "stroke_effect": stroke,
                         "acc_as_seed": acc * SEED_SIGNS["std_acc_lateral"] > 0,
                         "stroke_as_seed": stroke * SEED_SIGNS["std_stroke_lateral"] > 0,
                         "unstable_tests": unstable})
    return rows


def claims(result: dict) -> list[dict]:
    """Seed 001's qualitative DOE statements, checked at each speed on our main effects."""
    seed = seed_effects()
    out = []
    names = result["factors"]
    for v, eff in result["main_effects"].items():
        if eff is None:
            continue
        acc = {n: eff["std_acc_lateral"][n]["effect"] for n in names}
        stroke = {n: eff["std_stroke_lateral"][n]["effect"] for n in names}
        rows = [
            ("stiffer/more damped secondary -> larger car body acceleration (every factor's effect > 0)",
             all(e > 0 for e in acc.values()), "yes (Table 3: all three effects > 0)"),
            ("stiffer/more damped secondary -> smaller lateral stroke (every factor's effect < 0)",
             all(e < 0 for e in stroke.values()), "yes (Table 3: all three effects < 0)"),
        ]
        if {"K_sy", "C_sy", "K_cpy"} <= set(names):
            rows += [
                ("K_sy has the largest effect on comfort (std acceleration)",
                 max(acc, key=lambda n: abs(acc[n])) == "K_sy",
                 f"yes (Table 3: K_sy {seed['std_acc_lateral']['K_sy']:+.3f} m/s^2)"),
                ("K_sy and K_cpy matter more than C_sy for the lateral response (stroke)",
                 min(abs(stroke["K_sy"]), abs(stroke["K_cpy"])) > abs(stroke["C_sy"]),
                 _seed_stroke_claim(seed)),
            ]
        stable = all((t["metrics"][v] or {}).get("linearly_stable", True) for t in result["tests"])
        for text, ours, seed_text in rows:
            out.append({"speed_kmh": float(v), "claim": text, "ours": bool(ours), "seed_table3": seed_text,
                        "all_tests_linearly_stable": stable})
    return out


def _seed_stroke_claim(seed) -> str:
    s = seed["std_stroke_lateral"]
    ok = min(abs(s["K_sy"]), abs(s["K_cpy"])) > abs(s["C_sy"])
    return f"{'yes' if ok else 'no'} (Table 3: C_sy {s['C_sy']:+.4f}, K_sy {s['K_sy']:+.4f}, K_cpy {s['K_cpy']:+.4f} m)"


def table3_markdown(result: dict) -> str:
    """Seed 001 Table 3's form: test, signs, factor values, the two responses per speed."""
    names, speeds = result["factors"], [f"{v:g}" for v in result["speeds_kmh"]]
    head = ["Test"] + names + [f"{lbl} @ {v} km/h" for v in speeds for lbl in RESPONSES.values()]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in result["tests"]:
        cells = [str(t["test"])] + [f"{s} ({t['levels'][n]:.3g})" for s, n in zip(t["signs"], names)]
        for v in speeds:
            r, m = t["responses"][v], t["metrics"][v] or {}
            mark = "" if m.get("linearly_stable", True) else " (unstable)"
            cells += [f"{r[k]:.6f}{mark}" if r else "failed" for k in RESPONSES]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + ("\n\n(unstable): the linear model is unstable at this speed with these levels; "
                                "the response grows during the run." if "(unstable)" in "".join(lines) else "")


def _write(out: Path, result: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    (out / "table3.md").write_text(result["table3_markdown"] + "\n")
    claim_lines = ["| speed km/h | claim (seed 001) | ours | seed Table 3 | every test linearly stable |",
                   "|---|---|---|---|---|"]
    claim_lines += [f"| {c['speed_kmh']:g} | {c['claim']} | {'yes' if c['ours'] else 'no'} | {c['seed_table3']} | "
                    f"{'yes' if c['all_tests_linearly_stable'] else 'no'} |" for c in result["claims"]]
    claim_lines += ["", "| speed km/h | factor | effect on std(y_c_ddot) (seed: > 0) | effect on std(y_c) (seed: < 0) "
                        "| linearly unstable tests |", "|---|---|---|---|---|"]
    claim_lines += [f"| {r['speed_kmh']:g} | {r['factor']} | {r['acc_effect']:+.4g} ({'as seed' if r['acc_as_seed'] else 'not'}) "
                    f"| {r['stroke_effect']:+.3g} ({'as seed' if r['stroke_as_seed'] else 'not'}) | "
                    f"{', '.join(map(str, r['unstable_tests'])) or 'none'} |" for r in result["signs"]]
    (out / "claims.md").write_text("\n".join(claim_lines) + "\n")
    files = {"table3_md": str(out / "table3.md"), "claims_md": str(out / "claims.md")}
    from cosim.studies.plots import doe_effects
    files["effects_png"] = str(doe_effects(result, seed_effects(relative=True), out / "doe_effects.png"))
    from cosim.results import write_json
    write_json(out / "doe.json", {**result, **files})
    return files
