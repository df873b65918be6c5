"""Mountain car at Δ = 10 plant steps: P3 both ways (rollouts and the per-cell bound).

Regression for the P3 rollout check that failed every Δ ≥ 10 artifact (1456 "violations" at
Δ = 10, 15440 at Δ = 20) although the leave-time DP was right: it rolled the plant on from
starts that were already in the goal. The goal is absorbing (gymnasium's `terminated` ends the
episode; the DP and the per-cell bound exclude it), and goal cells have T = +inf, so they are in
PhiSafer; from the goal state below, a = -1 for 14 steps leaves φ_safe, a trajectory the plant
never runs. Coarse grid, one synthesis (about 4 s), whole test file well under 60 s.

The hunt also found one genuine, float-thin hole on the DP side, fixed in `goal_cells`: v = 0 is a
cell boundary, the lookup's boundary between the rows below and above it sits at v = -6.9e-18,
and the row above was a goal cell (N = 0, T = +inf): the non-goal states x ≥ 0.45,
v ∈ [-6.9e-18, 0) were in PhiSafer though a = -1 takes them out of φ_safe in 15 steps.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dynamics.mountaincar import MountainCar
from synth.mountaincar import (
    GRID_PAD,
    NEVER,
    CellGrid,
    Tables,
    _action_sequences,
    check,
    goal_cells,
    make_artifact,
    p3_rollouts,
)

pytestmark = pytest.mark.slow  # pipeline-sized: kept out of the fast subset (-m "not slow")

DELTA = 10
#: A point the old check sampled (seed 0) in a goal cell of the Δ = 10 coarse artifact.
GOAL_START = (0.4610970392140854, 0.0014889685723022562)


@pytest.fixture(scope="module")
def art():
    return make_artifact(delta=DELTA, resolution="coarse")


@pytest.fixture(scope="module")
def tab(art):
    return Tables.from_artifact(art)


def _cell(tab: Tables, x: float, v: float) -> tuple[int, int]:
    g = tab.grid
    return int(np.rint((x - g.xs[0]) / g.dx)), int(np.rint((v - g.vs[0]) / g.dv))


def _leave_step(tab: Tables, x: float, v: float, seq: np.ndarray, absorbing: bool) -> int | None:
    """First step (1-based) at which the rollout is outside φ_safe and not at the goal, or None."""
    m = tab.model
    x, v = np.float64(x), np.float64(v)
    for t, a in enumerate(seq, start=1):
        if absorbing and m.at_goal(x, v):
            return None
        x, v = m.step(x, v, a)
        if not (tab.phi_safe(x, v) or m.at_goal(x, v)):
            return t
    return None


def test_minimal_reproducer_goal_start(tab):
    """One state, one sequence: the old count came from rolling on inside the absorbing goal."""
    m = tab.model
    x0, v0 = GOAL_START
    seq = -np.ones(2 * DELTA)
    i, j = _cell(tab, x0, v0)
    assert m.at_goal(x0, v0) and goal_cells(m, tab.grid)[i, j]
    assert tab.phi_safer(x0, v0) and tab.steps[i, j] == 0
    # non-absorbing (the old check): leaves φ_safe within 2Δ, so the old check counted it
    t = _leave_step(tab, x0, v0, seq, absorbing=False)
    assert t is not None and t <= 2 * DELTA
    # absorbing (the plant): the episode ends at t = 0; p3_rollouts counts nothing
    assert _leave_step(tab, x0, v0, seq, absorbing=True) is None
    assert p3_rollouts(tab, np.array([x0]), np.array([v0]), seq[None, :]).tolist() == [0]
    # the DP is right about the trajectory's first non-goal state: it leaves after t - 1 more
    # steps, and its cell's T is at most that (so it is neither in PhiSafer nor outside TTF2D)
    x1, v1 = m.step(x0, v0, -1.0)
    assert not m.at_goal(x1, v1)
    assert p3_rollouts(tab, np.array([x1]), np.array([v1]), seq[None, :]).tolist() == [1]
    i1, j1 = _cell(tab, float(x1), float(v1))
    T1 = tab.vk[i1, j1] + 3 * DELTA + 0.5  # v_kdelta = T - kΔ - 1/2, k = 3
    assert T1 <= t - 1
    assert not tab.phi_safer(x1, v1) and tab.ttf2d(x1, v1)


def test_p3_rollouts_count_straddling_goal_points_as_done(tab):
    """A start in the goal part of a cell that straddles x = 0.45 is done; its neighbour below is not."""
    m = tab.model
    g = tab.grid
    i = int(
        np.flatnonzero((g.xs - g.dx / 2 < m.goal_position) & (g.xs + g.dx / 2 > m.goal_position))[0]
    )
    seq = -np.ones((1, 2 * DELTA))
    x_in, x_out = m.goal_position, np.nextafter(m.goal_position, 0.0)
    v = 0.0
    assert _cell(tab, x_in, v)[0] == i == _cell(tab, x_out, v)[0]
    assert p3_rollouts(tab, np.array([x_in]), np.array([v]), seq).tolist() == [0]
    # the non-goal twin rolls back down the hill with a = -1 and leaves φ_safe within 2Δ
    assert p3_rollouts(tab, np.array([x_out]), np.array([v]), seq).tolist() == [1]


def test_delta10_p3_both_ways(art):
    """The synthesized Δ = 10 artifact passes every check, P3 by rollouts and by the cell bound."""
    res = {r.name: r for r in check(art, ac_period=1, sc_period=1)}
    rollouts = next(r for n, r in res.items() if n.startswith("P3 rollouts"))
    bound = next(r for n, r in res.items() if n.startswith("P3 per-cell bound"))
    assert rollouts.passed, rollouts.detail
    assert bound.passed, bound.detail
    assert "0 left" in rollouts.detail
    assert all(r.passed for r in res.values()), [r for r in res.values() if not r.passed]
    assert art.scalars["phi_safer_fraction"] > 0.05


def test_delta10_tampered_phi_safer_fails_both(art):
    """PhiSafer widened to all of φ_safe: both P3 checks must find the cells near its edge."""
    t = art.tables["v_kdelta"]
    safe = np.asarray(art.tables["phi_safe"].values) <= NEVER / 2
    vals = np.where(safe, np.maximum(np.asarray(t.values, np.float64), 0.5), np.asarray(t.values))
    bad = dataclasses.replace(
        art, tables={**art.tables, "v_kdelta": dataclasses.replace(t, values=vals)}
    )
    res = {r.name: r for r in check(bad, samples=500)}
    rollouts = next(r for n, r in res.items() if n.startswith("P3 rollouts"))
    bound = next(r for n, r in res.items() if n.startswith("P3 per-cell bound"))
    assert not rollouts.passed and not bound.passed


def test_sequences_cover_one_switch_and_stay_linear():
    """At 2Δ = 20 the sequence set holds every <= 1-switch sequence (a bang-bang witness) and grows ~linearly."""
    rng = np.random.default_rng(0)
    seqs = _action_sequences(2 * DELTA, rng)
    assert seqs.shape[1] == 2 * DELTA and len(seqs) < 400
    rows = {tuple(s) for s in seqs}
    assert (-1.0,) * 20 in rows and (1.0,) * 5 + (-1.0,) * 15 in rows and (0.0,) * 20 in rows


def test_paint_equals_rectangle_loop():
    """The vectorized rectangle union of the per-cell bound equals painting rectangle by rectangle."""
    from synth.mountaincar import _paint

    rng = np.random.default_rng(3)
    shape = (17, 13)
    i0 = rng.integers(0, shape[0], shape)
    i1 = np.minimum(i0 + rng.integers(0, 4, shape), shape[0] - 1)
    j0 = rng.integers(0, shape[1], shape)
    j1 = np.minimum(j0 + rng.integers(0, 4, shape), shape[1] - 1)
    mask = rng.random(shape) < 0.2
    ref = np.zeros(shape, bool)
    for i, j in np.argwhere(mask):
        ref[i0[i, j] : i1[i, j] + 1, j0[i, j] : j1[i, j] + 1] = True
    assert ref.any() and not ref.all()
    assert np.array_equal(_paint(mask, i0, i1, j0, j1), ref)


def _goal_leaks(model: MountainCar, grid: CellGrid, goal: np.ndarray) -> int:
    """States just outside the goal's two edges (one per row / column) that the nearest lookup puts in a goal cell."""
    xe, ve = np.nextafter(model.goal_position, -np.inf), np.nextafter(model.goal_velocity, -np.inf)
    px = np.concatenate([np.full(grid.vs.size, xe), grid.xs])
    pv = np.concatenate([grid.vs, np.full(grid.xs.size, ve)])
    got = grid.grid.interpolate(goal.astype(np.float64), np.stack([px, pv], axis=-1), nearest=True)
    assert not model.at_goal(px, pv).any()
    return int((got == 1.0).sum())


def _cliff_with_x_boundary_at_goal(nx: int, i: int) -> float:
    """A cliff for which the boundary between x cells i and i + 1 is at x = 0.45 (in exact arithmetic)."""
    hi, r = 0.6 + GRID_PAD, (i + 0.5) / (nx - 1)
    return (0.45 - hi * r) / (1 - r)


@pytest.mark.parametrize(
    ("cliff", "nx", "nv", "old_leaks"),
    [
        (-0.95, 301, 300, 29),  # coarse: v = 0 is a row boundary, the lookup's sits at -6.9e-18
        (-0.95, 601, 600, 0),  # default preset: rounding happened to fall on the goal side
        (-0.95, 1201, 1200, 116),  # fine preset
        (_cliff_with_x_boundary_at_goal(301, 270), 301, 300, 30),  # x = 0.45 a column boundary too
        (_cliff_with_x_boundary_at_goal(601, 541), 601, 600, 300),
    ],
)
def test_goal_cells_hold_goal_states_only(cliff, nx, nv, old_leaks):
    """Every state the lookup sends to a goal cell is a goal state; the old rule (box starts on the edge) leaked."""
    m = MountainCar(cliff=cliff)
    g = CellGrid.make(m, nx, nv)
    goal = goal_cells(m, g)
    assert goal.any()
    assert _goal_leaks(m, g, goal) == 0
    x0, _, v0, _ = g.cells()
    old = (x0 >= m.goal_position) & (v0 >= m.goal_velocity)
    assert _goal_leaks(m, g, old) == old_leaks  # the probe sees the hole the margin closes


def test_goal_edge_state_is_not_phi_safer(tab):
    """x ≥ 0.45, v = float32(-1e-18): not a goal state, leaves φ_safe within 2Δ under a = -1, so not PhiSafer."""
    m = tab.model
    x, v = 0.4940926499999999, float(np.float32(-1e-18))
    assert v < 0 and not m.at_goal(x, v)
    seq = -np.ones(2 * DELTA)
    t = _leave_step(tab, x, v, seq, absorbing=True)
    assert t is not None and t <= 2 * DELTA
    assert not tab.phi_safer(x, v) and tab.ttf2d(x, v)
    assert p3_rollouts(tab, np.array([x]), np.array([v]), seq[None, :]).tolist() == [1]
    # the cell above v = 0 is certified like any other: one +1 step to the goal, finite T
    i, j = _cell(tab, x, float(np.float32(1e-18)))
    assert tab.steps[i, j] == 1 and tab.v2[i, j] <= 0


def test_check_refuses_goal_edge_cells_marked_as_goal(art):
    """An artifact with the old goal row (N = 0, T = +inf on the cells above v = 0) fails the goal-cell check."""
    tab = Tables.from_artifact(art)
    m, g = tab.model, tab.grid
    x0, _, v0, _ = g.cells()
    edge = (x0 >= m.goal_position) & (v0 >= m.goal_velocity) & ~goal_cells(m, g)
    assert edge.sum() == g.shape[0] - int(np.argmax(x0[:, 0] >= m.goal_position))
    tables = dict(art.tables)
    tables["phi_safe"] = dataclasses.replace(
        art.tables["phi_safe"], values=np.where(edge, 0.0, tab.steps)
    )
    for name in ("v_2delta", "v_kdelta"):
        t = art.tables[name]
        top = float(np.max(t.values))
        tables[name] = dataclasses.replace(t, values=np.where(edge, top, np.asarray(t.values)))
    res = {r.name: r for r in check(dataclasses.replace(art, tables=tables), samples=200)}
    goal_check = next(r for n, r in res.items() if n.startswith("goal cells"))
    bound = next(r for n, r in res.items() if n.startswith("P3 per-cell bound"))
    assert not goal_check.passed and f"{int(edge.sum())} of" in goal_check.detail
    assert not bound.passed
