"""Cartesian grids with uniform spacing per axis, periodic axes, and multilinear interpolation.

Convention (shared with the artifact and the runtime lookup; do not change): axis ``i`` has
``lo[i]``, ``hi[i]``, ``n[i]`` points and a periodic flag.

* non-periodic: ``dx = (hi - lo) / (n - 1)``, nodes ``lo + j dx`` for ``j = 0 .. n-1`` (both ends);
* periodic: ``dx = (hi - lo) / n``, nodes ``lo + j dx`` for ``j < n`` (``hi`` is identified with
  ``lo``, so the endpoint is excluded).

Value arrays are C-ordered with axis order = state order, shape ``tuple(n)``.

Out-of-domain policy of `Grid.interpolate` and `Grid.interpolate_gradient`: a query whose
coordinate on a non-periodic axis lies outside ``[lo, hi]`` (or is NaN) returns NaN; periodic
coordinates are wrapped into ``[lo, hi)`` first. Callers that decide safety must treat NaN as
unsafe (the runtime does).
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hjreach.errors import ConfigError

Array = Any


@dataclass(frozen=True)
class Grid:
    """A box grid: ``Grid(lo, hi, shape, periodic=None)`` (``periodic`` defaults to all False).

    Hashable (tuples only), so it can be a static argument of ``jax.jit``.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...] | None = None

    def __post_init__(self):
        lo = tuple(float(v) for v in np.atleast_1d(self.lo))
        hi = tuple(float(v) for v in np.atleast_1d(self.hi))
        shape = tuple(int(v) for v in np.atleast_1d(self.shape))
        per = (False,) * len(shape) if self.periodic is None else tuple(
            bool(v) for v in np.atleast_1d(self.periodic))
        if not (len(lo) == len(hi) == len(shape) == len(per)):
            raise ConfigError("Grid", f"lo ({len(lo)}), hi ({len(hi)}), shape ({len(shape)}) and "
                              f"periodic ({len(per)}) must have one entry per axis")
        for i, (a, b, n, p) in enumerate(zip(lo, hi, shape, per)):
            if not (np.isfinite(a) and np.isfinite(b) and b > a):
                raise ConfigError(f"Grid axis {i}", f"need finite lo < hi, got lo={a}, hi={b}")
            if n < (3 if p else 2):
                raise ConfigError(f"Grid axis {i}", f"need at least {3 if p else 2} points, got {n}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "periodic", per)

    # --- geometry ------------------------------------------------------------------------------
    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def spacing(self) -> tuple[float, ...]:
        """``dx`` per axis (see the module docstring for periodic axes)."""
        return tuple((b - a) / (n if p else n - 1)
                     for a, b, n, p in zip(self.lo, self.hi, self.shape, self.periodic))

    @property
    def coordinates(self) -> tuple[np.ndarray, ...]:
        """Node coordinates per axis (float64 numpy arrays)."""
        return tuple(a + d * np.arange(n, dtype=np.float64)
                     for a, d, n in zip(self.lo, self.spacing, self.shape))

    @property
    def states(self) -> np.ndarray:
        """All nodes, shape ``(*shape, ndim)`` (float64 numpy)."""
        return np.stack(np.meshgrid(*self.coordinates, indexing="ij"), axis=-1)

    def states_jnp(self, dtype=jnp.float32) -> Array:
        """The nodes as a jnp array ``(*shape, ndim)`` built from broadcasts (fuses under jit)."""
        out = []
        for i, (a, d, n) in enumerate(zip(self.lo, self.spacing, self.shape)):
            c = a + d * jax.lax.iota(dtype, n)
            shape = [1] * self.ndim
            shape[i] = n
            out.append(jnp.broadcast_to(c.reshape(shape), self.shape))
        return jnp.stack(out, axis=-1)

    def cell_diagonal(self) -> float:
        """Length of a cell's diagonal, ``sqrt(sum dx_i^2)`` (for interpolation error bounds)."""
        return float(np.sqrt(np.sum(np.square(self.spacing))))

    def to_dict(self) -> dict:
        return {"lo": list(self.lo), "hi": list(self.hi), "shape": list(self.shape),
                "periodic": list(self.periodic)}

    def check_values(self, values: Any, name: str = "values") -> None:
        """Raise ConfigError unless ``values`` has this grid's shape."""
        shp = tuple(np.shape(values))
        if shp != self.shape:
            raise ConfigError(name, f"expected an array of the grid's shape {self.shape}, got {shp}")

    # --- derivatives on the grid ----------------------------------------------------------------
    def gradient(self, values: Array) -> Array:
        """Central-difference gradient at the nodes, shape ``(*shape, ndim)``.

        Periodic axes wrap; non-periodic axes use one-sided differences at the two ends
        (second order in the interior, first order at the ends).
        """
        v = jnp.asarray(values)
        comps = []
        for i, (d, p) in enumerate(zip(self.spacing, self.periodic)):
            if p:
                g = (jnp.roll(v, -1, axis=i) - jnp.roll(v, 1, axis=i)) / (2 * d)
            else:
                g = jnp.gradient(v, d, axis=i)
            comps.append(g)
        return jnp.stack(comps, axis=-1)

    # --- interpolation ----------------------------------------------------------------------------
    def _locate(self, xs: Array):
        """Cell index (lower corner), fractional weight and validity mask for each query."""
        xs = jnp.asarray(xs)
        lo = jnp.asarray(self.lo, dtype=xs.dtype)
        hi = jnp.asarray(self.hi, dtype=xs.dtype)
        dx = jnp.asarray(self.spacing, dtype=xs.dtype)
        per = np.asarray(self.periodic)
        n = np.asarray(self.shape)
        span = hi - lo
        xw = jnp.where(per, lo + jnp.mod(xs - lo, span), xs)
        pos = (xw - lo) / dx
        valid = jnp.all(jnp.where(per, jnp.isfinite(xs), (xs >= lo) & (xs <= hi)), axis=-1)
        # non-periodic: lower index in [0, n-2] so that x == hi uses the last cell with weight 1
        top = np.where(per, n - 1, n - 2)
        i0 = jnp.clip(jnp.floor(pos), 0, top).astype(jnp.int32)
        w = jnp.clip(pos - i0, 0.0, 1.0)
        i1 = jnp.where(per, (i0 + 1) % n, i0 + 1)
        return i0, i1, w, valid

    def interpolate(self, values: Array, xs: Array) -> Array:
        """Multilinear interpolation of ``values`` at states ``xs`` of shape ``(..., ndim)``.

        ``values`` has shape ``(*grid.shape, *extra)`` (e.g. a control table ``(*shape, m)``);
        the result has shape ``(..., *extra)``. Outside the domain on a non-periodic axis (or a NaN
        coordinate) the result is NaN: see the module docstring. Returns a jax array.
        """
        values = jnp.asarray(values)
        if tuple(values.shape[: self.ndim]) != self.shape:
            raise ConfigError("values", f"expected leading shape {self.shape}, got {values.shape}")
        xs = jnp.asarray(xs, dtype=jnp.result_type(values.dtype, jnp.float32))
        if xs.shape[-1:] != (self.ndim,):
            raise ConfigError("xs", f"expected states of shape (..., {self.ndim}), got {xs.shape}")
        batch = xs.shape[:-1]
        xs2 = xs.reshape(-1, self.ndim)
        i0, i1, w, valid = self._locate(xs2)
        extra = values.shape[self.ndim:]
        out = jnp.zeros((xs2.shape[0], *extra), dtype=values.dtype)
        for corner in itertools.product((0, 1), repeat=self.ndim):
            idx = tuple(jnp.where(c, i1[:, k], i0[:, k]) for k, c in enumerate(corner))
            wt = functools.reduce(lambda a, b: a * b,
                                  [jnp.where(c, w[:, k], 1 - w[:, k]) for k, c in enumerate(corner)])
            out = out + wt.reshape((-1,) + (1,) * len(extra)) * values[idx]
        nan = jnp.asarray(jnp.nan, dtype=out.dtype)
        out = jnp.where(valid.reshape((-1,) + (1,) * len(extra)), out, nan)
        return out.reshape(*batch, *extra)

    def interpolate_gradient(self, values: Array, xs: Array) -> Array:
        """Gradient of ``values`` at ``xs``: the central-difference gradient (`gradient`)
        interpolated multilinearly; shape ``(..., ndim)``; NaN outside the domain."""
        return self.interpolate(self.gradient(values), xs)
