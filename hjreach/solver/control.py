"""Optimal control extraction from a solved value function.

The optimal control at a state is the argument that attains the Hamiltonian's optimum for the
value gradient there, ``u*(x) = argopt_u grad V(x) . G(x) u`` (`AffineDynamics.optimal_control`:
bang-bang on the sign of ``G^T grad V`` for a box, along ``G^T grad V`` for a ball), with the
control's role (``control_mode``) deciding min or max. Gradients are central differences on the
grid (`Grid.gradient`), interpolated multilinearly between nodes; outside the domain the gradient
is NaN and so is the control (callers must fall back to something safe).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hjreach.errors import ConfigError
from hjreach.grid import Grid
from hjreach.solver import grid_ops
from hjreach.solver.system import Dynamics

Array = Any


def _check(dynamics: Dynamics, grid: Grid, values: Array) -> np.ndarray:
    if not isinstance(dynamics, Dynamics):
        raise ConfigError(
            "dynamics", f"expected an hjreach Dynamics, got {type(dynamics).__name__}"
        )
    v = np.asarray(values)
    grid.check_values(v, "values")
    return v


def optimal_control_table(dynamics: Dynamics, grid: Grid, values: Array) -> np.ndarray:
    """``u*(x)`` at every node, shape ``(*grid.shape, m)`` (numpy, dtype of ``values``)."""
    v = _check(dynamics, grid, values)
    dtype = v.dtype if v.dtype in (np.float32, np.float64) else np.float32
    with jax.enable_x64(dtype == np.float64):
        out = _table(dynamics, grid, jnp.asarray(v, dtype))
        return np.asarray(out)


def _table_impl(dynamics, grid, v):
    p = grid_ops.gradient(grid, v)
    xs = grid_ops.states(grid, v.dtype)
    fn = dynamics.optimal_control
    for _ in range(grid.ndim):
        fn = jax.vmap(fn)
    return fn(xs, p)


_table = jax.jit(_table_impl, static_argnums=(0, 1))


def optimal_control_at(dynamics: Dynamics, grid: Grid, values: Array, xs: Array) -> np.ndarray:
    """``u*`` at states ``xs`` of shape ``(..., ndim)`` from the interpolated gradient of
    ``values``; shape ``(..., m)``; NaN rows outside the domain."""
    v = _check(dynamics, grid, values)
    dtype = v.dtype if v.dtype in (np.float32, np.float64) else np.float32
    xs_in = xs
    with jax.enable_x64(dtype == np.float64):
        xs = jnp.asarray(xs, dtype)
        if xs.shape[-1:] != (grid.ndim,):
            raise ConfigError("xs", f"expected states of shape (..., {grid.ndim}), got {xs.shape}")
        valid = jnp.asarray(
            grid_ops.inside(grid, np.asarray(xs_in, np.float64).reshape(-1, grid.ndim))
        )
        u = _at(dynamics, grid, jnp.asarray(v, dtype), xs.reshape(-1, grid.ndim), valid)
        return np.asarray(u.reshape(*xs.shape[:-1], u.shape[-1]))


def _at_impl(dynamics, grid, v, flat_x, valid):
    flat_p = grid_ops.interpolate_gradient(grid, v, flat_x, valid)
    u = jax.vmap(dynamics.optimal_control)(flat_x, flat_p)
    bad = jnp.any(jnp.isnan(flat_p), axis=-1, keepdims=True)
    return jnp.where(bad, jnp.nan, u)


_at = jax.jit(_at_impl, static_argnums=(0, 1))


def value_at(grid: Grid, values: Array, xs: Array) -> np.ndarray:
    """Interpolated value at ``xs`` (numpy; NaN outside the domain): `Grid.interpolate`."""
    return np.asarray(grid_ops.interpolate(grid, values, xs))


def gradient_at(grid: Grid, values: Array, xs: Array) -> np.ndarray:
    """Interpolated gradient at ``xs`` (numpy; NaN outside the domain): `Grid.interpolate_gradient`."""
    return np.asarray(grid_ops.interpolate_gradient(grid, values, xs))
