"""Cell tables (artifacts/FORMAT.md, "Cell tables"): the quadrotor's planar TTF2D and PhiSafer hold
one lower bound of V per cell of the reach grid split 1 or 2 per axis, read by nearest lookup on the
cell centres. The pieces are tested against brute force; the shipped tables against the point reach
bound, which is sound and independent of the table."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hjreach.grid import Grid
from synth.quad10d import rollouts as ro


def test_refining_a_node_table_gives_its_interpolant_and_the_corner_min_bounds_it():
    rng = np.random.default_rng(0)
    g = Grid((0.0, -1.0, 2.0), (1.0, 1.0, 5.0), (4, 5, 3))
    v = rng.normal(size=g.shape)
    f = (2, 1, 2)
    fine = ro.refine_multilinear(v, f)
    fg = Grid(g.lo, g.hi, tuple((n - 1) * k + 1 for n, k in zip(g.shape, f)))
    assert fine.shape == fg.shape
    np.testing.assert_allclose(
        fine, g.interpolate(v, fg.states.reshape(-1, 3)).reshape(fg.shape), rtol=0, atol=1e-12
    )
    # the min over a fine cell's corners is a lower bound of the interpolant on the whole cell,
    # attained at a corner
    lo_bound = ro.cell_min(fine)
    X = rng.uniform(g.lo, g.hi, (4000, 3))
    dx = np.asarray(fg.spacing)
    idx = np.minimum(((X - np.asarray(g.lo)) / dx).astype(int), np.asarray(lo_bound.shape) - 1)
    assert np.all(g.interpolate(v, X) >= lo_bound[tuple(idx.T)] - 1e-12)


def test_fine_certificates_equal_the_bound_on_every_fine_cell():
    """A monotone bound (box certified iff it stays below a corner point): the pruned refinement
    certifies exactly the fine cells that brute force does, and more than the coarse cells."""
    g = Grid((0.0, 0.0), (1.0, 2.0), (5, 9))
    top = np.array([0.61, 1.37])

    def bound(lo, hi):
        return np.all(hi <= top, axis=-1) & np.all(lo >= 0.1, axis=-1)

    for f in ((1, 1), (2, 1), (2, 2)):
        fine = ro.certify_fine(g, bound, f)
        m = np.asarray(fine.shape)
        dx = np.asarray(g.spacing) / np.asarray(f)
        J = np.indices(fine.shape).reshape(2, -1).T
        lo = np.asarray(g.lo) + J * dx
        w = dx * ro.CELL_INFLATION
        brute = bound(lo - w, lo + dx + w).reshape(fine.shape)
        np.testing.assert_array_equal(fine, brute)
        # restricted to some cells (a shorter horizon's): the same answer there, nothing else
        within = np.random.default_rng(1).random(fine.shape) < 0.5
        np.testing.assert_array_equal(ro.certify_fine(g, bound, f, within=within), brute & within)
        assert tuple(m) == tuple((n - 1) * k for n, k in zip(g.shape, f))
    coarse = ro.certify_cells(g, bound)
    assert ro.certify_fine(g, bound, (2, 2)).sum() > 4 * coarse.sum()
    with pytest.raises(ValueError, match="1 or 2"):
        ro.certify_fine(g, bound, (3, 1))


@pytest.fixture(scope="module")
def shipped():
    from hjreach.artifact import read_artifact
    from hjreach.resources import data_file

    return read_artifact(data_file("quad10d_default.h5"))


def test_the_shipped_planar_sets_are_cell_tables_of_their_node_tables(shipped):
    from synth.quad10d.artifact import cell_grid

    for name in ("v_2delta_planar", "v_kdelta_planar"):
        t, node = shipped.tables[name], shipped.tables[f"{name}_nodes"]
        assert t.interpolation == "nearest" and t.attrs["node_table"] == node.name
        assert not node.sets and set(t.sets) == {"ttf2d" if "2delta" in name else "phi_safer"}
        assert t.grid == cell_grid(node.grid, tuple(t.attrs["cell_factors"]))


def test_every_state_a_shipped_cell_table_grants_is_proven(shipped):
    """Sampled states granted by the cell tables: the point reach bound, or the node table's own
    interpolant, says safe (nothing else could justify it); and the tables grant states."""
    from synth.audit import called_safe
    from synth.quad10d.checks import planar_inputs, spec_from_artifact

    wmap, spec = spec_from_artifact(shipped)
    p = shipped.params
    rng = np.random.default_rng(3)
    for name, set_name, H in (
        ("v_2delta_planar", "ttf2d", 2 * shipped.delta),
        ("v_kdelta_planar", "phi_safer", int(p["k"]) * shipped.delta),
    ):
        t, node = shipped.tables[name], shipped.tables[f"{name}_nodes"]
        X = rng.uniform(node.grid.lo, node.grid.hi, (20000, 4))
        granted = called_safe(t, set_name, X)  # ttf2d: surely outside it
        point = ro.planar_cell_bound(X, X, wmap, spec, planar_inputs(p), horizon=H)
        by_node = node.grid.interpolate(np.asarray(node.values, float), X) > node.margin
        assert granted.sum() > 200
        assert not np.any(granted & ~point & ~by_node)


@pytest.mark.slow  # the share's adversaries on 6000 states (about 30 s)
def test_phi_safer_grants_at_least_half_of_the_certified_planar_states(shipped):
    from synth.quad10d.checks import phi_safer_share

    s = phi_safer_share(shipped, n=6000, seed=1)["planar"]
    assert s["certified"] >= 0.5, s
    assert s["refuted_granted"] == 0


@pytest.mark.slow  # two planar margins checks (about 20 s)
def test_check_refuses_a_cell_raised_without_proof(shipped):
    """One cell that neither the reach-box bound nor the node table supports, made safe: the
    margins check names it; the shipped table passes."""
    from synth.quad10d.checks import _margin_checks, spec_from_artifact

    wmap, spec = spec_from_artifact(shipped)
    (ok,) = _margin_checks(shipped, wmap, spec, period=0.01, parts=("planar",))
    assert ok.passed, ok.detail
    assert "0 not proven" in ok.detail
    name = "v_kdelta_planar"
    t = shipped.tables[name]
    v = np.asarray(t.values, float).copy()
    # an unsafe cell beside a safe one: the likeliest place for a forged answer
    safe = v > 0
    beside = np.zeros_like(safe)
    beside[1:] |= safe[:-1]
    k = np.flatnonzero(beside.reshape(-1) & ~safe.reshape(-1))[0]
    v.reshape(-1)[k] = 1e-3
    forged = dataclasses.replace(t, values=v.astype(np.float32))
    bad = dataclasses.replace(shipped, tables={**shipped.tables, name: forged})
    (res,) = _margin_checks(bad, wmap, spec, period=0.01, parts=("planar",))
    assert not res.passed and "1 not proven" in res.detail
