"""notebooks/mountaincar_regions.ipynb runs top to bottom (nbclient) on a coarse artifact."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "mountaincar_regions.ipynb"


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_mountaincar_notebook_runs(tmp_path, monkeypatch):
    from synth.mountaincar import synthesize

    art = synthesize(
        delta=2, out=tmp_path / "mc_coarse.h5", resolution="coarse", progress=False, command="tests"
    )
    monkeypatch.setenv("HJREACH_MC_ARTIFACT", str(art))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError naming the failing cell
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "rta: goal" in text and "ac: fall" in text
    assert any(
        o.get("output_type") == "display_data" and "image/png" in o.get("data", {})
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
    )
