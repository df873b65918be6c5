"""The one grid of the project: a Cartesian box with uniform spacing per axis (numpy only).

The solver, the artifact format, the runtime lookup and every synthesis-side check use this class;
the jax operations on it live in `hjreach.solver.grid_ops`. Convention (artifacts depend on it):
axis ``i`` has ``lo[i]``, ``hi[i]``, ``n[i]`` nodes and a periodic flag.

* non-periodic: ``dx = (hi - lo) / (n - 1)``, nodes ``lo + j dx`` for ``j = 0 .. n-1`` (both ends),
  at least 2 nodes;
* periodic: ``dx = (hi - lo) / n``, nodes ``lo + j dx`` for ``j < n`` (``hi`` is identified with
  ``lo``, so the endpoint is excluded), at least 3 nodes (with 2, the two neighbours of a node are
  the same node and a central difference is zero).

Value arrays are C-ordered with axis order = state order, shape ``tuple(n)``. Axis names and units
are part of the grid: the runtime maps states to table axes by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.errors import ConfigError

MIN_NODES = 2
MIN_NODES_PERIODIC = 3


def _tuple(v: Any) -> tuple:
    if isinstance(v, (str, bytes)):
        return (v,)
    return tuple(np.atleast_1d(np.asarray(v, dtype=object)).tolist())


def _count(field: str, v: Any) -> int:
    ok = not isinstance(v, (bool, np.bool_))
    try:
        ok = ok and float(v) == int(v)
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ConfigError(f"Grid.{field}", f"node counts must be integers, got {v!r}")
    return int(v)


def _finite(field: str, v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"Grid.{field}", f"must be numbers, got {v!r}") from None
    if not math.isfinite(x):
        raise ConfigError(f"Grid.{field}", f"must be finite, got {v!r}")
    return x


@dataclass(frozen=True)
class Grid:
    """``Grid(lo, hi, shape, periodic=None, axes=None, units=None)``.

    ``periodic`` defaults to all False, ``axes`` to ``x0, x1, ...`` and ``units`` to ``""``.
    Hashable (tuples only), so it can be a static argument of ``jax.jit``.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...] | None = None
    axes: tuple[str, ...] | None = None
    units: tuple[str, ...] | None = None

    @classmethod
    def named(cls, axes, units, lo, hi, shape, periodic=None) -> Grid:
        """The artifact's argument order: names and units first."""
        return cls(lo, hi, shape, periodic, axes, units)

    def __post_init__(self) -> None:
        lo = tuple(_finite("lo", v) for v in _tuple(self.lo))
        hi = tuple(_finite("hi", v) for v in _tuple(self.hi))
        shape = tuple(_count("shape", v) for v in _tuple(self.shape))
        d = len(shape)
        per = (False,) * d if self.periodic is None else _tuple(self.periodic)
        if any(not isinstance(p, (bool, np.bool_, int, np.integer)) for p in per):
            raise ConfigError("Grid.periodic", f"must be booleans, got {list(per)}")
        per = tuple(bool(p) for p in per)
        axes = tuple(f"x{i}" for i in range(d)) if self.axes is None else _tuple(self.axes)
        units = ("",) * d if self.units is None else _tuple(self.units)
        if d == 0:
            raise ConfigError("Grid.shape", "a grid needs at least one axis")
        for name, seq in (
            ("lo", lo),
            ("hi", hi),
            ("periodic", per),
            ("axes", axes),
            ("units", units),
        ):
            if len(seq) != d:
                raise ConfigError(
                    f"Grid.{name}",
                    f"has {len(seq)} entries but the grid has {d} axes (shape {shape})",
                )
        if any(not isinstance(a, str) or not a for a in axes) or len(set(axes)) != d:
            raise ConfigError(
                "Grid.axes", f"axis names must be unique non-empty strings, got {list(axes)}"
            )
        if any(not isinstance(u, str) for u in units):
            raise ConfigError("Grid.units", f"units must be strings, got {list(units)}")
        for i in range(d):
            if not lo[i] < hi[i]:
                raise ConfigError(
                    "Grid.lo/hi", f"axis '{axes[i]}' needs lo < hi, got lo={lo[i]}, hi={hi[i]}"
                )
            need = MIN_NODES_PERIODIC if per[i] else MIN_NODES
            if shape[i] < need:
                kind = "periodic axis" if per[i] else "axis"
                raise ConfigError(
                    "Grid.shape", f"{kind} '{axes[i]}' needs at least {need} points, got {shape[i]}"
                )
        for name, v in (
            ("lo", lo),
            ("hi", hi),
            ("shape", shape),
            ("periodic", per),
            ("axes", axes),
            ("units", units),
        ):
            object.__setattr__(self, name, v)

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
        return tuple(
            (b - a) / (n if p else n - 1)
            for a, b, n, p in zip(self.lo, self.hi, self.shape, self.periodic)
        )

    @property
    def coordinates(self) -> tuple[np.ndarray, ...]:
        """Node coordinates per axis (float64)."""
        return tuple(
            a + d * np.arange(n, dtype=np.float64)
            for a, d, n in zip(self.lo, self.spacing, self.shape)
        )

    @property
    def states(self) -> np.ndarray:
        """All nodes, shape ``(*shape, ndim)`` (float64)."""
        return np.stack(np.meshgrid(*self.coordinates, indexing="ij"), axis=-1)

    def cell_diagonal(self) -> float:
        """Length of a cell's diagonal, ``sqrt(sum dx_i^2)`` (for interpolation error bounds)."""
        return float(np.sqrt(np.sum(np.square(self.spacing))))

    def axis(self, name: str) -> int:
        """Index of the axis called ``name`` (ConfigError naming the known axes otherwise)."""
        try:
            return self.axes.index(name)
        except ValueError:
            raise ConfigError("axis", f"no axis {name!r}; the grid has {list(self.axes)}") from None

    def inside(self, xs: Any) -> np.ndarray:
        """True where every non-periodic coordinate is within ``[lo, hi]`` and every one is finite."""
        xs = np.asarray(xs, dtype=np.float64)
        lo, hi, per = np.asarray(self.lo), np.asarray(self.hi), np.asarray(self.periodic)
        ok = np.where(per, np.isfinite(xs), (xs >= lo) & (xs <= hi))
        return np.all(ok, axis=-1)

    def to_dict(self) -> dict:
        return {
            "axes": list(self.axes),
            "units": list(self.units),
            "lo": list(self.lo),
            "hi": list(self.hi),
            "shape": list(self.shape),
            "periodic": list(self.periodic),
        }

    def check_values(self, values: Any, name: str = "values") -> None:
        """Raise ConfigError unless ``values`` has this grid's shape."""
        shp = tuple(np.shape(values))
        if shp != self.shape:
            raise ConfigError(
                name, f"expected an array of the grid's shape {self.shape}, got {shp}"
            )

    def gradient(self, values: Any) -> np.ndarray:
        """Central-difference gradient at the nodes in float64, shape ``(*shape, ndim)``.

        Periodic axes wrap; non-periodic axes use one-sided differences at the two ends. The jitted
        solver's `hjreach.solver.grid_ops.gradient` computes the same stencil (a test holds them
        together).
        """
        v = np.asarray(values, dtype=np.float64)
        comps = []
        for i, (d, p) in enumerate(zip(self.spacing, self.periodic)):
            if p:
                comps.append((np.roll(v, -1, axis=i) - np.roll(v, 1, axis=i)) / (2 * d))
            else:
                comps.append(np.gradient(v, d, axis=i))
        return np.stack(comps, axis=-1)

    def interpolate(self, values: Any, xs: Any, *, nearest: bool = False) -> np.ndarray:
        """Float64 multilinear (or nearest-node) values at ``xs`` ``(..., ndim)``: `hjreach.interp`."""
        from hjreach.interp import Interpolator

        return Interpolator(self, values, nearest=nearest)(xs)
