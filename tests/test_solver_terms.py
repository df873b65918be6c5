"""The model's per-node terms evaluated once per solve (`hjreach.solver.terms`): each is kept along
the axes it varies on only, broadcasting it back gives the very values, and a solve that reads
them gives the same answer (to round-off; in practice bit for bit) as one whose stage evaluates
the model at every node."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dynamics.analytic import Air3D
from hjreach.grid import Grid
from hjreach.sets import Ball
from hjreach.solver import SolverSettings, solve
from hjreach.solver import terms as T
from hjreach.solver.system import AffineDynamics


@dataclass(frozen=True)
class Coupled(AffineDynamics):
    """A drift that varies along every axis (left to the stage) and a ball control, no
    disturbance."""

    control_mode: str = "min"
    disturbance_mode: str = "max"
    control_set = Ball([0.0, 0.0], 0.5)

    def drift(self, x):
        return jnp.array([jnp.sin(x[0] + x[1] * x[2]), x[0] * x[2], -0.3 * x[2]])

    def control_matrix(self, x):
        return jnp.array([[1.0, 0.0], [0.0, 1.0 + 0.1 * x[0]], [0.0, 0.0]], dtype=x.dtype)


@dataclass(frozen=True)
class OwnHamiltonian(Air3D):
    """The same model with a Hamiltonian of its own: the stage keeps evaluating it at the nodes."""

    def hamiltonian(self, x, p):
        return AffineDynamics.hamiltonian(self, x, p)

    def partial_bounds(self, x):
        return AffineDynamics.partial_bounds(self, x)


#: Air3D (`dynamics.analytic`) at unit speeds, the scale of GRID
AIR3D = Air3D(evader_speed=1.0, pursuer_speed=1.0)
OWN = OwnHamiltonian(evader_speed=1.0, pursuer_speed=1.0)

GRID = Grid([-3.0, -2.0, 0.0], [3.0, 2.0, 2 * np.pi], (23, 19, 21), periodic=(False, False, True))


def _l(grid):
    x = grid.states
    return np.hypot(x[..., 0], x[..., 1]) - 1.0


def _solve(model, settings, kind="brt", **kw):
    sol = solve(model, GRID, _l(GRID), [0.4], settings=settings, kind=kind, **kw)
    return np.asarray(sol.values[-1])


def test_reduce_axes_keeps_exactly_the_axes_a_term_varies_on():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(1, 7, 1)).astype(np.float32)
    a = np.broadcast_to(y, (5, 7, 4)).copy()
    r = T.reduce_axes(a)
    assert r.shape == (1, 7, 1) and np.array_equal(np.broadcast_to(r, a.shape), a)
    a[3, 2, 1] = np.nextafter(a[3, 2, 1], np.float32(np.inf))  # one ulp somewhere: all axes vary
    assert T.reduce_axes(a).shape == a.shape
    z = np.zeros((4, 3))
    z[2, 1] = -0.0  # equal to 0.0 but not the same bits: broadcasting 0.0 would change its sign
    assert T.reduce_axes(z).shape == (4, 3)
    assert T.reduce_axes(np.full((3, 2), 2.5)).shape == (1, 1)


def test_node_terms_of_air3d_vary_along_the_axes_of_its_formulas():
    t = T.node_terms(AIR3D, GRID, "float32", 0)
    # the heading alone; 0 * x is -0.0 where x < 0, so that entry keeps the x axis (the sign)
    assert [a.shape for a in t.f] == [(1, 1, 21), (1, 1, 21), (23, 1, 1)]
    assert [r[0].shape for r in t.g] == [(1, 19, 1), (23, 1, 1), (1, 1, 1)]  # y, -x, -1
    assert all(r[0].shape == (1, 1, 1) for r in t.d)
    assert [a.shape for a in t.half_alpha] == [(1, 19, 21), (23, 1, 21), (1, 1, 1)]
    xs = GRID.states.astype(np.float32)
    np.testing.assert_allclose(
        np.broadcast_to(t.half_alpha[0], GRID.shape),
        0.5 * (np.abs(-1.0 + np.cos(xs[..., 2])) + np.abs(xs[..., 1])),
        rtol=1e-5,
        atol=1e-6,
    )
    c = T.node_terms(Coupled(), GRID, "float32", 0)
    assert c.f[0] is None  # varies along every axis: left to the stage
    assert c.f[1].shape == (23, 1, 21) and c.f[2].shape == (1, 1, 21)
    assert c.d is None and c.g[1][1].shape == (23, 1, 1)
    own = T.node_terms(OWN, GRID, "float32", 0)
    assert own.f is None and own.g is None  # the Hamiltonian is the model's own
    # a local LF solve bounds its own dissipation: no alpha, and nothing at all for OWN
    assert T.node_terms(AIR3D, GRID, "float32", 0, alpha=False).half_alpha is None
    assert T.node_terms(OWN, GRID, "float32", 0, alpha=False) is None


@pytest.mark.parametrize(
    "model,settings,kind",
    [
        (AIR3D, SolverSettings(dtype="float32"), "brt"),
        (AIR3D, SolverSettings(scheme="eno2", integrator="rk2"), "brs"),
        (AIR3D, SolverSettings(dissipation="local"), "brt"),
        (AIR3D, SolverSettings(dissipation="local_local", boundary="constant"), "brt"),
        (Coupled(), SolverSettings(dtype="float32"), "brt"),
        (Coupled(), SolverSettings(scheme="upwind1", lanes=1), "max_cost"),
        (OWN, SolverSettings(), "brt"),
    ],
)
def test_a_solve_reading_the_terms_is_the_solve_evaluating_them(model, settings, kind):
    kw = {"cost": _l(GRID)} if kind == "max_cost" else {}
    T.node_terms.cache_clear()
    fast = _solve(model, settings, kind, **kw)
    assert T.node_terms.cache_info().currsize == 1  # the terms were used
    slow = _solve(model, dataclasses.replace(settings, node_terms=False), kind, **kw)
    assert np.all(np.isfinite(fast)) and np.ptp(fast) > 0.1
    # the same values at every node, so the same answer up to XLA's own round-off: the stage is
    # fused differently, which moved one node by one ulp (Coupled, upwind1, float64); Air3D
    # here and the benchmark problems agree bit for bit
    tol = (1e-14 if settings.dtype == "float64" else 1e-6) * np.ptp(slow)
    assert np.max(np.abs(fast - slow)) <= tol


def test_a_grid_above_the_limit_keeps_the_stage_s_own_evaluation(monkeypatch):
    monkeypatch.setattr(T, "MAX_POINTS", GRID.size - 1)
    T.node_terms.cache_clear()
    assert T.node_terms(AIR3D, GRID, "float32", 0) is None
    v = _solve(AIR3D, SolverSettings(dtype="float32"))
    monkeypatch.undo()
    T.node_terms.cache_clear()
    jax.clear_caches()
    assert np.max(np.abs(v - _solve(AIR3D, SolverSettings(dtype="float32")))) <= 1e-6 * np.ptp(v)


def test_node_terms_setting_is_checked():
    from hjreach.errors import ConfigError

    with pytest.raises(ConfigError, match="node_terms"):
        SolverSettings(node_terms="yes")
