"""The region-plot notebooks run top to bottom (nbclient) on the shipped artifacts, each within 30 s.

quickstart.ipynb: model -> solve -> closed form -> artifact -> runtime -> RTA run;
battery_regions.ipynb: the paper's constant reserve against the reserve by altitude;
quad10d_regions.ipynb: TEBs, padded map, TTF2D / PhiSafer slices (the Δ sweep stays off).
Committed with outputs cleared (checked here too).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
BUDGET_S = 30.0

CASES = {
    "quickstart.ipynb": [
        "0 of 6561 nodes differ",
        "false 'no switch' (exact T ≤ 2Δ, DM says no): 0",
        "false hand-backs   (exact T ≤ 3Δ, DM says yes): 0",
        "0 φ_safe violations",
    ],
    "battery_regions.ipynb": ["ttf2d (paper) True, ttf2d_altitude False, phi_safe True"],
    "quad10d_regions.ipynb": ["TEB x/y", "AC may run on", "Δ sweep skipped"],
}


def _run(name: str, monkeypatch) -> tuple[object, float]:
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.delenv("HJREACH_QUAD_SWEEP", raising=False)
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), (
        f"{name} must be committed with its outputs cleared"
    )
    client = nbclient.NotebookClient(
        nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    )
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError naming the failing cell
    return nb, time.perf_counter() - t0


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_notebook_runs_within_budget(name, monkeypatch):
    nb, wall = _run(name, monkeypatch)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    for expected in CASES[name]:
        assert expected in text, f"{name}: {expected!r} not printed"
    images = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.get("output_type") == "display_data" and "image/png" in o.get("data", {})
    ]
    assert len(images) >= 2, f"{name}: expected figures, got {len(images)}"
    assert wall <= BUDGET_S, f"{name} took {wall:.1f} s (budget {BUDGET_S} s)"
