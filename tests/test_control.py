"""Optimal control extraction from a solved value function: signs, switching law, adversary."""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import pytest

from dynamics.analytic import DoubleIntegrator
from hjreach.grid import Grid
from hjreach.sets import Ball, Box
from hjreach.solver import SolverSettings, solve
from hjreach.solver.control import optimal_control_at, optimal_control_table
from hjreach.solver.system import AffineDynamics

F64 = SolverSettings(dtype="float64")


@dataclass(frozen=True)
class Shift(AffineDynamics):
    """xdot = u + d in 1-D (|u| <= 1, |d| <= 0.5), or xdot = u in 2-D with a ball."""

    n: int = 1
    control_mode: str = "min"
    disturbance_mode: str = "max"

    @property
    def control_set(self):
        return Box([-1.0], [1.0]) if self.n == 1 else Ball([0.0, 0.0], 1.0)

    @property
    def disturbance_set(self):
        return Box([-0.5], [0.5]) if self.n == 1 else None

    def drift(self, x):
        return 0 * x

    def control_matrix(self, x):
        return jnp.eye(self.n, dtype=x.dtype)

    def disturbance_matrix(self, x):
        return jnp.ones((1, 1), dtype=x.dtype)


@pytest.mark.parametrize("mode,expected_sign", [("min", -1.0), ("max", 1.0)])
def test_bang_bang_sign_follows_the_player_role(mode, expected_sign):
    g = Grid((-2.0,), (2.0,), (81,))
    x = g.coordinates[0]
    dyn = Shift(control_mode=mode, disturbance_mode="max" if mode == "min" else "min")
    V = solve(dyn, g, np.abs(x) - 0.5, [0.5], settings=F64).final
    table = optimal_control_table(dyn, g, V)
    assert table.shape == (81, 1)
    away = np.abs(x) > 0.1
    # reach ("min"): steer towards the target (u = -sign x); avoid ("max"): steer away
    np.testing.assert_array_equal(table[away, 0], expected_sign * np.sign(x[away]))
    np.testing.assert_array_equal(
        dyn.optimal_disturbance(jnp.array([1.0]), jnp.array([1.0])),
        [0.5 if mode == "min" else -0.5],
    )
    pts = np.array([[1.234], [-0.77], [2.5]])
    u = optimal_control_at(dyn, g, V, pts)
    np.testing.assert_array_equal(u[:2, 0], expected_sign * np.sign(pts[:2, 0]))
    assert np.isnan(u[2, 0])  # outside the domain: NaN, never a control


def test_ball_input_points_along_the_gradient():
    g = Grid((-2.0, -2.0), (2.0, 2.0), (41, 41))
    r = np.linalg.norm(g.states, axis=-1)
    dyn = Shift(n=2)
    V = solve(dyn, g, r - 0.5, [0.3], settings=F64).final
    pts = np.array([[1.0, 0.5], [-0.7, -1.1], [0.3, -1.6]])
    u = optimal_control_at(dyn, g, V, pts)
    expected = -pts / np.linalg.norm(pts, axis=-1, keepdims=True)
    np.testing.assert_allclose(u, expected, atol=2 * g.spacing[0])
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, atol=1e-9)


def test_double_integrator_switching_law_and_rollout_reaches_target():
    """Min-time to the origin region: u* = -sign(x + v|v|/2) away from the switching curve, and
    the extracted controller drives the state into the target within the horizon."""
    g = Grid((-2.0, -2.0), (2.0, 2.0), (81, 81))
    X = g.states
    l = np.linalg.norm(X, axis=-1) - 0.2
    V = solve(DoubleIntegrator(), g, l, [2.5], kind="brt", settings=F64).final
    sw = X[..., 0] + X[..., 1] * np.abs(X[..., 1]) / 2
    table = optimal_control_table(DoubleIntegrator(), g, V)[..., 0]
    check = (np.abs(sw) > 0.4) & (V > 0.05) & (np.max(np.abs(X), -1) < 1.6)
    assert check.sum() > 200
    agree = table[check] == -np.sign(sw[check])
    assert agree.mean() > 0.97, agree.mean()
    # closed-loop rollout from a reachable state (T_exact(1, 0) = 2 s) with the extracted control
    x, dt = np.array([1.0, 0.0]), 0.005
    for _ in range(int(2.4 / dt)):
        if np.linalg.norm(x) <= 0.2:
            break
        u = optimal_control_at(DoubleIntegrator(), g, V, x[None])[0, 0]
        x = x + dt * np.array([x[1], u])
    assert np.linalg.norm(x) <= 0.2 + 2 * dt
