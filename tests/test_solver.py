"""Closed-form checks of the level-set solver: every tolerance is tied to the grid spacing.

Systems whose answers are known exactly:

* translation xdot = u (+ d): the set grows (control "min") or erodes (control "max") at the
  support function of the input set: |u| <= 1 moves the boundary by tau;
* advection on a periodic axis: V(x, tau) = l(x + c tau) (wraps);
* double integrator x' = v, v' = u, |u| <= 1, target {x <= 0}: T(x, v) = v + sqrt(v^2 + 2x);
* reach-avoid with |u| <= 1 inside a disk obstacle boundary: the steady state
  V = max(-r_target, |x| - r_free) (infinite horizon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from dynamics.analytic import DoubleIntegrator
from hjreach.errors import ConfigError, SolverError
from hjreach.grid import Grid
from hjreach.sets import Ball, Box
from hjreach.solver import SolverSettings, solve, solve_to_convergence, time_to_reach
from hjreach.solver.system import AffineDynamics, Dynamics

F64 = SolverSettings(dtype="float64")


@dataclass(frozen=True)
class Translation(AffineDynamics):
    """xdot = u + d in R^n, u in a box or ball of radius 1, |d| <= d_max (box)."""

    n: int = 1
    ball: bool = False
    d_max: float = 0.0
    control_mode: str = "min"
    disturbance_mode: str = "max"

    @property
    def control_set(self):
        return Ball([0.0] * self.n, 1.0) if self.ball else Box([-1.0] * self.n, [1.0] * self.n)

    @property
    def disturbance_set(self):
        return Box([-self.d_max] * self.n, [self.d_max] * self.n) if self.d_max else None

    def drift(self, x):
        return jnp.zeros_like(x)

    def control_matrix(self, x):
        return jnp.eye(self.n, dtype=x.dtype)

    def disturbance_matrix(self, x):
        return jnp.eye(self.n, dtype=x.dtype)


@dataclass(frozen=True)
class Advection(AffineDynamics):
    """xdot = c (no input: the control box is the single point {0})."""

    c: float = 1.0
    control_mode = "min"
    disturbance_mode = "max"
    control_set = Box([0.0], [0.0])

    def drift(self, x):
        return jnp.array([self.c]) + 0 * x

    def control_matrix(self, x):
        return jnp.zeros((1, 1), dtype=x.dtype)


def _zero_crossings(x, v):
    """Locations where v changes sign along a 1-D line (linear interpolation)."""
    s = np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))
    return np.array([x[i] - v[i] * (x[i + 1] - x[i]) / (v[i + 1] - v[i]) for i in s])


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["brs", "brt"])
@pytest.mark.parametrize("mode,radius,sign", [("min", 0.53, 1.0), ("max", 1.53, -1.0)])
def test_1d_translation_grows_or_erodes_by_tau(kind, mode, radius, sign):
    g = Grid((-3.0,), (3.0,), (121,))
    x = g.coordinates[0]
    l = np.abs(x) - radius
    sol = solve(Translation(control_mode=mode), g, l, [0.4, 1.0], kind=kind, settings=F64)
    dx = g.spacing[0]
    for tau, v in zip(sol.times, sol.values):
        r = radius + sign * tau if not (kind == "brt" and sign < 0) else radius
        np.testing.assert_allclose(np.sort(np.abs(_zero_crossings(x, v))), [r, r], atol=0.2 * dx)
    assert sol.values.shape == (2, 121) and sol.status == "ok"


def test_1d_disturbance_opposes_the_control():
    g = Grid((-3.0,), (3.0,), (121,))
    x = g.coordinates[0]
    sol = solve(Translation(d_max=0.5), g, np.abs(x) - 0.5, [1.0], kind="brt", settings=F64)
    r = np.abs(_zero_crossings(x, sol.final))
    np.testing.assert_allclose(r, [1.0, 1.0], atol=0.2 * g.spacing[0])  # grows by (1 - 0.5) tau


@pytest.mark.parametrize("ball", [False, True])
def test_2d_translation_ball_and_box_inputs(ball):
    g = Grid((-2.0, -2.0), (2.0, 2.0), (61, 61))
    X = g.states
    if ball:  # |u| <= 1: a disk of radius r grows into a disk of radius r + tau
        l, exact = np.linalg.norm(X, axis=-1) - 0.5, np.linalg.norm(X, axis=-1) - 1.2
    else:  # |u_i| <= 1: a square grows into a square (L-infinity distance)
        l, exact = np.max(np.abs(X), -1) - 0.5, np.max(np.abs(X), -1) - 1.2
    sol = solve(Translation(n=2, ball=ball), g, l, [0.7], kind="brt", settings=F64)
    band = np.abs(exact) < 0.3
    assert np.abs(sol.final - exact)[band].max() < 1.5 * g.spacing[0]
    # local Lax-Friedrichs dissipation agrees with the closed form as well
    sol_l = solve(
        Translation(n=2, ball=ball),
        g,
        l,
        [0.7],
        kind="brt",
        settings=SolverSettings(dtype="float64", dissipation="local"),
    )
    assert np.abs(sol_l.final - exact)[band].max() < 1.5 * g.spacing[0]


def test_periodic_advection_wraps_and_converges_under_refinement():
    errs = []
    for n in (32, 64):
        g = Grid((0.0,), (2 * math.pi,), (n,), (True,))
        x = g.coordinates[0]
        tau = 2.0  # travels about a third of the domain, through the periodic seam
        sol = solve(Advection(c=1.0), g, np.sin(x), [tau], kind="brs", settings=F64)
        errs.append(np.abs(sol.final - np.sin(x + tau)).max())
    assert errs[0] < g.spacing[0] ** 2 * 4  # WENO5 + RK3: far below the O(dx) level
    assert errs[1] < errs[0] / 4, errs  # at least second-order convergence


def _di_exact(X):
    x, v = X[..., 0], X[..., 1]
    return np.where(x <= 0, 0.0, v + np.sqrt(np.maximum(v * v + 2 * x, 0.0)))


def test_double_integrator_time_to_reach_matches_bang_bang_closed_form_and_refines():
    errs = []
    for n in (41, 81):
        g = Grid((-1.0, -2.0), (2.0, 2.0), (n, n))
        X = g.states
        T = time_to_reach(DoubleIntegrator(), g, X[..., 0], 2.0, settings=F64)
        exact = _di_exact(X)
        # compare where the optimal path stays inside the domain and T is well inside the horizon
        ok = (X[..., 1] ** 2 + 2 * np.maximum(X[..., 0], 0) <= 3.0) & (exact <= 1.7)
        assert np.all(np.isfinite(T[ok]))
        assert np.all(np.isinf(T[exact > 2.2]))
        err = np.abs(T - exact)[ok]
        assert err.max() < 0.5 * g.spacing[0], (n, err.max())
        errs.append(err.mean())
    assert errs[1] < errs[0] / 1.5, errs  # the mean error falls under refinement


def test_time_to_reach_2d_ball_and_consistency_with_the_tube():
    g = Grid((-2.0, -2.0), (2.0, 2.0), (51, 51))
    X = g.states
    l = np.linalg.norm(X, axis=-1) - 0.5
    T, sol = time_to_reach(
        Translation(n=2, ball=True), g, l, 1.0, settings=F64, return_solution=True
    )
    exact = np.maximum(np.linalg.norm(X, axis=-1) - 0.5, 0.0)
    inside = exact < 0.9
    assert np.abs(T - exact)[inside].max() < 0.5 * g.spacing[0]
    assert np.all(np.isinf(T[exact > 1.1]))
    assert np.all(T[l <= 0] == 0.0)
    # T <= tau  <=>  V(x, tau) <= 0 (the tube at the horizon)
    assert np.array_equal(T <= 1.0, sol.final <= 0)


def test_reach_avoid_1d_blocked_by_an_obstacle():
    g = Grid((-2.0,), (2.0,), (161,))
    x = g.coordinates[0]
    l = np.abs(x) - 0.25
    o = np.abs(x - 0.875) - 0.125  # obstacle [0.75, 1.0]
    sol = solve(Translation(), g, l, [1.2], kind="reach_avoid", obstacle=o, settings=F64)
    v, dx = sol.final, g.spacing[0]
    assert np.all(v[(x > -1.45 + dx) & (x < 0.75 - dx)] <= 0)  # reachable, left of the obstacle
    assert np.all(v[x < -1.45 - dx] > 0)  # too far within 1.2 s
    assert np.all(v[x > 0.75] > 0)  # inside or behind the obstacle


def test_infinite_horizon_converges_to_the_steady_state():
    # reach a disk of radius 0.25 while staying inside the disk of radius 1.5 (obstacle outside):
    # every free state reaches the target (|u| <= 1), so the tube settles at
    # V_inf(x) = max(-0.25, |x| - 1.5) once tau > 1.25 (the farthest free state's reach time).
    g = Grid((-2.0, -2.0), (2.0, 2.0), (41, 41))
    r = np.linalg.norm(g.states, axis=-1)
    sol = solve_to_convergence(
        Translation(n=2, ball=True),
        g,
        r - 0.25,
        kind="reach_avoid",
        obstacle=1.5 - r,
        tol=1e-3,
        max_time=10.0,
        interior_margin=3,
        settings=F64,
    )
    assert sol.converged is True and sol.status == "ok" and sol.residual < 1e-3
    assert 1.25 <= sol.times[-1] < 3.0
    exact = np.maximum(-0.25, r - 1.5)
    assert np.abs(sol.final - exact).max() < 0.5 * g.spacing[0]
    # the same problem stopped early does not claim convergence
    short = solve_to_convergence(
        Translation(n=2, ball=True),
        g,
        r - 0.25,
        kind="reach_avoid",
        obstacle=1.5 - r,
        tol=1e-3,
        max_time=0.5,
        settings=F64,
    )
    assert short.converged is False and short.status == "not_converged"
    assert short.times[-1] == pytest.approx(0.5)


def test_outputs_hit_the_requested_times_and_dtypes():
    g = Grid((-2.0,), (2.0,), (41,))
    x = g.coordinates[0]
    sol = solve(
        Translation(),
        g,
        np.abs(x) - 0.5,
        [0.0, 0.013, 0.5, 0.5, 0.77],
        settings=SolverSettings(dtype="float32"),
    )
    assert sol.values.dtype == np.float32
    np.testing.assert_array_equal(sol.times, [0.0, 0.013, 0.5, 0.5, 0.77])
    np.testing.assert_allclose(sol.values[0], np.abs(x) - 0.5, atol=1e-7)
    np.testing.assert_array_equal(sol.values[2], sol.values[3])
    for tau, v in zip(sol.times[1:], sol.values[1:]):
        np.testing.assert_allclose(
            np.abs(_zero_crossings(x, v)), 0.5 + tau, atol=0.2 * g.spacing[0]
        )
    assert solve(Translation(), g, np.abs(x) - 0.5, [0.5], settings=F64).values.dtype == np.float64
    # the default is float64: float32 round-off is amplified near non-periodic edges
    assert solve(Translation(), g, np.abs(x) - 0.5, [0.5]).values.dtype == np.float64


def test_escape_hatch_dynamics_with_its_own_hamiltonian():
    @dataclass(frozen=True)
    class Eikonal(Dynamics):
        speed: float = 1.0

        def hamiltonian(self, x, p):  # min_{|u|<=s} p.u
            return -self.speed * jnp.sqrt(jnp.sum(p * p))

        def partial_bounds(self, x):
            return jnp.full(x.shape, self.speed)

    g = Grid((-2.0, -2.0), (2.0, 2.0), (51, 51))
    r = np.linalg.norm(g.states, axis=-1)
    sol = solve(Eikonal(speed=0.5), g, r - 0.5, [1.0], kind="brt", settings=F64)
    band = np.abs(r - 1.0) < 0.3
    assert np.abs(sol.final - (r - 1.0))[band].max() < g.spacing[0]


def test_bad_inputs_are_refused_with_clear_errors():
    g = Grid((-1.0,), (1.0,), (21,))
    l = g.coordinates[0]
    with pytest.raises(ConfigError, match="kind"):
        solve(Translation(), g, l, [1.0], kind="tube")
    with pytest.raises(ConfigError, match="grid's shape"):
        solve(Translation(), g, np.zeros(5), [1.0])
    with pytest.raises(ConfigError, match="non-decreasing"):
        solve(Translation(), g, l, [1.0, 0.5])
    with pytest.raises(ConfigError, match=r"^l: must be finite everywhere \(1 non-finite"):
        solve(Translation(), g, np.concatenate([l[:-1], [np.nan]]), [1.0])
    with pytest.raises(ConfigError, match="horizons must be finite"):
        solve(Translation(), g, l, [0.5, np.nan])
    with pytest.raises(ConfigError, match="obstacle"):
        solve(Translation(), g, l, [1.0], kind="reach_avoid")
    with pytest.raises(ConfigError, match="scheme"):
        SolverSettings(scheme="weno7")
    with pytest.raises(ConfigError, match="expected hjreach.grid.Grid"):
        solve_to_convergence(Translation(), "grid", l)
    with pytest.raises(ConfigError, match="interior_margin"):
        solve_to_convergence(Translation(), g, l, interior_margin=11)
    with pytest.raises(ConfigError, match="horizon"):
        time_to_reach(Translation(), g, l, 0.0)

    @dataclass(frozen=True)
    class NoRole(AffineDynamics):
        control_set = Box([-1.0], [1.0])

        def drift(self, x):
            return 0 * x

        def control_matrix(self, x):
            return jnp.ones((1, 1))

    with pytest.raises(ConfigError, match="control_mode"):
        solve(NoRole(), g, l, [1.0])

    @dataclass(frozen=True)
    class Blows(Translation):
        def drift(self, x):
            return 1.0 / (x - x)  # NaN at every node

    with pytest.raises(SolverError):
        solve(Blows(), g, l, [0.1])


# ------------------------------------------------------------------------------------------------
# Review additions: avoid game, local Lax-Friedrichs, interior margin, x64 scoping, compile reuse.
@dataclass(frozen=True)
class DriftBox(AffineDynamics):
    """xdot = 1 + u + 0.25 x d, |u| <= 0.5, |d| <= 1: the drift dominates, so where the switching
    function keeps its sign the local dissipation bound |1 - 0.5| is far below the global 1.5."""

    control_mode: str = "min"
    disturbance_mode: str = "max"
    control_set = Box([-0.5], [0.5])
    disturbance_set = Box([-1.0], [1.0])

    def drift(self, x):
        return jnp.ones_like(x)

    def control_matrix(self, x):
        return jnp.ones((1, 1), dtype=x.dtype)

    def disturbance_matrix(self, x):
        return 0.25 * x.reshape(1, 1)


@pytest.mark.parametrize(
    "control_mode,disturbance_mode,d_max", [("min", "max", 0.5), ("max", "min", 1.5)]
)
def test_1d_both_player_roles_of_the_disturbance(control_mode, disturbance_mode, d_max):
    # reach game (u reaches, d resists, |d| <= 0.5) and avoid game (u avoids, d attacks with
    # |d| <= 1.5): either way the winner's margin is 0.5, so the tube radius is 0.5 + 0.5 tau.
    g = Grid((-3.0,), (3.0,), (121,))
    x = g.coordinates[0]
    dyn = Translation(control_mode=control_mode, disturbance_mode=disturbance_mode, d_max=d_max)
    sol = solve(dyn, g, np.abs(x) - 0.5, [0.6, 1.0], kind="brt", settings=F64)
    for tau, v in zip(sol.times, sol.values):
        np.testing.assert_allclose(
            np.abs(_zero_crossings(x, v)), 0.5 + 0.5 * tau, atol=0.2 * g.spacing[0]
        )


def test_local_lax_friedrichs_uses_the_nodes_own_gradient_box():
    # One forward-Euler step of the first-order scheme, computed by hand. l' = 1 + 0.6 x > 0, so
    # u* = -0.5 everywhere, and the local bound at interior nodes is
    # |1 - 0.5| + 0.25 |x| (d's switching function 0.25 x p changes sign only at x = 0).
    g = Grid((-1.0,), (1.0,), (41,))
    x = g.coordinates[0]
    dx = g.spacing[0]
    l = x + 0.3 * x**2
    common = {"dtype": "float64", "scheme": "upwind1", "integrator": "euler"}
    sol_g = solve(DriftBox(), g, l, [0.01], kind="brs", settings=SolverSettings(**common))
    sol_l = solve(
        DriftBox(),
        g,
        l,
        [0.01],
        kind="brs",
        settings=SolverSettings(dissipation="local_local", **common),
    )
    assert sol_l.dt == sol_g.dt == pytest.approx(0.75 * dx / 1.75)  # CFL from the global bound
    assert sol_l.steps == sol_g.steps == 1
    xi, pp, pm = x[1:-1], (l[2:] - l[1:-1]) / dx, (l[1:-1] - l[:-2]) / dx
    pavg = (pp + pm) / 2
    h = pavg - 0.5 * np.abs(pavg) + 0.25 * np.abs(xi * pavg)
    a_loc = 0.5 + 0.25 * np.abs(xi)
    a_glob = 1.5 + 0.25 * np.abs(xi)
    np.testing.assert_allclose(
        sol_l.final[1:-1], l[1:-1] + 0.01 * (h + a_loc * (pp - pm) / 2), atol=1e-12
    )
    np.testing.assert_allclose(
        sol_g.final[1:-1], l[1:-1] + 0.01 * (h + a_glob * (pp - pm) / 2), atol=1e-12
    )
    assert np.abs(sol_l.final - sol_g.final)[1:-1].max() > 1e-5  # the two really differ


def test_local_partial_bounds_bound_the_hamiltonian_slope_and_never_exceed_the_global_ones():
    import jax

    dyn = DriftBox()
    dH = jax.vmap(jax.grad(lambda x, p: dyn.hamiltonian(x, p), argnums=1), in_axes=(None, 0))
    with jax.enable_x64(True):
        for xv, lo, hi in [(0.7, 0.2, 0.9), (-0.4, -1.0, -0.1), (0.5, -0.3, 0.4), (0.0, 1.0, 2.0)]:
            x = jnp.array([xv])
            loc = float(dyn.local_partial_bounds(x, jnp.array([lo]), jnp.array([hi]))[0])
            glob = float(dyn.partial_bounds(x)[0])
            ps = jnp.linspace(lo, hi, 41)[:, None]
            slope = float(jnp.max(jnp.abs(dH(x, ps))))
            assert slope <= loc + 1e-12 <= glob + 2e-12, (xv, lo, hi, slope, loc, glob)
        # a gradient box that keeps the sign of both switching functions: the slope is attained
        x = jnp.array([0.7])
        loc = float(dyn.local_partial_bounds(x, jnp.array([0.2]), jnp.array([0.9]))[0])
        assert loc == pytest.approx(0.5 + 0.25 * 0.7)


@dataclass(frozen=True)
class EdgeAdvection(AffineDynamics):
    """xdot = 1 only within 0.08 of the ends of [-1, 1]; still in the interior."""

    control_mode = "min"
    disturbance_mode = "max"
    control_set = Box([0.0], [0.0])

    def drift(self, x):
        return jnp.where(jnp.abs(x) > 0.92, 1.0, 0.0).astype(x.dtype)

    def control_matrix(self, x):
        return jnp.zeros((1, 1), dtype=x.dtype)


def test_convergence_test_ignores_the_boundary_cells():
    # The two nodes at each end keep advecting extrapolated ghost values (never steady); every
    # other node has H = 0 exactly. interior_margin=3 must call it converged at the first check,
    # interior_margin=0 must not, and must say so.
    g = Grid((-1.0,), (1.0,), (41,))
    x = g.coordinates[0]
    l = x**2 - 0.25
    ok = solve_to_convergence(
        EdgeAdvection(),
        g,
        l,
        kind="brs",
        tol=1e-6,
        max_time=2.0,
        interior_margin=3,
        check_every=5,
        settings=F64,
    )
    assert ok.converged is True and ok.residual < 1e-12 and ok.steps == 5
    np.testing.assert_allclose(ok.final[3:-3], l[3:-3], atol=1e-13)
    assert np.abs(ok.final - l)[[0, 1, -2, -1]].max() > 1e-3
    bad = solve_to_convergence(
        EdgeAdvection(),
        g,
        l,
        kind="brs",
        tol=1e-6,
        max_time=0.5,
        interior_margin=0,
        check_every=5,
        settings=F64,
    )
    assert bad.converged is False and bad.status == "not_converged" and bad.residual > 1e-3
    assert bad.times[-1] == pytest.approx(0.5)


def test_float64_on_request_does_not_leak_x64_mode():
    import jax

    g = Grid((-1.0,), (1.0,), (21,))
    l = np.abs(g.coordinates[0]) - 0.3
    before = jax.config.jax_enable_x64
    sol = solve(Translation(), g, l, [0.2], settings=F64)
    T = time_to_reach(Translation(), g, l, 0.5, settings=F64)
    conv = solve_to_convergence(Translation(), g, l, kind="brt", max_time=0.2, settings=F64)
    assert sol.values.dtype == np.float64 and T.dtype == np.float64
    assert conv.final.dtype == np.float64
    assert jax.config.jax_enable_x64 == before
    assert jnp.asarray(1.0).dtype == (jnp.float64 if before else jnp.float32)
    # and a float32 solve under a globally enabled x64 leaves it enabled
    jax.config.update("jax_enable_x64", True)
    try:
        sol32 = solve(Translation(), g, l, [0.2], settings=SolverSettings(dtype="float32"))
        assert sol32.values.dtype == np.float32
        assert jax.config.jax_enable_x64 is True and jnp.asarray(1.0).dtype == jnp.float64
    finally:
        jax.config.update("jax_enable_x64", before)


_TRACES = {"hamiltonian": 0}


@dataclass(frozen=True)
class CountedTranslation(Translation):
    """Translation that counts how often its Hamiltonian is traced (i.e. compiled)."""

    def hamiltonian(self, x, p):
        _TRACES["hamiltonian"] += 1
        return super().hamiltonian(x, p)


def test_second_solve_of_the_same_shape_reuses_the_compiled_step():
    g = Grid((-1.0,), (1.0,), (33,))
    x = g.coordinates[0]
    solve(CountedTranslation(), g, np.abs(x) - 0.3, [0.2])
    first = _TRACES["hamiltonian"]
    assert first > 0
    # new data, new horizons, a new (equal) model instance and grid object: no new trace
    solve(CountedTranslation(), Grid((-1.0,), (1.0,), (33,)), np.abs(x) - 0.5, [0.1, 0.3, 0.4])
    assert _TRACES["hamiltonian"] == first
    # another problem shape does compile again
    solve(CountedTranslation(), Grid((-1.0,), (1.0,), (35,)), np.linspace(-1, 1, 35), [0.2])
    assert _TRACES["hamiltonian"] > first


@pytest.mark.parametrize(
    "integrator,order,ratio", [("euler", 1, 1.8), ("rk2", 2, 3.5), ("rk3", 3, 5.0)]
)
def test_time_integrators_reach_their_order_in_a_solve(integrator, order, ratio):
    # periodic advection V(x, tau) = sin(x + tau) on 128 nodes: WENO5's spatial error (~1e-8) is
    # below the temporal one, so halving the Courant number divides the error by ~2^order
    # (RK3 measured 5.9: the WENO5 error starts to show at cfl 0.25).
    g = Grid((0.0,), (2 * math.pi,), (128,), (True,))
    x = g.coordinates[0]
    errs = []
    for cfl in (0.5, 0.25):
        sol = solve(
            Advection(c=1.0),
            g,
            np.sin(x),
            [1.0],
            kind="brs",
            settings=SolverSettings(dtype="float64", integrator=integrator, cfl=cfl),
        )
        errs.append(np.abs(sol.final - np.sin(x + 1.0)).max())
    assert errs[0] < (0.5 * g.spacing[0]) ** order, errs  # dt = cfl dx: error ~ dt^order
    assert errs[0] / errs[1] > ratio, errs


@pytest.mark.parametrize("scheme,ratio", [("upwind1", 1.8), ("eno2", 3.2), ("weno5", 12.0)])
def test_spatial_schemes_converge_at_their_order_in_a_solve(scheme, ratio):
    errs, dxs = [], []
    for n in (32, 64):
        g = Grid((0.0,), (2 * math.pi,), (n,), (True,))
        x = g.coordinates[0]
        sol = solve(
            Advection(c=1.0),
            g,
            np.sin(x),
            [1.0],
            kind="brs",
            settings=SolverSettings(dtype="float64", scheme=scheme, cfl=0.3),
        )
        errs.append(np.abs(sol.final - np.sin(x + 1.0)).max())
        dxs.append(g.spacing[0])
    assert errs[0] < dxs[0], errs  # at worst first order in dx
    assert errs[0] / errs[1] > ratio, errs  # halving dx: /2, /4 (ENO2 ~3.7), /32 (WENO5 ~20)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_time_to_reach_matches_the_tube_at_intermediate_horizons(dtype):
    # R(phi, t) = {T > t} must be readable for any t <= horizon without another solve: compare
    # {T <= t} with {V_brt(., t) <= 0} from separate solves (whose step schedules differ).
    g = Grid((-2.0, -2.0), (2.0, 2.0), (51, 51))
    l = np.linalg.norm(g.states, axis=-1) - 0.5
    st = SolverSettings(dtype=dtype)
    T = time_to_reach(Translation(n=2, ball=True), g, l, 1.0, settings=st)
    sol = solve(Translation(n=2, ball=True), g, l, [0.3, 0.61, 1.0], settings=st)
    for t, v in zip(sol.times, sol.values):
        mismatch = (T <= t) != (v <= 0)
        assert np.all(np.abs(v[mismatch]) < 0.05 * g.spacing[0]), (t, mismatch.sum())
        assert (v <= 0).sum() > 20


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_persistent_compilation_cache_is_reused_across_processes(tmp_path):
    # What the CLI does (hjreach.cli calls enable_compilation_cache): the first process writes the
    # compiled time loop to the cache, a second process with the same problem shape reuses that
    # entry (same key, so no new one is written).
    import os
    import subprocess
    import sys

    script = (
        "import sys, numpy as np\n"
        "from hjreach.solver import enable_compilation_cache, solve\n"
        "enable_compilation_cache(sys.argv[1])\n"
        "from dynamics.analytic import DoubleIntegrator\n"
        "from hjreach.grid import Grid\n"
        "g = Grid((-2.0, -2.0), (2.0, 2.0), (41, 41))\n"
        "solve(DoubleIntegrator(), g, np.linalg.norm(g.states, axis=-1) - 0.5, [0.5])\n"
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    entries = []
    for _ in range(2):
        subprocess.run(
            [sys.executable, "-c", script, str(tmp_path)],
            check=True,
            env=env,
            cwd=Path(__file__).resolve().parents[1],
            timeout=300,
        )
        entries.append(sorted(p.name for p in tmp_path.iterdir() if "advance" in p.name))
    assert len(entries[0]) == 1, entries
    assert entries[1] == entries[0]
