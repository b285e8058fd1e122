"""Mutation check: plant known mistakes in a temporary copy of the repository, report which tests catch each.

Not run by CI. Each mutation replaces one exact piece of source text (it must occur exactly
once) in a copy of the repository, runs only the test files chosen for it (unit and reference
tests, so the whole run stays within a few minutes), and restores the file. A mutation that no
selected test fails is reported as "survived".

    .venv/bin/python bench/mutate.py                  # all mutations, markdown table on stdout
    .venv/bin/python bench/mutate.py --only grav-sign --timeout 300
    .venv/bin/python bench/mutate.py --list
    .venv/bin/python bench/mutate.py --integration    # also the integration tests named per mutation

The copy lives in a temporary folder (removed at the end); the tests import ``cosim`` from the
copy (checked before any mutation), with this interpreter.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".venv", ".git", "dist", "out", "__pycache__", "*.egg-info", ".pytest_cache")


@dataclass(frozen=True)
class Mutation:
    """One planted mistake: ``old`` -> ``new`` in ``path``; ``tests`` are pytest arguments,
    ``integration`` more of them run only with ``--integration`` (they build the FMUs);
    ``alternatives`` are further (old, new) pairs for other versions of the file, the first
    pair found exactly once is applied."""

    name: str
    what: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    integration: tuple[str, ...] = ()
    alternatives: tuple[tuple[str, str], ...] = ()


MUTATIONS = [
    Mutation("grav-sign", "gravitational stiffness W lambda a of the wheelset roll row: sign flipped",
             "cosim/reference/metro.py", "2 * K * a**2 + W * lam * a", "2 * K * a**2 - W * lam * a",
             ("tests/reference/test_metro.py",)),
    Mutation("table2-moved", "power bogie C_s back to Table I's printed 25 300 N s/m (toml)",
             "cosim/params/power_bogie.toml", "C_s   = { value = 2.53e5,", "C_s   = { value = 25300,",
             ("tests/reference/test_seed000.py::test_table_ii_reproduces_the_paper_within_10_percent",
              "tests/unit/test_params.py")),
    Mutation("table3-sign", "DOE main effect computed as mean at - minus mean at + (Table 3 signs flipped)",
             "cosim/studies/doe.py", "y[s[:, j] > 0].mean() - y[s[:, j] < 0].mean()",
             "y[s[:, j] < 0].mean() - y[s[:, j] > 0].mean()",
             ("tests/unit/test_doe.py", "tests/reference/test_seed001.py")),
    Mutation("jacobi-as-gs", "Jacobi runs as Gauss-Seidel (each slave reads the outputs of the same step)",
             "cosim/master/algorithms.py",
             "        system.write_all()\n        for slave in system.slave_list:\n            slave.do_step(t, h)\n"
             "        system.read_all()\n",
             "        for inst in system.names:\n            system.write_inputs(inst)\n"
             "            system.slaves[inst].do_step(t, h)\n            system.read_outputs(inst)\n",
             ("tests/unit/test_master*.py",)),
    Mutation("unit-undeclared", "a connection with an undeclared unit on either end is accepted as any unit",
             "cosim/master/system.py", 'if (us or "1") != (ud or "1") and c.factor == 1.0:',
             "if us and ud and us != ud and c.factor == 1.0:",
             ("tests/unit/test_master*.py",),
             # the master's later unit rules (docs/master.md): an output without a unit is refused
             alternatives=(('    if us is None:\n        raise ConfigurationError(f"{where}: unit mismatch: the start',
                            '    if us is None:\n        return 1.0, 0.0\n    if us is None:\n'
                            '        raise ConfigurationError(f"{where}: unit mismatch: the start'),)),
    Mutation("trailer-gyro-sign", "TrailerBogie (FMU physics): gyroscopic roll moment of the wheelsets, sign flipped",
             "cosim/physics/trailer_bogie.py", "F[w][i_phi] += h * qd[i_psi]", "F[w][i_phi] -= h * qd[i_psi]",
             ("tests/reference/test_metro_subsystems.py",),
             ("tests/integration/test_bogie_bodies.py::test_trailer_bogie_fmu_is_bogie1s_rows_of_the_global_equations",)),
    Mutation("power-moment-sign", "PowerBogie (FMU physics): yaw moment of a lateral element force, sign flipped",
             "cosim/physics/power_bogie.py", "            q[_MZ] += self.rx * f\n",
             "            q[_MZ] -= self.rx * f\n",
             ("tests/reference/test_power_bogie_subsystem.py",),
             ("tests/integration/test_bogie_bodies.py::test_power_bogie_fmu_is_the_global_equations_with_the_car_body_fixed",)),
]


def _copy_repo(dest: Path) -> Path:
    repo = dest / "repo"
    shutil.copytree(ROOT, repo, ignore=IGNORE)
    probe = subprocess.run([sys.executable, "-c", "import cosim; print(cosim.__file__)"], cwd=repo,
                           capture_output=True, text=True, check=True).stdout.strip()
    if not Path(probe).resolve().is_relative_to(repo.resolve()):
        raise SystemExit(f"the tests would import cosim from {probe}, not from the copy {repo}")
    return repo


def _expand(repo: Path, tests) -> list[str]:
    """Test arguments with ``*`` patterns expanded inside the copy (e.g. every master test file)."""
    out = []
    for t in tests:
        out += sorted(str(p.relative_to(repo)) for p in repo.glob(t)) if "*" in t else [t]
    return out


def _run_tests(repo: Path, tests, timeout: float) -> dict:
    cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *_expand(repo, tests)]
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=timeout)
        text, code = out.stdout + out.stderr, out.returncode
    except subprocess.TimeoutExpired as exc:
        text, code = (exc.stdout or b"").decode() if isinstance(exc.stdout, bytes) else (exc.stdout or ""), "timeout"
    failed = sorted(set(re.findall(r"^(?:FAILED|ERROR) (\S+)", text, flags=re.M)))
    summary = (re.findall(r"^=+ (.*(?:passed|failed|error).*) =+$", text, flags=re.M) or [str(code)])[-1]
    return {"failed": failed, "summary": summary, "code": code, "seconds": time.perf_counter() - t0}


def mutate(repo: Path, m: Mutation, timeout: float, integration: bool = False) -> dict:
    """Apply ``m`` in ``repo``, run its tests, restore the file; return the outcome."""
    path = repo / m.path
    original = path.read_text()
    pairs = [(old, new) for old, new in ((m.old, m.new), *m.alternatives) if original.count(old) == 1]
    if not pairs:
        return {"name": m.name, "error": f"{m.path}: no version of the text to mutate occurs exactly once"}
    path.write_text(original.replace(*pairs[0]))
    try:
        res = _run_tests(repo, m.tests + (m.integration if integration else ()), timeout)
    finally:
        path.write_text(original)
    return {"name": m.name, **res}


def table(mutations, results, integration: bool = False) -> str:
    """Markdown table: mutation, tests run, catching tests, time."""
    lines = ["| mutation | what | tests run | caught by | result | s |", "|---|---|---|---|---|---|"]
    for m, r in zip(mutations, results):
        run = " ".join(m.tests + (m.integration if integration else ()))
        if "error" in r:
            lines.append(f"| {m.name} | {m.what} | {run} | - | {r['error']} | - |")
            continue
        caught = "<br>".join(r["failed"]) or "**survived**"
        lines.append(f"| {m.name} | {m.what} | {run} | {caught} | {r['summary']} | {r['seconds']:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", action="append", help="run only this mutation (repeatable)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutation (default 900)")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--integration", action="store_true", help="also run each mutation's integration tests")
    a = ap.parse_args(argv)
    chosen = [m for m in MUTATIONS if not a.only or m.name in a.only]
    if a.list or not chosen:
        print("\n".join(f"{m.name}: {m.what} [{m.path}]" for m in MUTATIONS))
        return 0 if chosen or a.list else 2
    with tempfile.TemporaryDirectory(prefix="mutate-") as tmp:
        repo = _copy_repo(Path(tmp))
        results = []
        for m in chosen:
            results.append(mutate(repo, m, a.timeout, a.integration))
            print(f"{m.name}: {', '.join(results[-1].get('failed', [])) or results[-1].get('error', 'survived')}",
                  file=sys.stderr, flush=True)
    print(table(chosen, results, a.integration))
    return 0 if all(r.get("failed") for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
