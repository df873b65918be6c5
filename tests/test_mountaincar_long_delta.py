"""Mountain car at Δ = 10 plant steps: P3 both ways (rollouts and the per-cell bound).

Regression for the P3 rollout check that failed every Δ ≥ 10 artifact (1456 "violations" at
Δ = 10, 15440 at Δ = 20) although the leave-time DP was right: it rolled the plant on from
starts that were already in the goal. The goal is absorbing (gymnasium's `terminated` ends the
episode; the DP and the per-cell bound exclude it), and goal cells have T = +inf, so they are in
PhiSafer; from the goal state below, a = -1 for 14 steps leaves φ_safe, a trajectory the plant
never runs. Coarse grid, one synthesis (about 4 s), whole test file well under 60 s.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synth.mountaincar import (
    NEVER,
    Tables,
    _action_sequences,
    check,
    goal_cells,
    make_artifact,
    p3_rollouts,
)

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
