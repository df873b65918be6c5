"""Numerics that must not fail silently: each case once returned status "ok" with a
wrong answer; now it is an error or the right answer. Plus float32 drift under refinement and
the convergence of the uncapped FaSTrack max-cost solve (slow)."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hjreach.errors import ConfigError
from hjreach.grid import Grid
from hjreach.sets import Box
from hjreach.solver import SolverSettings, grid_ops, solve, solve_to_convergence
from hjreach.solver.system import AffineDynamics, Dynamics

F64 = SolverSettings(dtype="float64")


@dataclass(frozen=True)
class Slow(AffineDynamics):
    """x' = u, |u| <= u_max (a 1-D translation)."""

    u_max: float = 1.0
    control_mode = "min"
    disturbance_mode = "max"

    @property
    def control_set(self):
        return Box([-self.u_max], [self.u_max])

    def drift(self, x):
        return jnp.zeros_like(x)

    def control_matrix(self, x):
        return jnp.ones((1, 1), dtype=x.dtype)


@dataclass(frozen=True)
class Eikonal(Dynamics):
    """H = -s |p| (x' = u, |u| <= s, reaching); ``bound`` is what the model claims for |dH/dp|."""

    s: float = 1.0
    bound: float = 1.0
    scalar: bool = False

    def hamiltonian(self, x, p):
        return -self.s * jnp.sqrt(jnp.sum(p * p))

    def partial_bounds(self, x):
        if self.scalar:
            return jnp.asarray(self.bound, x.dtype)
        return jnp.full_like(x, self.bound)


def _grid1():
    return Grid((-1.0,), (1.0,), (41,))


def test_step_count_past_int32_is_refused_not_wrapped():
    g = _grid1()
    l = np.abs(g.coordinates[0]) - 0.5
    with pytest.raises(ConfigError, match=r"times: needs .* CFL steps"):
        solve(Slow(), g, l, [1e9])
    with pytest.raises(ConfigError, match=r"max_time: needs .* CFL steps"):
        solve_to_convergence(Slow(), g, l, max_time=1e9)
    # far below int32 the count is exact (host float64 schedule): 4000 full CFL steps
    sol = solve(Slow(), g, l, [4000 * 0.75 * g.spacing[0]], settings=F64)
    assert sol.steps == 4000 and np.all(sol.final <= 0)


def test_dynamics_base_class_bounds_are_shape_checked_and_verified():
    g = Grid((-1.0, -1.0), (1.0, 1.0), (21, 21))
    l = np.linalg.norm(g.states, axis=-1) - 0.5
    with pytest.raises(ConfigError, match=r"Eikonal.partial_bounds: must return shape \(2,\)"):
        solve(Eikonal(scalar=True), g, l, [0.3])
    with pytest.raises(ConfigError, match=r"Eikonal.partial_bounds: understates \|dH/dp_0\|"):
        solve(Eikonal(bound=0.1), g, l, [0.3])  # 10x too small
    with pytest.raises(ConfigError, match="understates"):
        solve(Eikonal(bound=0.0), g, l, [0.3])  # all zero: once a 3e307 s step
    # true bounds: the disk grows by tau
    sol = solve(Eikonal(), g, l, [0.3], settings=F64)
    r = np.linalg.norm(g.states, axis=-1)
    band = np.abs(r - 0.8) < 0.2
    assert np.abs(sol.final - (r - 0.8))[band].max() < g.spacing[0]


def test_zero_hamiltonian_gives_the_constant_solution_with_a_finite_step():
    g = _grid1()
    l = np.abs(g.coordinates[0]) - 0.5
    sol = solve(Eikonal(s=0.0, bound=0.0), g, l, [0.5, 2.0], settings=F64)
    assert np.isfinite(sol.dt) and sol.dt <= 2.0 and sol.status == "ok"
    np.testing.assert_allclose(sol.values[-1], l, atol=1e-15)  # RK3 combination round-off only


def test_convergence_rate_test_scales_with_the_problem():
    # x' = u, |u| <= 1e-4: the reach tube grows at 1e-4 m/s for ever; the absolute rate
    # (1e-4 < tol = 1e-3) once reported converged with 7 % of a set that is everything.
    g = _grid1()
    l = np.abs(g.coordinates[0]) - 0.5
    sol = solve_to_convergence(Slow(u_max=1e-4), g, l, kind="brt", max_time=1.0, settings=F64)
    assert sol.converged is False and sol.status == "not_converged"
    assert sol.residual == pytest.approx(1e-4, rel=0.05)
    # a problem that does reach a steady state still converges (reach-avoid in a box)
    ok = solve_to_convergence(
        Slow(),
        g,
        l,
        kind="reach_avoid",
        obstacle=0.9 - np.abs(g.coordinates[0]),
        max_time=20.0,
        settings=F64,
    )
    assert ok.converged is True and ok.times[-1] < 20.0


@dataclass(frozen=True)
class Blows(Slow):
    def drift(self, x):
        return 1.0 / (x - x)  # NaN at every node: the CFL step is NaN


def test_throw_false_covers_a_nan_cfl_step():
    g = _grid1()
    l = np.abs(g.coordinates[0]) - 0.5
    sol = solve(Blows(), g, l, [0.1, 0.2], throw=False)
    assert sol.status == "nan" and sol.values.shape == (2, 41) and np.all(np.isnan(sol.values))
    conv = solve_to_convergence(Blows(), g, l, throw=False)
    assert conv.status == "nan" and conv.converged is False


def test_boolean_target_is_refused():
    g = _grid1()
    mask = np.abs(g.coordinates[0]) < 0.5
    with pytest.raises(ConfigError, match="^l: is a boolean array"):
        solve(Slow(), g, mask, [0.1])
    with pytest.raises(ConfigError, match="^obstacle: is a boolean array"):
        solve(Slow(), g, mask - 0.5, [0.1], kind="reach_avoid", obstacle=~mask)


def test_float32_interpolation_refuses_queries_just_outside_the_domain():
    g = Grid((0.0,), (0.1,), (11,))  # float32(0.1) = 0.10000000149 > 0.1
    v = np.linspace(0.0, 1.0, 11).astype(np.float32)
    outside = [[np.float32(0.1)], [0.1 + 5e-9], [-1e-9]]
    assert np.all(np.isnan(grid_ops.interpolate(g, v, np.array(outside))))
    inside = np.array([[0.1], [0.0], [0.05]])
    np.testing.assert_allclose(grid_ops.interpolate(g, v, inside), [1.0, 0.0, 0.5], atol=1e-6)
    # traced queries (inside jit) are judged against the bounds rounded inwards
    f = jax.jit(lambda x: grid_ops.interpolate(g, jnp.asarray(v), x))
    got = np.asarray(f(jnp.asarray([[np.float32(0.1)], [np.float32(0.05)]], jnp.float32)))
    assert np.isnan(got[0]) and got[1] == pytest.approx(0.5, abs=1e-6)


@dataclass(frozen=True)
class DriftBox(AffineDynamics):
    """x' = 1 + u + 0.25 x d, |u| <= 0.5, |d| <= 1."""

    control_mode = "min"
    disturbance_mode = "max"
    control_set = Box([-0.5], [0.5])
    disturbance_set = Box([-1.0], [1.0])

    def drift(self, x):
        return jnp.ones_like(x)

    def control_matrix(self, x):
        return jnp.ones((1, 1), dtype=x.dtype)

    def disturbance_matrix(self, x):
        return 0.25 * x.reshape(1, 1)


def test_local_lax_friedrichs_uses_the_grids_gradient_box_and_local_local_the_nodes():
    # l = x^2: the gradient changes sign on the grid, so over the grid's gradient box u's
    # switching function takes both signs and LLF's bound is GLF's (1.5 + 0.25|x|) at every node;
    # LLLF fixes u at nodes away from 0 (bound 0.5 + 0.25|x|) and differs.
    g = Grid((-1.0,), (1.0,), (41,))
    x = g.coordinates[0]
    # linear ghost cells: zero-slope ghosts would put a zero gradient in every box
    common = {
        "dtype": "float64",
        "scheme": "upwind1",
        "integrator": "euler",
        "boundary": "extrapolate",
    }
    runs = {
        d: solve(
            DriftBox(),
            g,
            x**2,
            [0.01],
            kind="brs",
            settings=SolverSettings(dissipation=d, **common),
        ).final
        for d in ("global", "local", "local_local")
    }
    np.testing.assert_allclose(runs["local"], runs["global"], atol=1e-14)
    assert np.abs(runs["local_local"] - runs["global"])[1:-1].max() > 1e-4
    # l = x + 0.3 x^2: the gradient is > 0 on the whole grid, so LLF fixes u as well
    l = x + 0.3 * x**2
    a, b = (
        solve(
            DriftBox(), g, l, [0.01], kind="brs", settings=SolverSettings(dissipation=d, **common)
        ).final
        for d in ("local", "local_local")
    )
    np.testing.assert_allclose(a, b, atol=1e-14)


# ------------------------------------------------------------------------------------------------
# float32 drift under refinement: double-integrator avoid tube, failure |p| >= 1, T = 3
@dataclass(frozen=True)
class AvoidDI(AffineDynamics):
    """p' = v, v' = u, |u| <= 1; the control keeps away from the failure set."""

    control_mode = "max"
    disturbance_mode = "min"
    control_set = Box([-1.0], [1.0])

    def drift(self, x):
        return jnp.array([x[1], 0.0 * x[0]])

    def control_matrix(self, x):
        return jnp.array([[0.0], [1.0]], dtype=x.dtype)


def _normalized_gap(n: int, boundary: str) -> tuple[float, np.ndarray]:
    """(gap / (steps 2^-24 max|V|), float64 V) of the float32 solve with ``boundary``."""
    g = Grid((-2.0, -2.0), (2.0, 2.0), (n, n))
    l = 1.0 - np.abs(g.states[..., 0])
    s32, s64 = (
        solve(AvoidDI(), g, l, [3.0], settings=SolverSettings(dtype=d, boundary=boundary))
        for d in ("float32", "float64")
    )
    v64 = s64.final
    gap = np.abs(s32.final.astype(np.float64) - v64).max()
    return gap / (s32.steps * 2.0**-24 * np.abs(v64).max()), v64


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_float32_gap_does_not_grow_under_refinement_with_the_monotone_boundary():
    # the gap over what a stable scheme accumulates (steps * 2^-24 * max|V|) stays below 2 and
    # does not grow on three refinements with zero-slope ghost cells (measured 1.30, 0.73, 0.57;
    # with extrapolate_away 16, 16, 26 at 101^2, 201^2, 401^2). It is not a cure everywhere
    # (Air3D, the quad workspace BRTs: benchmarks/README.md), so the default is float64 and
    # float32 is asked for: the default solve's answer is the float64 one.
    runs = {n: _normalized_gap(n, "constant") for n in (51, 101, 201)}
    norms = [runs[n][0] for n in (51, 101, 201)]
    assert max(norms) < 2.0, norms
    assert norms[2] <= norms[0], norms
    # the avoid set is the one of ToolboxLS's and hj_reachability's closure (float64, 101^2)
    _, b = _normalized_gap(101, "extrapolate_away")
    assert np.array_equal(runs[101][1] <= 0, b <= 0)
    g = Grid((-2.0, -2.0), (2.0, 2.0), (101, 101))
    default = solve(AvoidDI(), g, 1.0 - np.abs(g.states[..., 0]), [3.0])
    assert default.settings.dtype == "float64"
    np.testing.assert_array_equal(default.final, b)


# ------------------------------------------------------------------------------------------------
def _quad_x(shape):
    from synth.quad10d.config import make_config, models
    from synth.quad10d.tracking import tracking_grid

    cfg = make_config(delta=0.1, resolution="default", params=None, ac_period=0.01, sc_period=0.01)
    return models(cfg.p)[0], tracking_grid(cfg.p, shape), cfg.p


def test_tracking_solve_cut_off_by_the_safeguard_is_refused():
    # the synthesis must not turn a still-rising max-cost value into a TEB: max_time is only a
    # safeguard and a cut-off solve is an error that names it
    from hjreach.errors import SolverError
    from synth.quad10d.tracking import _max_cost, _require_converged

    model, g, p = _quad_x((9, 9, 5, 7))
    sol = _max_cost(model, g, dict(p, track_max_time=0.3), "eno2", False)
    assert sol.converged is False and sol.final.max() <= p["track_x_range"] ** 2 * (1 + 1e-5)
    with pytest.raises(SolverError, match="track_max_time"):
        _require_converged({"ref_xy": sol}, p)


@pytest.mark.slow
def test_uncapped_fastrack_max_cost_converges_with_the_monotone_boundary():
    # quad x-subsystem relative to the double-integrator reference, cost x_r^2 uncapped, 21^4,
    # through the synthesis' own solve (synth.quad10d.tracking._max_cost(capped=False): zero-slope
    # ghost cells, tol + rtol test, max_time a 30 s safeguard): with extrapolate_away the ghost
    # cells keep raising V at the x edges and the creep never stops (not converged by tau = 60 s);
    # with the zero-slope closure V <= max cost on the grid and it converges under the interior
    # test (measured: tau = 4.67 s, sqrt(c) = 0.835 m over the take-over set, 29 s under load).
    import math

    from synth.quad10d.tracking import _max_cost, handover_level

    model, g, p = _quad_x((21, 21, 21, 21))
    sol = _max_cost(model, g, dict(p, track_max_time=30.0), "eno2", False, capped=False)
    assert sol.converged is True and sol.times[-1] < 15.0
    assert sol.settings.boundary == "constant"
    # bounded by the max cost, and reaching it: the cost is not capped
    assert p["track_x_range"] ** 2 * 0.99 < sol.final.max() <= p["track_x_range"] ** 2 * (1 + 1e-5)
    from synth.quad10d.config import handover_set

    c, _ = handover_level(g, sol.final.astype(float), handover_set(p))
    assert 0.75 < math.sqrt(c) < 1.0


def _shipped_teb(shape, horizon=None):
    """The TEB `synth.quad10d.tracking.solve_tracking` ships from one tracking table (x/y for a
    4-axis grid, z for a 2-axis one), solved to its stop or to ``horizon`` (s); and c."""
    from synth.quad10d.config import make_config, models, teb_from_level
    from synth.quad10d.tracking import _max_cost, max_cost_problem, table_levels, tracking_grid

    p = make_config(delta=0.1, resolution="default", params=None, ac_period=0.01, sc_period=0.01).p
    g = tracking_grid(p, shape)
    model = models(p)[1 if len(shape) == 2 else 0]
    if horizon is None:
        sol = _max_cost(model, g, p, "eno2", False)
        assert sol.converged
    else:
        l, settings = max_cost_problem(g, "eno2")
        sol = solve(model, g, l, [horizon], kind="max_cost", settings=settings, cost=l)
    lev = table_levels(model, g, sol.final, p, 0.01)
    return teb_from_level(lev.smooth, lev.hold, p["teb_hold_factor"]), lev.c


@pytest.mark.slow
def test_default_vertical_teb_is_within_5_percent_above_a_much_finer_grids():
    # issue 11: the default preset's vertical tracking grid ships a TEB no smaller than, and
    # within 5 % of, the grid-converged figure (0.796-0.802 m, benchmarks/README.md); a 4x finer
    # grid (641^2, 0.799 m) stands for it here. The old default 81^2 shipped 1.051 m (31 % above)
    from synth.quad10d.config import make_config

    shape = make_config(
        delta=0.1, resolution="default", params=None, ac_period=0.01, sc_period=0.01
    ).preset["track_z"]
    shipped, _ = _shipped_teb(shape)
    fine, _ = _shipped_teb((641, 641))
    assert fine <= shipped <= 1.05 * fine, (shape, shipped, fine)


@pytest.mark.slow
def test_tracking_level_error_is_in_the_velocity_and_rate_spacings():
    # why the default x/y tracking grid gives v and omega twice the nodes of x and theta: from
    # 17x17x9x11 (tau = 3 s), doubling v and omega lowers c (its discretization error, c falls
    # under refinement) far more than doubling x and theta, which also halves the CFL step
    # (measured sqrt(c) 0.954 -> 0.806 m against 0.936 m)
    _, base = _shipped_teb((17, 17, 9, 11), horizon=3.0)
    _, v_omega = _shipped_teb((17, 33, 9, 21), horizon=3.0)
    _, x_theta = _shipped_teb((33, 17, 17, 11), horizon=3.0)
    assert v_omega < x_theta < base
    assert base - v_omega > 4.0 * (base - x_theta), (base, v_omega, x_theta)
