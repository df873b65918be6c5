"""The one interpolator of the project (numpy only): multilinear or nearest-node lookups on a `Grid`.

Used by the runtime's lookups (`hjreach.rta.lookup`) and by every synthesis-side check, so that a
check tests the same arithmetic the DM runs. Values are held in float64; the jitted solver's own
`hjreach.solver.grid_ops.interpolate` is held to this one by a test.

Out-of-domain policy: a query with a coordinate outside ``[lo, hi]`` on a non-periodic axis, or a
NaN/inf coordinate on any axis, returns NaN (callers deciding safety treat NaN as unsafe). Periodic
coordinates are wrapped into ``[lo, hi)`` first. A ``+inf`` node value (time-to-failure tables) is
kept with zero weight from producing ``0 * inf = NaN``.

Two paths with the same float64 operations in the same order: `one` (a single state, pure Python
over a memoryview, no numpy temporaries: the DM's hot path) and `batch` (vectorised), so a batch
gives bit-for-bit the loop of singles.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.grid import Grid

_NAN = float("nan")


class Interpolator:
    """``Interpolator(grid, values, nearest=False, name="")``: interpolation of one table.

    ``values`` has shape ``grid.shape`` (scalar table, ``m == 0``) or ``(*grid.shape, m)``
    (``m`` channels, e.g. a control table). Outside the grid the result is NaN.

    Multilinear: the 2^d corner values of the cell are gathered (corner c has bit i set = upper node
    along axis i) and reduced axis by axis from the last, v_lo * (1 - f) + v_hi * f, where
    f = (x - x_j) / dx in [0, 1]. Both paths do exactly these float64 operations in this order.
    """

    __slots__ = (
        "_axes",
        "_bits",
        "d",
        "flat",
        "grid",
        "has_inf",
        "hi",
        "inv_dx",
        "lo",
        "m",
        "mv",
        "n",
        "name",
        "nearest",
        "offsets",
        "periodic",
        "span",
        "strides",
        "wrap_shift",
    )

    def __init__(self, grid: Grid, values: Any, *, nearest: bool = False, name: str = ""):
        g = grid
        values = np.asarray(values)
        if tuple(values.shape[: g.ndim]) != g.shape or values.ndim > g.ndim + 1:
            raise ConfigError(
                name or "values",
                f"expected shape {g.shape} or {g.shape} + (channels,), got {values.shape}",
            )
        self.grid = g
        self.name = name
        self.d = g.ndim
        self.m = values.shape[g.ndim] if values.ndim == g.ndim + 1 else 0
        self.lo = tuple(float(v) for v in g.lo)
        self.hi = tuple(float(v) for v in g.hi)
        self.n = tuple(int(v) for v in g.shape)
        self.inv_dx = tuple(1.0 / dx for dx in g.spacing)
        self.span = tuple(h - l for l, h in zip(self.lo, self.hi))
        self.periodic = tuple(bool(p) for p in g.periodic)
        strides = []
        s = max(self.m, 1)
        for k in reversed(self.n):
            strides.append(s)
            s *= k
        self.strides = tuple(reversed(strides))  # in elements; channel 0 of a node
        self.flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
        self.mv = memoryview(self.flat)
        self.nearest = bool(nearest)
        self.has_inf = bool(np.isinf(self.flat).any())
        corners = range(1 << self.d)
        self._bits = np.array(
            [[(c >> i) & 1 for i in range(self.d)] for c in corners], dtype=np.intp
        )
        # flat offset of each corner from the cell's lower node, and the correction where the cell
        # wraps on a periodic axis (upper node index n -> 0)
        self.offsets = tuple(
            sum(((c >> i) & 1) * self.strides[i] for i in range(self.d)) for c in corners
        )
        self.wrap_shift = tuple(-n * st for n, st in zip(self.n, self.strides))
        self._axes = tuple(
            zip(self.lo, self.hi, self.n, self.strides, self.inv_dx, self.periodic, self.span)
        )

    # ------------------------------------------------------------------ one state (pure Python)

    def _locate(self, x: Sequence[float]) -> tuple[int, list[float], int] | None:
        """(flat index of the cell's lower node, fractions f_i, bitmask of wrapping axes), or None
        outside the grid / NaN."""
        base = 0
        fs = []
        wrap = 0
        for i, (xi, (lo, hi, n, st, inv, per, span)) in enumerate(zip(x, self._axes)):
            if per:
                if xi - xi != 0.0:  # NaN or inf
                    return None
                t = ((xi - lo) % span) * inv
                j = int(t)
                if j >= n - 1:  # the last cell wraps to node 0 (t == n only by rounding)
                    j = n - 1
                    wrap |= 1 << i
            else:
                if not (lo <= xi <= hi):  # NaN compares False
                    return None
                t = (xi - lo) * inv
                j = int(t)
                if j > n - 2:  # noqa: PLR1730  (x == hi: last cell, f = 1; an `if` beats min() here)
                    j = n - 2
            base += j * st
            fs.append(t - j)
        return base, fs, wrap

    def _corner_index(self, base: int, wrap: int) -> list[int]:
        if not wrap:
            return [base + o for o in self.offsets]
        out = []
        for c, o in enumerate(self.offsets):
            k = base + o
            for i in range(self.d):
                if wrap >> i & 1 and c >> i & 1:
                    k += self.wrap_shift[i]
            out.append(k)
        return out

    def _reduce(self, v: list[float], fs: list[float]) -> float:
        h = len(v)
        if self.has_inf:  # keep +inf corners with zero weight from producing 0 * inf = NaN
            for f in reversed(fs):
                g = 1.0 - f
                h >>= 1
                v = [
                    a if f == 0.0 else (b if f == 1.0 else a * g + b * f)
                    for a, b in zip(v[:h], v[h:])
                ]
            return v[0]
        for f in reversed(fs):
            g = 1.0 - f
            h >>= 1
            v = [a * g + b * f for a, b in zip(v[:h], v[h:])]
        return v[0]

    def _node(self, x: Sequence[float]) -> int | None:
        """Flat offset of the nearest node, or None outside the grid / NaN."""
        off = 0
        for xi, (lo, hi, n, st, inv, per, span) in zip(x, self._axes):
            if per:
                if xi - xi != 0.0:
                    return None
                j = int(((xi - lo) % span) * inv + 0.5) % n
            else:
                if not (lo <= xi <= hi):
                    return None
                j = int((xi - lo) * inv + 0.5)
                if j > n - 1:  # noqa: PLR1730
                    j = n - 1
            off += j * st
        return off

    def one(self, x: Sequence[float]) -> float:
        """Interpolated scalar value at one point (table axis order); NaN outside the grid."""
        mv = self.mv
        if self.nearest:
            k = self._node(x)
            return _NAN if k is None else mv[k]
        loc = self._locate(x)
        if loc is None:
            return _NAN
        base, fs, wrap = loc
        if wrap:
            v = [mv[k] for k in self._corner_index(base, wrap)]
        else:
            v = [mv[base + o] for o in self.offsets]
        if self.has_inf:
            return self._reduce(v, fs)
        h = len(v)
        for f in reversed(fs):  # = _reduce, inlined for the DM's hot path
            g = 1.0 - f
            h >>= 1
            v = [a * g + b * f for a, b in zip(v[:h], v[h:])]
        return v[0]

    def one_channels(self, x: Sequence[float]) -> list[float]:
        """Interpolated channel values at one point (table axis order); NaNs outside the grid."""
        mv, m = self.mv, self.m
        if self.nearest:
            k = self._node(x)
            return [_NAN] * m if k is None else [mv[k + c] for c in range(m)]
        loc = self._locate(x)
        if loc is None:
            return [_NAN] * m
        base, fs, wrap = loc
        idx = self._corner_index(base, wrap)
        return [self._reduce([mv[k + c] for k in idx], fs) for c in range(m)]

    # ------------------------------------------------------------------ batches (numpy)

    def batch(self, X: np.ndarray) -> np.ndarray:
        """X: (N, d) float64 in table axis order -> (N,) or (N, m) float64; NaN rows outside."""
        N = X.shape[0]
        valid = np.ones(N, dtype=bool)
        base = np.zeros(N, dtype=np.intp)
        fr = []
        wrapped = []
        for i, (lo, hi, n, st, inv, per, span) in enumerate(self._axes):
            xi = X[:, i]
            if per:
                valid &= np.isfinite(xi)
                t = np.mod(np.where(valid, xi, lo) - lo, span) * inv
                if self.nearest:
                    j = np.mod((t + 0.5).astype(np.intp), n)
                else:
                    j = np.minimum(t.astype(np.intp), n - 1)
                    wrapped.append((i, j == n - 1))
            else:
                valid &= (xi >= lo) & (xi <= hi)
                t = (np.where(valid, xi, lo) - lo) * inv
                if self.nearest:
                    j = np.minimum((t + 0.5).astype(np.intp), n - 1)
                else:
                    j = np.minimum(t.astype(np.intp), n - 2)
            base += j * st
            fr.append(t - j)
        chan = np.arange(self.m) if self.m else None
        if self.nearest:
            out = (self.flat[base[:, None] + chan] if self.m else self.flat[base]).astype(
                np.float64
            )
        else:
            idx = base[:, None] + np.asarray(self.offsets, dtype=np.intp)[None, :]  # (N, 2^d)
            for i, w in wrapped:
                if w.any():
                    idx += (w[:, None] & (self._bits[None, :, i] == 1)) * self.wrap_shift[i]
            V = (self.flat[idx[..., None] + chan] if self.m else self.flat[idx]).astype(np.float64)
            h = V.shape[1]
            with np.errstate(invalid="ignore"):
                for f in reversed(fr):
                    g = 1.0 - f
                    h >>= 1
                    fb, gb = (
                        (f[:, None, None], g[:, None, None]) if self.m else (f[:, None], g[:, None])
                    )
                    a, b = V[:, :h], V[:, h:]
                    lerp = a * gb + b * fb
                    if self.has_inf:
                        lerp = np.where(fb == 0.0, a, np.where(fb == 1.0, b, lerp))
                    V = lerp
            out = V[:, 0]
        out[~valid] = np.nan
        return out

    def __call__(self, xs: Any) -> np.ndarray:
        """Values at states ``xs`` of shape ``(..., d)`` -> ``(...)`` or ``(..., m)`` (float64)."""
        X = np.asarray(xs, dtype=np.float64)
        if X.shape[-1:] != (self.d,):
            raise ConfigError("xs", f"expected states of shape (..., {self.d}), got {X.shape}")
        lead = X.shape[:-1]
        out = self.batch(X.reshape(-1, self.d))
        return out.reshape(lead + ((self.m,) if self.m else ()))


def interpolate(grid: Grid, values: Any, xs: Any, *, nearest: bool = False) -> np.ndarray:
    """One-off `Interpolator(grid, values, nearest=nearest)(xs)`."""
    return Interpolator(grid, values, nearest=nearest)(xs)


__all__ = ["Interpolator", "interpolate"]
