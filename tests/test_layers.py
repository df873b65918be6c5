"""The layers import downward only: each entry point, in a fresh interpreter, loads no heavier layer.

numpy core (errors, sets, grid, interp) -> artifact -> runtime (hjreach.rta) ; solver (jax) ->
dynamics -> synth ; studies. A robot's onboard process must not pay for jax, scipy, casadi,
gymnasium or matplotlib.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("jax", "scipy", "casadi", "gymnasium", "matplotlib", "rotorpy", "zenoh", "skimage")


def _loaded(code: str) -> list[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT
    )
    top = set(json.loads(out.stdout.strip().splitlines()[-1]))
    return sorted(top & set(HEAVY))


@pytest.mark.parametrize(
    "code",
    [
        "import hjreach",
        "import hjreach.grid, hjreach.interp, hjreach.sets, hjreach.errors",
        (
            "import hjreach.artifact; from hjreach.artifact import read_artifact; "
            "read_artifact('artifacts/battery_default.h5')"
        ),
        (
            "from hjreach.rta import load_artifact; a = load_artifact('artifacts/quad10d_default.h5'); "
            "a.ttf2d([5.0, 5.0, 2.0] + [0.0] * 7)"
        ),
        "from hjreach.rta import load_artifact; load_artifact('artifacts/mountaincar_default.h5')",
        "import hjreach.rta.transport",
        "import hjreach.studies.campaign, hjreach.studies.faults",
        "import synth.pipeline, synth.quad10d, synth.battery, synth.mountaincar",
        "from hjreach import cli; cli.build_parser(with_epilog=True)",
    ],
)
def test_entry_point_imports_no_heavy_layer(code):
    assert _loaded(code) == []


def test_cli_help_imports_no_heavy_layer_and_answers_fast():
    """`hjreach --help` and `hjreach synth --help`: no jax; the median of 5 fresh runs <= 0.3 s
    (printed; the bound is asserted loosely, x3, so a loaded CI machine does not fail it)."""
    for argv in (["--help"], ["synth", "--help"]):
        code = f"import sys\nfrom hjreach.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n    pass"
        assert _loaded(code) == [], argv
    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "hjreach.cli", "--help"],
            capture_output=True,
            check=True,
            cwd=ROOT,
        )
        walls.append(time.perf_counter() - t0)
    med = statistics.median(walls)
    print(f"hjreach --help: median {med:.3f} s of 5 fresh runs")
    assert med < 0.9


def test_solver_is_the_layer_that_brings_jax():
    assert "jax" in _loaded("import hjreach.solver")


def test_every_package_is_listed_in_pyproject():
    """setuptools gets an explicit package list (to map artifacts/ as hjreach.data): a new folder
    with an __init__.py that is not listed would be missing from the wheel."""
    import tomllib

    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("hjreach", "dynamics", "synth")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert found - listed == set(), (
        "packages missing from pyproject.toml [tool.setuptools] packages"
    )
    assert listed - found == {"hjreach.data"}


def test_cli_models_are_the_registry():
    from hjreach import cli
    from synth import pipeline

    assert cli.MODELS == pipeline.names()
    for name in pipeline.names():
        spec = pipeline.get(name).SPEC
        assert spec.name == name and spec.params and spec.presets
        assert set(cli.RESOLUTIONS) == set(spec.presets)
