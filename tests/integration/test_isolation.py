"""Issue 10, section 1: FMUs that any FMI tool can load many times in one process.

Each scenario runs in a fresh process that has not imported ``cosim`` (tests/integration/
isolation_host.py), most of them in a host Python where rail-cosim (and pythonfmu) are not
installed at all.
"""
import json
import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
HOST_SCRIPT = HERE / "isolation_host.py"
#: what the README says a host needs, and the FMI tools the scenarios drive
HOST_PACKAGES = ["fmpy", "numpy", "scipy", "libcosimpy"]


def _closure(names):
    """Installed distributions of ``names`` and of everything they require (no extras)."""
    todo, found = list(names), {}
    while todo:
        name = todo.pop()
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in found:
            continue
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:  # a requirement for another platform
            continue
        found[key] = dist
        for req in dist.requires or []:
            if "extra ==" not in req:
                todo.append(re.match(r"[A-Za-z0-9_.\-]+", req).group(0))
    return list(found.values())


@pytest.fixture(scope="session")
def host_python(tmp_path_factory) -> Path:
    """A Python whose only third-party packages are fmpy, numpy, scipy, libcosimpy and their
    dependencies: no rail-cosim, no pythonfmu.

    A venv without system site-packages (``venv`` default) whose site-packages links exactly
    those distributions of the test environment. It is what ``pip install fmpy numpy scipy
    libcosimpy`` into a fresh venv gives, at about 1 s instead of about 2 min (measured here
    with the local wheel cache), and fits CI.
    """
    root = tmp_path_factory.mktemp("host") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True,
                   timeout=120)
    py = root / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    for dist in _closure(HOST_PACKAGES):
        tops = {Path(str(f)).parts[0] for f in dist.files or []}
        for top in tops - {"..", "__pycache__"}:
            src = Path(dist.locate_file(top))
            if src.exists() and not (site / top).exists():
                (site / top).symlink_to(src)
    return py


def _run(python, dist, *scenarios, env_extra=None):
    """Run scenarios in a fresh process with a private TMPDIR, which must be empty afterwards
    (FMPy, libcosim and our master each remove their extractions)."""
    import tempfile
    with tempfile.TemporaryDirectory(prefix="cosim-host-tmp-") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        env.update(env_extra or {}, TMPDIR=tmp)
        out = subprocess.run([str(python), str(HOST_SCRIPT), str(dist), *scenarios],
                             capture_output=True, text=True, timeout=600, env=env, cwd="/")
        assert out.returncode == 0, out.stderr[-3000:]
        assert os.listdir(tmp) == []
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_host_python_has_no_rail_cosim(host_python):
    code = "import importlib.util as u; print([bool(u.find_spec(m)) for m in ('cosim', 'pythonfmu', 'fmpy', 'scipy')])"
    out = subprocess.run([str(host_python), "-c", code], capture_output=True, text=True, cwd="/",
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert out.stdout.strip() == "[False, False, True, True]", out.stderr


def test_fmpy_and_libcosim_load_every_fmu_again_and_again_without_rail_cosim(host_python, dist):
    """7 FMUs twice with FMPy; libcosim Metro, PowerBogie, Metro, then two executions at once."""
    res = _run(host_python, dist, "fmpy", "libcosim", "host")
    assert res["cosim_before"] is None
    f = res["fmpy"]
    assert f["runs"] == 14 and f["same"] and f["finite"]
    assert all(n == 6 for n in f["rows"].values()), f["rows"]
    lib = res["libcosim"]
    assert lib["moved"] and lib["finite"]
    assert lib["metro_again_same"] and lib["alive_metro_same"] and lib["alive_power_same"], lib
    host = res["host"]
    assert host["cosim"] is None and host["pythonfmu"] is None   # nothing leaked into the host
    assert host["resources_on_path"] == []


def test_a_different_cosim_on_the_host_path_is_neither_used_nor_disturbed(host_python, dist, tmp_path):
    fake = tmp_path / "other"
    (fake / "cosim" / "fmi").mkdir(parents=True)
    (fake / "cosim" / "__init__.py").write_text("MARK = 'the host\\'s own cosim'\n")
    # an FMU that imported the host's cosim would fail here
    (fake / "cosim" / "fmi" / "__init__.py").write_text("raise ImportError('host cosim used by an FMU')\n")
    res = _run(host_python, dist, "import", "fmpy", "libcosim", "host",
               env_extra={"PYTHONPATH": str(fake)})
    assert res["import"]["cosim_mark"] == "the host's own cosim"
    assert res["fmpy"]["same"] and res["libcosim"]["metro_again_same"]
    assert res["host"]["cosim"] == str(fake / "cosim" / "__init__.py")
    assert res["host"]["cosim_mark"] == "the host's own cosim"


def test_our_master_fmpy_and_libcosim_interleaved(dist):
    """Fresh process of the test environment (rail-cosim installed), not importing cosim
    before the first FMU: every tool gives the same results the second time, the host's
    cosim stays the installed one, and libcosim equals our Jacobi master."""
    res = _run(sys.executable, dist, "interleaved", "host")
    inter = res["interleaved"]
    assert res["cosim_before"] is None
    assert inter["fmpy_same"] and inter["libcosim_same"] and inter["master_same"]
    import cosim
    # the host's own cosim (the source tree or the installed copy, whichever its path finds
    # first) is the same before and after the FMUs, and never an FMU's extraction
    assert inter["host_cosim"] == res["host"]["cosim"]
    assert "resources" not in Path(inter["host_cosim"]).parts and "_railcosim_" not in inter["host_cosim"]
    assert inter["scale"] > 0 and inter["master_vs_libcosim"] <= 1e-12 * inter["scale"]
    assert res["host"]["resources_on_path"] == []
