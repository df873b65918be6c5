"""Ghost cells along one axis of an n-D array: periodic and extrapolating boundaries.

A boundary condition is ``pad(values, axis, width) -> padded`` with ``width`` ghost nodes added
on each side of ``axis`` (the stencils of `hjreach.solver.upwind` read them). Whole-array slices and
concatenations only, so XLA fuses the ghost cells into the stencil loop.

* `periodic`: ghost values wrap around (``v[-k] = v[n-k]``).
* `extrapolate`: linear extrapolation with the end slope, ``v[-k] = v[0] + k (v[0] - v[1])``.
* `constant`: zero-slope (Neumann) ghost cells, ``v[-k] = v[0]``. The only closure here that is
  monotone (every ghost value a non-negative combination of the values), so the scheme stays an
  L-infinity contraction up to the edge. On the double-integrator avoid tube (float32) the
  float32-float64 gap over ``steps * 2^-24 * max|V|`` is 0.73, 0.57, 0.37 at 101^2, 201^2, 401^2
  against 16, 16, 26 with `extrapolate_away`, whose negative weights
  (``v[-2] = 3 v[0] - 2 v[1]``) amplify the round-off of outflow edges. It is not a cure
  everywhere: on Air3D 51^3 the same ratio is 125 against 58, and the quad workspace BRTs lose
  their convergence order near the level (observed order -0.47 against 0.84,
  synth/quad10d/reach.py).
  It treats the state outside the domain as the edge state: use it when the sets of interest do
  not depend on what lies beyond the edge (the FaSTrack max-cost solves, where V then never
  exceeds the largest cost on the grid and stops creeping in from the edge). Ghost values keep
  the edge's sign, so no level set leaks in from outside. On the battery reach-avoid (float64,
  121 x 125) the reserve differs from its closed form by 2.1e-4 against 1.5e-4 with
  `extrapolate_away`.
* `extrapolate_away` (`SolverSettings`' default): ToolboxLS ``addGhostExtrapolate`` and
  hj_reachability's ``extrapolate_away_from_zero`` (both libraries' default): the end slope's
  magnitude, directed away from zero, ``v[-k] = v[0] + k sign(v[0]) |v[1] - v[0]|``; ghost
  values never change sign, so a level set never leaks in from outside the domain.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
from jax import lax

Array = Any
BoundaryCondition = Callable[[Array, int, int], Array]


def _ramp(k: int, axis: int, ndim: int, dtype) -> Array:
    shape = [1] * ndim
    shape[axis] = k
    return jnp.arange(1, k + 1, dtype=dtype).reshape(shape)


def periodic(v: Array, axis: int, width: int) -> Array:
    n = v.shape[axis]
    return jnp.concatenate(
        [lax.slice_in_dim(v, n - width, n, axis=axis), v, lax.slice_in_dim(v, 0, width, axis=axis)],
        axis=axis,
    )


def _extrap(v: Array, axis: int, width: int, mode: str) -> Array:
    n = v.shape[axis]
    v0 = lax.slice_in_dim(v, 0, 1, axis=axis)
    v1 = lax.slice_in_dim(v, 1, 2, axis=axis)
    vn = lax.slice_in_dim(v, n - 1, n, axis=axis)
    vm = lax.slice_in_dim(v, n - 2, n - 1, axis=axis)
    if mode == "away":
        s_lo = jnp.sign(v0) * jnp.abs(v1 - v0)
        s_hi = jnp.sign(vn) * jnp.abs(vn - vm)
    elif mode == "zero":
        # exactly zero (the values are finite), written as a product so that XLA:CPU keeps the
        # ghost layer in the stencil's fusion: the broadcast or repeated-slice forms of the same
        # ghost values made the stepping loop 3.6-8x slower (quad tracking 25 x 25 x 13 x 17,
        # ENO2 + RK2, 196 steps: 3.4 s and 6.9 s against 0.94 s)
        s_lo = 0.0 * (v0 - v1)
        s_hi = 0.0 * (vn - vm)
    else:
        s_lo = v0 - v1
        s_hi = vn - vm
    r = _ramp(width, axis, v.ndim, v.dtype)
    left = v0 + jnp.flip(r, axis=axis) * s_lo  # ghost -width .. -1
    right = vn + r * s_hi  # ghost n .. n+width-1
    return jnp.concatenate([left, v, right], axis=axis)


def extrapolate(v: Array, axis: int, width: int) -> Array:
    return _extrap(v, axis, width, "linear")


def extrapolate_away(v: Array, axis: int, width: int) -> Array:
    return _extrap(v, axis, width, "away")


def constant(v: Array, axis: int, width: int) -> Array:
    return _extrap(v, axis, width, "zero")


BOUNDARIES: dict[str, BoundaryCondition] = {
    "constant": constant,
    "extrapolate": extrapolate,
    "extrapolate_away": extrapolate_away,
}
