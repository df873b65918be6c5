"""jax operations on the shared `hjreach.grid.Grid` (inside jitted solver code).

The numpy twins are `Grid.gradient` and `hjreach.interp.Interpolator`; tests hold the two
implementations of each to the same answer. Same out-of-domain policy as `hjreach.interp`: NaN
outside ``[lo, hi]`` on a non-periodic axis or for a NaN coordinate; periodic axes wrap.
"""

from __future__ import annotations

import functools
import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hjreach.errors import ConfigError
from hjreach.grid import Grid

Array = Any


def states(grid: Grid, dtype=jnp.float32, fill: int = 0) -> Array:
    """The nodes as a jnp array ``(*shape, ndim)`` built from broadcasts (fuses under jit).
    ``fill`` more slots past the innermost axis's last node (the solver's lane slots) hold
    copies of it, so a model is only evaluated in the domain."""
    out = []
    for i, (a, d, n) in enumerate(zip(grid.lo, grid.spacing, grid.shape)):
        c = a + d * jax.lax.iota(dtype, n)
        shape = [1] * grid.ndim
        shape[i] = n
        out.append(jnp.broadcast_to(c.reshape(shape), grid.shape))
    xs = jnp.stack(out, axis=-1)
    if not fill:
        return xs
    last = jax.lax.slice_in_dim(xs, grid.shape[-1] - 1, grid.shape[-1], axis=grid.ndim - 1)
    return jnp.concatenate([xs, jnp.concatenate([last] * fill, axis=grid.ndim - 1)], grid.ndim - 1)


def gridmap(fn, nd: int):
    """Map a per-point function of vectors (..., n) over the nd leading grid axes (nested vmap,
    no reshapes: XLA then folds the stacked vector components back into the fused loop)."""
    for _ in range(nd):
        fn = jax.vmap(fn)
    return fn


def gradient(grid: Grid, values: Array) -> Array:
    """Central-difference gradient at the nodes, shape ``(*shape, ndim)`` (`Grid.gradient`'s stencil)."""
    v = jnp.asarray(values)
    comps = []
    for i, (d, p) in enumerate(zip(grid.spacing, grid.periodic)):
        if p:
            g = (jnp.roll(v, -1, axis=i) - jnp.roll(v, 1, axis=i)) / (2 * d)
        else:
            g = jnp.gradient(v, d, axis=i)
        comps.append(g)
    return jnp.stack(comps, axis=-1)


def _inner_bounds(grid: Grid, dtype) -> tuple[np.ndarray, np.ndarray]:
    """``lo`` rounded up and ``hi`` rounded down to ``dtype``: a ``dtype`` query ``x`` satisfies
    ``lo_t <= x <= hi_t`` exactly when it lies in the float64 domain ``[lo, hi]`` (nearest
    rounding of the bounds would accept ``float32(hi)`` when it rounds up, outside the domain)."""
    dtype = np.dtype(dtype)
    lo, hi = np.asarray(grid.lo, np.float64), np.asarray(grid.hi, np.float64)
    lo_t, hi_t = lo.astype(dtype), hi.astype(dtype)
    lo_t = np.where(lo_t.astype(np.float64) < lo, np.nextafter(lo_t, dtype.type(np.inf)), lo_t)
    hi_t = np.where(hi_t.astype(np.float64) > hi, np.nextafter(hi_t, dtype.type(-np.inf)), hi_t)
    return lo_t.astype(dtype), hi_t.astype(dtype)


def inside(grid: Grid, xs: Array) -> np.ndarray:
    """Host-side (numpy float64) validity of concrete queries ``(N, ndim)``: in ``[lo, hi]`` on a
    non-periodic axis, finite on a periodic one, judged before any cast to float32."""
    x = np.asarray(xs, dtype=np.float64)
    per = np.asarray(grid.periodic)
    with np.errstate(invalid="ignore"):
        ok = np.where(per, np.isfinite(x), (x >= np.asarray(grid.lo)) & (x <= np.asarray(grid.hi)))
    return np.all(ok, axis=-1)


def _locate(grid: Grid, xs: Array, valid=None):
    """Cell index (lower corner), upper index, fractional weight and validity mask per query."""
    lo = jnp.asarray(grid.lo, dtype=xs.dtype)
    hi = jnp.asarray(grid.hi, dtype=xs.dtype)
    lo_in, hi_in = (jnp.asarray(b) for b in _inner_bounds(grid, xs.dtype))
    dx = jnp.asarray(grid.spacing, dtype=xs.dtype)
    per = np.asarray(grid.periodic)
    n = np.asarray(grid.shape)
    span = hi - lo
    xw = jnp.where(per, lo + jnp.mod(xs - lo, span), xs)
    pos = (xw - lo) / dx
    if valid is None:
        valid = jnp.all(jnp.where(per, jnp.isfinite(xs), (xs >= lo_in) & (xs <= hi_in)), axis=-1)
    # non-periodic: lower index in [0, n-2] so that x == hi uses the last cell with weight 1
    top = np.where(per, n - 1, n - 2)
    i0 = jnp.clip(jnp.floor(pos), 0, top).astype(jnp.int32)
    w = jnp.clip(pos - i0, 0.0, 1.0)
    i1 = jnp.where(per, (i0 + 1) % n, i0 + 1)
    return i0, i1, w, valid


def interpolate(grid: Grid, values: Array, xs: Array, valid: Array | None = None) -> Array:
    """Multilinear interpolation of ``values`` (``(*grid.shape, *extra)``) at ``xs`` ``(..., ndim)``.

    Concrete queries are judged inside/outside in float64 before they are cast to the values'
    dtype (`inside`); traced ones against the bounds rounded inwards. ``valid`` (flat, one per
    query) overrides both, for callers that judged the float64 queries before tracing.
    """
    values = jnp.asarray(values)
    if tuple(values.shape[: grid.ndim]) != grid.shape:
        raise ConfigError("values", f"expected leading shape {grid.shape}, got {values.shape}")
    if valid is None and not isinstance(xs, jax.core.Tracer):
        xs_np = np.asarray(xs)
        if xs_np.shape[-1:] == (grid.ndim,):
            valid = jnp.asarray(inside(grid, xs_np.reshape(-1, grid.ndim)))
    xs = jnp.asarray(xs, dtype=jnp.result_type(values.dtype, jnp.float32))
    if xs.shape[-1:] != (grid.ndim,):
        raise ConfigError("xs", f"expected states of shape (..., {grid.ndim}), got {xs.shape}")
    batch = xs.shape[:-1]
    xs2 = xs.reshape(-1, grid.ndim)
    i0, i1, w, valid = _locate(grid, xs2, valid)
    extra = values.shape[grid.ndim :]
    out = jnp.zeros((xs2.shape[0], *extra), dtype=values.dtype)
    for corner in itertools.product((0, 1), repeat=grid.ndim):
        idx = tuple(jnp.where(c, i1[:, k], i0[:, k]) for k, c in enumerate(corner))
        wt = functools.reduce(
            lambda a, b: a * b, [jnp.where(c, w[:, k], 1 - w[:, k]) for k, c in enumerate(corner)]
        )
        out = out + wt.reshape((-1,) + (1,) * len(extra)) * values[idx]
    nan = jnp.asarray(jnp.nan, dtype=out.dtype)
    out = jnp.where(valid.reshape((-1,) + (1,) * len(extra)), out, nan)
    return out.reshape(*batch, *extra)


def interpolate_gradient(grid: Grid, values: Array, xs: Array, valid: Array | None = None) -> Array:
    """`gradient` interpolated multilinearly at ``xs``; shape ``(..., ndim)``; NaN off the grid."""
    return interpolate(grid, gradient(grid, values), xs, valid)
