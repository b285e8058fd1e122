"""Helpers shared by the integration tests: FMPy input signals and small FMUs built from source."""
import textwrap
from pathlib import Path

import numpy as np


def signal(t, columns: dict):
    """FMPy input signal: structured array with 'time' and one column per input."""
    sig = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in columns])
    sig["time"] = t
    for n, v in columns.items():
        sig[n] = np.broadcast_to(v, t.shape)
    return sig


def build_sources(tmp_path_factory, sources: dict, tag: str) -> dict:
    """Build ``{name: slave source text}`` into FMUs (with our package bundled); ``{name: path}``."""
    import cosim
    from cosim.fmi.build import build_fmu
    src, out = tmp_path_factory.mktemp(f"{tag}_src"), tmp_path_factory.mktemp(f"{tag}_fmu")
    paths = {}
    for name, code in sources.items():
        f = src / f"{name}.py"
        f.write_text(textwrap.dedent(code))
        paths[name] = build_fmu(f, out, bundle=[Path(cosim.__file__).parent])
    return paths
