"""Fast, sound table lookups for the decision module and safe controller (numpy + h5py only).

`load_artifact(path)` reads and verifies an artifact (`hjreach.artifact.read_artifact`; a refused
file raises ArtifactError naming the file and the failed check) and returns a `LoadedArtifact`
whose predicates interpolate the stored tables multilinearly and apply each table's margin epsilon
in the conservative direction (artifacts/FORMAT.md, "Sets" and "Interpolation and margins"):

- a set whose membership claims safety (`when_unsure = false`: phi_safe, phi_safer) is reported
  only if the state is on the grid and V clears the level by epsilon on the inside;
- a set whose non-membership claims safety (`when_unsure = true`: ttf2d) is reported *absent* only
  if the state is on the grid and V clears the level by epsilon on the outside. So `ttf2d(s)` is True
  ("switch to SC") for NaN states, states off the grid and values within epsilon of the level.

Each query accepts one state (a 1-D sequence; returns a Python bool/float) or a batch (..., n)
(returns arrays of shape (...)). A single state takes a pure-Python path over a `memoryview` of the
table (no numpy temporaries); batches take a vectorised path with the same operations in the same
order, so a batch gives bit-for-bit the loop of singles.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.artifact import Artifact, Table, read_artifact
from hjreach.errors import ArtifactError, ConfigError

_NAN = float("nan")


class _Interp:
    """Multilinear (or nearest-node) interpolation on one table; values outside the grid are NaN.

    Multilinear: the 2^d corner values of the cell are gathered (corner c has bit i set = upper node
    along axis i) and reduced axis by axis from the last, v_lo * (1 - f) + v_hi * f, where
    f = (x - x_j) / dx in [0, 1]. Both paths do exactly these float64 operations in this order.
    """

    __slots__ = (
        "_axes",
        "_bits",
        "d",
        "flat",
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

    def __init__(self, table: Table):
        g = table.grid
        self.name = table.name
        self.d = g.ndim
        self.m = len(table.channels)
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
        self.flat = np.ascontiguousarray(table.values, dtype=np.float32).reshape(-1)
        self.mv = memoryview(self.flat)
        self.nearest = table.interpolation == "nearest"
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


class _Part:
    """One table's share of a predicate: `ok` = v <= thr (op "le") or v > thr (op "gt")."""

    __slots__ = ("identity", "idx", "interp", "le", "thr")

    def __init__(self, interp: _Interp, idx: tuple[int, ...], identity: bool, le: bool, thr: float):
        self.interp, self.idx, self.identity, self.le, self.thr = interp, idx, identity, le, thr


class _Predicate:
    """A set as a sound predicate. safe_side (when_unsure False): True iff every part is surely in.
    Otherwise (when_unsure True): False iff every part is surely out."""

    __slots__ = ("name", "parts", "safe_side")

    def __init__(self, name: str, parts: list[_Part], safe_side: bool):
        self.name, self.parts, self.safe_side = name, parts, safe_side

    def one(self, xs: list[float]) -> bool:
        for p in self.parts:
            v = p.interp.one(xs if p.identity else [xs[k] for k in p.idx])
            ok = v <= p.thr if p.le else v > p.thr  # NaN: ok is False
            if not ok:
                return not self.safe_side
        return self.safe_side

    def batch(self, X: np.ndarray) -> np.ndarray:
        allok = np.ones(X.shape[0], dtype=bool)
        for p in self.parts:
            v = p.interp.batch(X if p.identity else X[:, list(p.idx)])
            allok &= (v <= p.thr) if p.le else (v > p.thr)
        return allok if self.safe_side else ~allok


class LoadedArtifact:
    """An artifact ready for the DM and SC: sound predicates, value and control lookups.

    Attributes: path, artifact (the verified records), delta [s], ac_period, sc_period [s],
    input_set (hjreach.sets Box/Ball the reach problem ranged over), input_topic, axes (the state
    axes predicates take, in order), scalars, params, tables (name -> Table), sets (set names).
    """

    def __init__(self, artifact: Artifact, path: str | Path = "<memory>"):
        from hjreach.sets import set_from_dict

        self.path = Path(path)
        self.artifact = artifact
        self.model = artifact.model
        self.delta = artifact.delta
        self.ac_period = artifact.ac_period
        self.sc_period = artifact.sc_period
        self.params = dict(artifact.params)
        self.scalars = dict(artifact.scalars)
        self.input_topic = artifact.input_set.get("topic")
        self.input_set = set_from_dict(
            {k: v for k, v in artifact.input_set.items() if k != "topic"}
        )
        self.axes = tuple(artifact.state_axes)
        self.tables = dict(artifact.tables)
        self._interp = {name: _Interp(t) for name, t in self.tables.items()}
        self._n = len(self.axes)
        self._shape1 = (self._n,)
        pos = {a: i for i, a in enumerate(self.axes)}
        parts: dict[str, list[_Part]] = {}
        side: dict[str, bool] = {}
        for t in self.tables.values():
            for sname, spec in t.sets.items():
                if spec.when_unsure is None:
                    continue  # informational set: no direction, not a predicate
                idx = tuple(pos[a] for a in t.grid.axes)
                identity = idx == tuple(range(self._n))
                safe_side = not spec.when_unsure  # ok = surely inside (else: surely outside)
                le, thr = spec.sure_test(t.margin)
                parts.setdefault(sname, []).append(_Part(self._interp[t.name], idx, identity, le, thr))
                side[sname] = safe_side
        self._pred = {s: _Predicate(s, ps, side[s]) for s, ps in parts.items()}
        self.sets = tuple(self._pred)

    def __repr__(self) -> str:
        return (
            f"LoadedArtifact({str(self.path)!r}, model={self.model!r}, delta={self.delta}, "
            f"axes={self.axes}, tables={list(self.tables)}, sets={list(self.sets)})"
        )

    # ------------------------------------------------------------------ state handling

    def _split(self, state: Any, n: int) -> tuple[list[float] | None, np.ndarray | None, tuple]:
        """(single as list, None, ()) or (None, batch as (N, n) float64, leading shape)."""
        if type(state) is np.ndarray and state.ndim == 1:
            xs = state.tolist()
        elif isinstance(state, (list, tuple)) and all(isinstance(v, (float, int)) for v in state):
            xs = state
        else:
            arr = np.asarray(state, dtype=np.float64)
            if arr.ndim == 0:
                raise ConfigError(
                    "state", f"expected a vector of {n} entries or a batch (..., {n}), got a scalar"
                )
            if arr.ndim == 1:
                xs = arr.tolist()
            else:
                if arr.shape[-1] != n:
                    raise ConfigError(
                        "state", f"expected batches of shape (..., {n}), got {arr.shape}"
                    )
                lead = arr.shape[:-1]
                return None, arr.reshape(-1, n), lead
        if len(xs) != n:
            raise ConfigError("state", f"expected {n} entries, got {len(xs)}")
        return xs, None, ()

    def _predicate(self, name: str) -> _Predicate:
        try:
            return self._pred[name]
        except KeyError:
            raise ArtifactError(
                self.path,
                "missing set",
                f"the artifact defines no predicate set '{name}' (sets: {list(self.sets)})",
            ) from None

    def holds(self, name: str, state: Any) -> bool | np.ndarray:
        """Sound membership of `state` (axes `self.axes`) in the named set (FORMAT.md "Sets")."""
        pred = self._pred.get(name) or self._predicate(name)
        if type(state) is np.ndarray and state.shape == self._shape1:  # the DM's hot path
            return pred.one(state.tolist())
        xs, X, lead = self._split(state, self._n)
        if xs is not None:
            return pred.one(xs)
        return pred.batch(X).reshape(lead)

    def phi_safe(self, state: Any) -> bool | np.ndarray:
        """True only where the state is surely in phi_safe (margin applied; NaN/off-grid: False)."""
        return self.holds("phi_safe", state)

    def phi_safer(self, state: Any) -> bool | np.ndarray:
        """True only where the state is surely in the hand-back set PhiSafer = {T > k Delta}."""
        return self.holds("phi_safer", state)

    def ttf2d(self, state: Any) -> bool | np.ndarray:
        """TTF2D = {T <= 2 Delta}: False only where the state is surely outside (else switch to SC)."""
        return self.holds("ttf2d", state)

    # ------------------------------------------------------------------ raw lookups

    def _table(self, table: str) -> _Interp:
        try:
            return self._interp[table]
        except KeyError:
            raise ArtifactError(
                self.path, "missing table", f"no table '{table}' (tables: {list(self.tables)})"
            ) from None

    def value(self, table: str, x: Any) -> float | np.ndarray:
        """Interpolated value of `table` at x (in that table's own axis order); NaN off the grid.

        No margin is applied (the table's epsilon is `tables[table].margin`).
        """
        it = self._table(table)
        if it.m:
            raise ConfigError(
                "table", f"'{table}' has channels {self.tables[table].channels}; use control()"
            )
        xs, X, lead = self._split(x, it.d)
        if xs is not None:
            return it.one(xs)
        return it.batch(X).reshape(lead)

    def control(self, x: Any, table: str | None = None, *, outside: str = "nan") -> np.ndarray:
        """Optimal control from a 'control' table at x (that table's axis order) -> (m,) or (..., m).

        Multilinear, or nearest node if the table says `interpolation = "nearest"` (bang-bang).
        outside: "nan" (NaN controls off the grid, refused by an output contract at publish) or
        "clamp" (project x onto the grid box first; NaN inputs still give NaN).
        """
        if table is None:
            ctl = [n for n, t in self.tables.items() if t.kind == "control"]
            if len(ctl) != 1:
                raise ConfigError(
                    "table", f"name the control table: the artifact has control tables {ctl}"
                )
            table = ctl[0]
        it = self._table(table)
        if not it.m:
            raise ConfigError("table", f"'{table}' has no channels; use value()")
        if outside not in ("nan", "clamp"):
            raise ConfigError("outside", f"must be 'nan' or 'clamp', got {outside!r}")
        xs, X, lead = self._split(x, it.d)
        if xs is not None:
            if outside == "clamp":
                xs = [
                    v if p else min(max(v, l), h)
                    for v, l, h, p in zip(xs, it.lo, it.hi, it.periodic)
                ]
            return np.array(it.one_channels(xs))
        if outside == "clamp":
            X = X.copy()
            for i in range(it.d):
                if not it.periodic[i]:
                    X[:, i] = np.clip(X[:, i], it.lo[i], it.hi[i])  # NaN stays NaN
        return it.batch(X).reshape(lead + (it.m,))


def load_artifact(path: str | Path, *, required_tables: tuple[str, ...] = ()) -> LoadedArtifact:
    """Read, verify and prepare an artifact for run-time lookups (refusals raise ArtifactError)."""
    art = read_artifact(path, required_tables=required_tables)
    return LoadedArtifact(art, path)


__all__ = ["LoadedArtifact", "load_artifact"]
