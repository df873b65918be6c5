"""The innermost axis carried padded to whole vectors (`SolverSettings.lanes`): the same answer as
the unpadded solve, for every scheme, boundary, dissipation and kind, periodic or not; and no real
node ever reads a slot (slots poisoned with NaN leave the answer unchanged)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import pytest

from dynamics.analytic import DoubleIntegrator
from hjreach.errors import ConfigError
from hjreach.grid import Grid
from hjreach.sets import Box
from hjreach.solver import SolverSettings, solve, solve_to_convergence, time_to_reach
from hjreach.solver import solvers as S
from hjreach.solver.system import AffineDynamics


@dataclass(frozen=True)
class Dubins(AffineDynamics):
    """x' = cos(theta), y' = sin(theta), theta' = u, |u| <= 1 (theta periodic, the innermost axis)."""

    control_mode: str = "min"
    disturbance_mode: str = "max"

    @property
    def control_set(self):
        return Box([-1.0], [1.0])

    def drift(self, x):
        return jnp.stack([jnp.cos(x[2]), jnp.sin(x[2]), jnp.zeros_like(x[0])])

    def control_matrix(self, x):
        return jnp.array([[0.0], [0.0], [1.0]], dtype=x.dtype)


def _di(shape):
    g = Grid([-2.0, -2.0], [2.0, 2.0], shape)
    x = g.states
    return DoubleIntegrator(), g, np.hypot(x[..., 0], x[..., 1]) - 0.5


def _dubins(shape):
    g = Grid([-2.0, -2.0, -np.pi], [2.0, 2.0, np.pi], shape, periodic=(False, False, True))
    x = g.states
    return Dubins(), g, np.hypot(x[..., 0] - 0.3, x[..., 1]) - 0.6


def _both(run, settings):
    """(default lanes, lanes=1) answers of ``run(settings)``."""
    return run(settings), run(dataclasses.replace(settings, lanes=1))


CASES = [
    # (problem, shape, scheme, boundary, dissipation, dtype)
    ("di", (21, 23), "weno5", "extrapolate_away", "global", "float64"),
    ("di", (17, 39), "eno2", "constant", "local", "float64"),
    ("di", (19, 46), "upwind1", "extrapolate", "local_local", "float64"),
    ("di", (21, 23), "weno5", "constant", "global", "float32"),
    ("dubins", (15, 13, 61), "weno5", "extrapolate_away", "global", "float64"),
    ("dubins", (13, 15, 23), "eno2", "extrapolate", "local", "float64"),
]


@pytest.mark.parametrize("problem, shape, scheme, boundary, dissipation, dtype", CASES)
def test_padded_innermost_axis_gives_the_unpadded_answer(
    problem, shape, scheme, boundary, dissipation, dtype
):
    dyn, g, l = (_di if problem == "di" else _dubins)(shape)
    base = SolverSettings(scheme=scheme, boundary=boundary, dissipation=dissipation, dtype=dtype)
    prog = S._Program(scheme, dissipation, "rk3", boundary, True, False, False, False, dtype)
    assert S._lane_fill(g, dataclasses.replace(prog, lanes=S._lanes(base))) > 0
    a, b = _both(lambda s: solve(dyn, g, l, [0.0, 0.3, 0.6], kind="brt", settings=s), base)
    assert a.steps == b.steps and a.status == b.status == "ok"
    tol = (1e-12 if dtype == "float64" else 5e-6) * float(np.abs(b.values).max())
    assert np.max(np.abs(a.values - b.values)) <= tol
    # the answer moved: the comparison is not of two copies of l
    assert np.max(np.abs(b.values[-1] - b.values[0])) > 100 * tol


def test_every_kind_gives_the_unpadded_answer():
    """reach-avoid (obstacle), max-cost (cost), time to reach (T carried) and a converged solve."""
    dyn, g, l = _di((21, 23))
    x = g.states
    obstacle = np.abs(x[..., 0] - 1.0) - 0.2
    s = SolverSettings(dtype="float64")
    a, b = _both(
        lambda s: solve(dyn, g, l, [0.0, 0.5], kind="reach_avoid", obstacle=obstacle, settings=s),
        s,
    )
    assert np.allclose(a.values, b.values, rtol=0, atol=1e-12)
    cost = np.minimum(x[..., 0] ** 2, 1.0)
    a, b = _both(lambda s: solve(dyn, g, cost, [0.0, 0.5], kind="max_cost", settings=s), s)
    assert np.allclose(a.values, b.values, rtol=0, atol=1e-12)
    ta, tb = _both(lambda s: time_to_reach(dyn, g, l, 1.0, settings=s), s)
    assert np.array_equal(np.isinf(ta), np.isinf(tb)) and np.isfinite(tb).sum() > 0
    assert np.allclose(ta[np.isfinite(ta)], tb[np.isfinite(tb)], rtol=0, atol=1e-12)
    a, b = _both(
        lambda s: solve_to_convergence(
            dyn, g, cost, kind="max_cost", tol=1e-3, max_time=5.0, check_every=20, settings=s
        ),
        s,
    )
    assert a.steps == b.steps and a.converged == b.converged
    assert np.allclose(a.final, b.final, rtol=0, atol=1e-12)


@pytest.mark.parametrize("problem, shape", [("di", (23, 31)), ("dubins", (11, 13, 53))])
def test_no_real_node_reads_a_lane_slot(monkeypatch, problem, shape):
    """Slots filled with NaN instead of copies: the answer is finite and unchanged (a slot read by
    a real node would carry the NaN into it within a step)."""
    dyn, g, l = (_di if problem == "di" else _dubins)(shape)
    s = SolverSettings(dtype="float64")
    ref = solve(dyn, g, l, [0.0, 0.4], kind="brt", settings=dataclasses.replace(s, lanes=1))
    real_pad = S._lane_pad

    def poisoned(a, nd, fill):
        out = real_pad(a, nd, fill)
        if not fill or jnp.ndim(a) < nd:
            return out
        cols = jnp.arange(out.shape[nd - 1]).reshape((-1,) + (1,) * (jnp.ndim(a) - nd))
        return jnp.where(cols >= out.shape[nd - 1] - fill, jnp.nan, out)

    monkeypatch.setattr(S, "_lane_pad", poisoned)
    got = solve(dyn, g, l, [0.0, 0.4], kind="brt", settings=s)
    assert np.all(np.isfinite(got.values))
    assert np.allclose(got.values, ref.values, rtol=0, atol=1e-12)


def test_lanes_setting_is_checked_and_whole_vectors_need_no_slots():
    for bad in (0, -8, 2.5, True, 65):
        with pytest.raises(ConfigError, match="lanes"):
            SolverSettings(lanes=bad)
    for bad in (0, 384, 1024, True, "512"):
        with pytest.raises(ConfigError, match="vector_width"):
            SolverSettings(vector_width=bad)
    # None: one vector of the dtype (16 float32 or 8 float64 nodes at 512 bits)
    assert S._lanes(SolverSettings(dtype="float32")) == 16
    assert S._lanes(SolverSettings(dtype="float64")) == 8
    assert S._lanes(SolverSettings(dtype="float32", vector_width=256)) == 8
    assert S._lanes(SolverSettings(dtype="float64", vector_width=128)) == 2
    assert S._lanes(SolverSettings(lanes=3, vector_width=128)) == 3
    prog = S._Program(
        "weno5", "global", "rk3", "extrapolate_away", True, False, False, False, "float32", 16
    )

    def fill(n, p=prog):
        return S._lane_fill(Grid([0, 0], [1, 1], (9, n)), p)

    assert [fill(n) for n in (16, 32, 31, 13, 101, 41, 57)] == [0, 0, 1, 3, 11, 7, 7]
    assert fill(31, dataclasses.replace(prog, lanes=1)) == 0
    assert fill(101, dataclasses.replace(prog, lanes=8)) == 3
    # padding that would more than double the axis: none
    assert [fill(n) for n in (3, 7, 8, 9)] == [0, 0, 8, 7]


def test_vector_width_gives_the_same_answer_bit_for_bit():
    """The compile option changes the vectors, not the operations: 128, 256 and 512 bits agree
    exactly (each width its own compiled program), padded or not."""
    dyn, g, l = _dubins((15, 13, 61))
    runs = [
        solve(dyn, g, l, [0.0, 0.4], kind="brt", settings=SolverSettings(vector_width=w, lanes=k))
        for w in (128, 256, 512)
        for k in (None, 1)
    ]
    assert runs[0].steps > 0 and np.max(np.abs(runs[0].final - l)) > 1e-3
    for r in runs[1:]:
        assert r.steps == runs[0].steps
    for r in runs[2::2]:
        assert np.array_equal(r.values, runs[0].values)
    for r in runs[3::2]:
        assert np.array_equal(r.values, runs[1].values)
