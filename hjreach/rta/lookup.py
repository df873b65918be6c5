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

from pathlib import Path
from typing import Any

import numpy as np

from hjreach.artifact import Artifact, read_artifact
from hjreach.errors import ArtifactError, ConfigError
from hjreach.interp import Interpolator


class _Part:
    """One table's share of a predicate: `ok` = v <= thr (op "le") or v > thr (op "gt")."""

    __slots__ = ("identity", "idx", "interp", "le", "thr")

    def __init__(
        self, interp: Interpolator, idx: tuple[int, ...], identity: bool, le: bool, thr: float
    ):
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
    input_set (hjreach.sets Box/Ball the reach problem ranged over), sc_input_set (what the SC may
    command, meta "sc_command_set", None if unrecorded), input_topic, axes (the state
    axes predicates take, in order), scalars, params, tables (name -> Table), sets (set names).
    """

    def __init__(self, artifact: Artifact, path: str | Path = "<memory>"):
        from hjreach.sets import set_from_dict

        self.path = Path(path)
        self.artifact = artifact
        self.model = artifact.model
        self.delta = artifact.delta
        self.time_unit = artifact.time_unit
        self.plant_step = artifact.plant_step
        self.ac_period = artifact.ac_period
        self.sc_period = artifact.sc_period
        self.params = dict(artifact.params)
        self.scalars = dict(artifact.scalars)
        self.input_topic = artifact.input_set.get("topic")
        self.input_set = set_from_dict(
            {k: v for k, v in artifact.input_set.items() if k != "topic"}
        )
        sc_set = (artifact.meta or {}).get("sc_command_set")
        self.sc_input_set = None if sc_set is None else set_from_dict(sc_set)
        self.axes = tuple(artifact.state_axes)
        self.tables = dict(artifact.tables)
        self._interp = {
            name: Interpolator(t.grid, t.values, nearest=t.interpolation == "nearest", name=t.name)
            for name, t in self.tables.items()
        }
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
                parts.setdefault(sname, []).append(
                    _Part(self._interp[t.name], idx, identity, le, thr)
                )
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

    # ------------------------------------------------------------------ region sizes

    def domain(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) per state axis: the box where every table of the DM's sets (phi_safe, phi_safer,
        ttf2d) that reads the axis has its grid."""
        lo = np.full(self._n, -np.inf)
        hi = np.full(self._n, np.inf)
        pos = {a: i for i, a in enumerate(self.axes)}
        for t in self.tables.values():
            if not set(t.sets) & {"phi_safe", "phi_safer", "ttf2d"}:
                continue
            for a, l, h in zip(t.grid.axes, t.grid.lo, t.grid.hi):
                i = pos[a]
                lo[i], hi[i] = max(lo[i], l), min(hi[i], h)
        return lo, hi

    def region_shares(self, samples: int = 200_000, seed: int = 0) -> dict[str, float | None]:
        """Sizes of the DM's regions, estimated by the runtime's own predicates on uniform samples of
        `domain()`: "phi_safe" (share of the box), and as shares of φ_safe "phi_safer" (hand back),
        "ttf2d_band" (switch to SC) and "ac_keeps" (¬TTF2D: the AC may stay). None: set absent.

        Axes that no φ_safe table reads (e.g. the quadrotor's attitude, read only by PhiSafer's
        hand-back gate) are held at the centre of their domain instead of sampled: the shares are
        those of the states φ_safe is about, not diluted by the volume of an auxiliary axis."""
        lo, hi = self.domain()
        X = np.random.default_rng(seed).uniform(lo, hi, size=(int(samples), self._n))
        read = {a for t in self.tables.values() if "phi_safe" in t.sets for a in t.grid.axes}
        if read:
            for i, a in enumerate(self.axes):
                if a not in read:
                    X[:, i] = 0.5 * (lo[i] + hi[i])
        have = set(self.sets)
        safe = self.holds("phi_safe", X) if "phi_safe" in have else np.ones(len(X), bool)
        n_safe = int(safe.sum())
        out: dict[str, float | None] = {
            "phi_safe": float(safe.mean()) if "phi_safe" in have else None
        }

        def within(mask: np.ndarray) -> float:
            return float((mask & safe).sum() / n_safe) if n_safe else 0.0

        out["phi_safer"] = within(self.holds("phi_safer", X)) if "phi_safer" in have else None
        if "ttf2d" in have:
            t = self.holds("ttf2d", X)
            out["ttf2d_band"], out["ac_keeps"] = within(t), within(~t)
        else:
            out["ttf2d_band"] = out["ac_keeps"] = None
        out["samples"] = float(samples)
        return out

    # ------------------------------------------------------------------ raw lookups

    def _table(self, table: str) -> Interpolator:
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
