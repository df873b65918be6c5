"""The `.h5` artifact: the one module that owns its HDF5 layout (spec: `artifacts/FORMAT.md`).

Records are frozen dataclasses with paired `write(group)` / `read(group, path)` methods (mcap's
`records.py` style). `write_artifact` writes atomically (temporary file, then `os.replace`);
`read_artifact` loads every array fully into memory and verifies the file before returning it,
raising `hjreach.errors.ArtifactError(path, check, detail)` on the first failed check.

Grid convention (shared with the solver and the runtime): axis i has lo[i], hi[i], n[i] points and a
periodic flag. Non-periodic: x_j = lo + j*dx, dx = (hi - lo)/(n - 1), both endpoints are nodes.
Periodic: dx = (hi - lo)/n, nodes lo + j*dx for j < n (hi is the same point as lo). Values are
C-ordered with axis order = state order, shape = tuple(n) (plus a trailing channel axis for control
tables).

numpy + h5py + stdlib only (runtime code: never jax, never `dynamics/` or `synth/`). h5py is
imported on first use so that importing the runtime stays fast.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ArtifactError, ConfigError

FORMAT_NAME = "hjreach-artifact"
FORMAT_VERSION = 1
SUPPORTED_VERSIONS = frozenset({1})

#: Table kinds with a documented meaning. Other kinds (identifiers) are allowed and must be finite.
KNOWN_KINDS = ("value", "control", "time_to_failure")
#: Kinds whose values may contain +inf ("never within the horizon"); NaN is refused everywhere.
_INF_ALLOWED_KINDS = frozenset({"time_to_failure"})
#: Well-known set names and the answer their predicate gives when the lookup cannot be sure
#: (within the margin of the level, NaN state, outside the grid). See FORMAT.md "Sets".
DEFAULT_WHEN_UNSURE = {"phi_safe": False, "phi_safer": False, "ttf2d": True}
INTERPOLATIONS = ("multilinear", "nearest")

#: Root attributes written by `write_artifact` from the environment (not by the pipeline).
WRITER_META_KEYS = ("created", "hjreach_version", "git_revision")


class _Invalid(ConfigError):
    """A record failed a format check; `check` names it (the reader turns it into ArtifactError)."""

    def __init__(self, check: str, field_name: str, problem: str):
        self.check = check
        super().__init__(field_name, problem)


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "to_dict"):
        return o.to_dict()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _to_json(field_name: str, obj: Any) -> str:
    try:
        return json.dumps(obj, default=_json_default, allow_nan=False, sort_keys=False)
    except (TypeError, ValueError) as e:
        raise _Invalid("bad attribute", field_name, f"not JSON serialisable: {e}") from None


def _normalise_json(field_name: str, obj: Any, *, want: type = dict) -> Any:
    """JSON round trip (tuples -> lists, numpy scalars -> Python) so that read == written."""
    out = json.loads(_to_json(field_name, obj))
    if not isinstance(out, want):
        raise _Invalid(
            "bad attribute",
            field_name,
            f"expected a JSON {want.__name__}, got {type(out).__name__}",
        )
    return out


def _str_tuple(field_name: str, v: Any) -> tuple[str, ...]:
    if isinstance(v, str):
        raise _Invalid(
            "bad grid", field_name, f"expected a sequence of names, got the string {v!r}"
        )
    out = tuple(v)
    if not all(isinstance(s, str) for s in out):
        raise _Invalid("bad grid", field_name, f"entries must be strings, got {list(out)!r}")
    return out


def _float(
    field_name: str,
    v: Any,
    *,
    check: str = "bad attribute",
    positive: bool = False,
    finite: bool = True,
) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise _Invalid(check, field_name, f"expected a number, got {v!r}") from None
    if math.isnan(f) or (finite and math.isinf(f)):
        raise _Invalid(check, field_name, f"must be finite, got {f}")
    if positive and not f > 0:
        raise _Invalid(check, field_name, f"must be > 0, got {f}")
    return f


def _checksum(values: np.ndarray) -> str:
    """SHA-256 (hex) of the values as little-endian float32 bytes in C order."""
    import hashlib  # imported on use: ~10 ms of the runtime's import budget

    return hashlib.sha256(np.ascontiguousarray(values, dtype="<f4").tobytes()).hexdigest()


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GridSpec:
    """A rectilinear grid (convention in the module docstring; units per axis, e.g. "m", "m/s").

    `lo`, `hi` in the axis units; `shape` = points per axis (n >= 2); `periodic` per axis.
    """

    axes: tuple[str, ...]
    units: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...] | None = None

    def __post_init__(self) -> None:
        axes = _str_tuple("GridSpec.axes", self.axes)
        units = _str_tuple("GridSpec.units", self.units)
        d = len(axes)
        if d == 0:
            raise _Invalid("bad grid", "GridSpec.axes", "a grid needs at least one axis")
        if len(set(axes)) != d or any(not a for a in axes):
            raise _Invalid(
                "bad grid",
                "GridSpec.axes",
                f"axis names must be unique and non-empty, got {list(axes)}",
            )
        lo = tuple(
            _float("GridSpec.lo", v, check="bad grid")
            for v in np.atleast_1d(np.asarray(self.lo, dtype=object))
        )
        hi = tuple(
            _float("GridSpec.hi", v, check="bad grid")
            for v in np.atleast_1d(np.asarray(self.hi, dtype=object))
        )
        shape_raw = tuple(np.atleast_1d(np.asarray(self.shape, dtype=object)))
        shape = []
        for s in shape_raw:
            if isinstance(s, (bool, np.bool_)) or int(s) != s:
                raise _Invalid(
                    "bad grid",
                    "GridSpec.shape",
                    f"point counts must be integers, got {list(shape_raw)}",
                )
            shape.append(int(s))
        periodic_raw = (False,) * d if self.periodic is None else tuple(self.periodic)
        periodic = tuple(bool(p) for p in periodic_raw)
        for name, seq in (
            ("units", units),
            ("lo", lo),
            ("hi", hi),
            ("shape", shape),
            ("periodic", periodic),
        ):
            if len(seq) != d:
                raise _Invalid(
                    "bad grid",
                    f"GridSpec.{name}",
                    f"has {len(seq)} entries but there are {d} axes {list(axes)}",
                )
        for i in range(d):
            if not lo[i] < hi[i]:
                raise _Invalid(
                    "bad grid",
                    "GridSpec.lo/hi",
                    f"axis '{axes[i]}' needs lo < hi, got lo={lo[i]}, hi={hi[i]}",
                )
            if shape[i] < 2:
                raise _Invalid(
                    "bad grid",
                    "GridSpec.shape",
                    f"axis '{axes[i]}' needs at least 2 points, got {shape[i]}",
                )
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "shape", tuple(shape))
        object.__setattr__(self, "periodic", periodic)

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def spacing(self) -> tuple[float, ...]:
        """dx per axis: (hi-lo)/(n-1), or (hi-lo)/n for a periodic axis."""
        return tuple(
            (h - l) / (n if p else n - 1)
            for l, h, n, p in zip(self.lo, self.hi, self.shape, self.periodic)
        )

    @property
    def coordinates(self) -> tuple[np.ndarray, ...]:
        """Node coordinates per axis (float64)."""
        return tuple(l + np.arange(n) * dx for l, n, dx in zip(self.lo, self.shape, self.spacing))

    @property
    def states(self) -> np.ndarray:
        """All nodes as an array of shape (*shape, ndim)."""
        return np.stack(np.meshgrid(*self.coordinates, indexing="ij"), axis=-1)

    def to_dict(self) -> dict:
        return {
            "axes": list(self.axes),
            "units": list(self.units),
            "lo": list(self.lo),
            "hi": list(self.hi),
            "shape": list(self.shape),
            "periodic": list(self.periodic),
        }

    def write(self, group: Any) -> None:
        a = group.attrs
        a["axes"] = _to_json("axes", list(self.axes))
        a["units"] = _to_json("units", list(self.units))
        a["lo"] = np.asarray(self.lo, dtype="<f8")
        a["hi"] = np.asarray(self.hi, dtype="<f8")
        a["shape"] = np.asarray(self.shape, dtype="<i8")
        a["periodic"] = np.asarray(self.periodic, dtype="u1")

    @classmethod
    def read(cls, group: Any, path: str | Path) -> GridSpec:
        where = f"table '{group.name}'"
        axes = _read_json(group, "axes", path, where, want=list)
        units = _read_json(group, "units", path, where, want=list)
        lo = _read_array(group, "lo", path, where)
        hi = _read_array(group, "hi", path, where)
        shape = _read_array(group, "shape", path, where)
        periodic = _read_array(group, "periodic", path, where)
        try:
            return cls(
                tuple(axes),
                tuple(units),
                tuple(lo.tolist()),
                tuple(hi.tolist()),
                tuple(shape.tolist()),
                tuple(bool(p) for p in periodic.tolist()),
            )
        except _Invalid as e:
            raise ArtifactError(path, e.check, f"{where}: {e}") from None


@dataclass(frozen=True)
class SetSpec:
    """A set encoded by a table: {value <= level} (holds="le") or {value > level} (holds="gt").

    `when_unsure` is the predicate's answer when the lookup cannot be sure (the interpolated value is
    within the table's margin of the level, the state is NaN or outside the grid): False for sets
    whose membership claims safety (phi_safe, phi_safer), True for sets whose non-membership claims
    safety (ttf2d). None = the default for a well-known name (`DEFAULT_WHEN_UNSURE`), else unset
    (the runtime then refuses to evaluate the set as a predicate).
    """

    level: float
    holds: str
    description: str = ""
    when_unsure: bool | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "level", _float("SetSpec.level", self.level, check="bad set"))
        if self.holds not in ("le", "gt"):
            raise _Invalid("bad set", "SetSpec.holds", f"must be 'le' or 'gt', got {self.holds!r}")
        if not isinstance(self.description, str):
            raise _Invalid(
                "bad set", "SetSpec.description", f"must be a string, got {self.description!r}"
            )
        if self.when_unsure is not None and not isinstance(self.when_unsure, (bool, np.bool_)):
            raise _Invalid(
                "bad set",
                "SetSpec.when_unsure",
                f"must be true, false or null, got {self.when_unsure!r}",
            )
        if self.when_unsure is not None:
            object.__setattr__(self, "when_unsure", bool(self.when_unsure))

    def sure_test(self, margin: float) -> tuple[bool, float]:
        """The comparison behind the answer that claims safety, with the margin applied on the
        conservative side: (le, thr) such that the lookup may claim safety iff
        `value <= thr` (le) or `value > thr` (not le). FORMAT.md "Sets":

        - when_unsure False ("surely in"): holds "gt": V > c + eps; holds "le": V <= c - eps.
        - when_unsure True ("surely out"): holds "le": V > c + eps; holds "gt": V <= c - eps.
        """
        if self.when_unsure is None:
            raise _Invalid("bad set", "SetSpec.when_unsure", "is null: the set has no safe side")
        inside_le = self.holds == "le"
        le = inside_le if not self.when_unsure else not inside_le
        return le, (self.level - margin if le else self.level + margin)

    def to_dict(self) -> dict:
        return {
            "level": self.level,
            "holds": self.holds,
            "description": self.description,
            "when_unsure": self.when_unsure,
        }

    @classmethod
    def from_dict(cls, d: Any) -> SetSpec:
        if not isinstance(d, dict) or not {"level", "holds"} <= set(d):
            raise _Invalid("bad set", "sets", f"each set needs 'level' and 'holds', got {d!r}")
        unknown = set(d) - {"level", "holds", "description", "when_unsure"}
        if unknown:
            raise _Invalid("bad set", "sets", f"unknown keys {sorted(unknown)} in {d!r}")
        return cls(d["level"], d["holds"], d.get("description", ""), d.get("when_unsure"))


@dataclass(frozen=True, eq=False)
class Table:
    """One gridded table: values (float32, shape grid.shape, or (*grid.shape, m) with `channels`).

    kind: "value" (a value function; finite), "control" (optimal controls; finite; needs channels),
    "time_to_failure" (T(s) in s; +inf = never within the horizon), or another identifier (finite).
    sets: name -> SetSpec, the sets this table encodes. margin: the conservative error bound epsilon
    on the interpolated value, in the table's value units (how it was obtained: margin_source).
    attrs: free-form JSON (e.g. {"horizon_s": 0.2, "value_units": "m"}). channels: control names.
    interpolation: "multilinear" (default) or "nearest" (nearest node: bang-bang control tables).
    """

    name: str
    grid: GridSpec
    values: np.ndarray
    kind: str = "value"
    sets: Mapping[str, SetSpec] = field(default_factory=dict)
    margin: float = 0.0
    margin_source: str = ""
    attrs: Mapping[str, Any] = field(default_factory=dict)
    channels: tuple[str, ...] = ()
    interpolation: str = "multilinear"

    def __post_init__(self) -> None:
        where = f"Table '{self.name}'"
        if (
            not isinstance(self.name, str)
            or not self.name
            or "/" in self.name
            or self.name.startswith(".")
        ):
            raise _Invalid(
                "bad table",
                "Table.name",
                f"must be a non-empty name without '/', got {self.name!r}",
            )
        if not isinstance(self.grid, GridSpec):
            raise _Invalid(
                "bad table", f"{where}.grid", f"must be a GridSpec, got {type(self.grid).__name__}"
            )
        if not isinstance(self.kind, str) or not self.kind.isidentifier():
            raise _Invalid(
                "bad table", f"{where}.kind", f"must be an identifier, got {self.kind!r}"
            )
        if self.interpolation not in INTERPOLATIONS:
            raise _Invalid(
                "bad table",
                f"{where}.interpolation",
                f"must be one of {INTERPOLATIONS}, got {self.interpolation!r}",
            )
        channels = _str_tuple(f"{where}.channels", self.channels)
        if self.kind == "control" and not channels:
            raise _Invalid(
                "bad table",
                f"{where}.channels",
                "a control table needs channel names (one per input)",
            )
        try:
            given = np.asarray(self.values)
            values = np.array(given, dtype=np.float32, order="C", copy=True)
        except (TypeError, ValueError) as e:
            raise _Invalid("bad values", f"{where}.values", f"not a numeric array: {e}") from None
        expect = self.grid.shape + ((len(channels),) if channels else ())
        if values.shape != expect:
            raise _Invalid(
                "shape mismatch",
                f"{where}.values",
                f"shape {values.shape} does not match the grid {self.grid.shape}"
                + (f" with {len(channels)} channels {list(channels)}" if channels else "")
                + f" (expected {expect})",
            )
        bad = np.isnan(values) if self.kind in _INF_ALLOWED_KINDS else ~np.isfinite(values)
        if self.kind in _INF_ALLOWED_KINDS:
            bad |= np.isneginf(values)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise _Invalid(
                "non-finite values",
                f"{where}.values",
                f"{int(bad.sum())} entries are NaN or infinite (first at index {first}: "
                f"{values[first]}); a {self.kind!r} table must be "
                + ("NaN-free (+inf allowed)" if self.kind in _INF_ALLOWED_KINDS else "finite"),
            )
        sets = {}
        for k, s in dict(self.sets).items():
            if not isinstance(k, str) or not k.isidentifier():
                raise _Invalid(
                    "bad set", f"{where}.sets", f"set names must be identifiers, got {k!r}"
                )
            if isinstance(s, dict):
                s = SetSpec.from_dict(s)
            if not isinstance(s, SetSpec):
                raise _Invalid(
                    "bad set", f"{where}.sets['{k}']", f"must be a SetSpec, got {type(s).__name__}"
                )
            if k in DEFAULT_WHEN_UNSURE:
                # the well-known names have a fixed safe side: a file may not flip it (a ttf2d with
                # when_unsure = false would answer "no need to switch" off the grid and for NaN)
                if s.when_unsure is None:
                    s = SetSpec(s.level, s.holds, s.description, DEFAULT_WHEN_UNSURE[k])
                elif s.when_unsure != DEFAULT_WHEN_UNSURE[k]:
                    raise _Invalid(
                        "bad set",
                        f"{where}.sets['{k}']",
                        f"when_unsure must be {DEFAULT_WHEN_UNSURE[k]} for '{k}' "
                        f"(its conservative answer), got {s.when_unsure}",
                    )
            sets[k] = s
        if sets and channels:
            raise _Invalid("bad set", f"{where}.sets", "a table with channels cannot encode sets")
        margin = _float(f"{where}.margin", self.margin, check="bad margin")
        if margin < 0:
            raise _Invalid("bad margin", f"{where}.margin", f"must be >= 0, got {margin}")
        if not isinstance(self.margin_source, str):
            raise _Invalid("bad margin", f"{where}.margin_source", "must be a string")
        if given.dtype != np.float32 and given.dtype.kind in "fiu":
            _check_float32_rounding(where, given, values, sets, margin)
        object.__setattr__(self, "values", _readonly(values))
        object.__setattr__(self, "sets", sets)
        object.__setattr__(self, "margin", margin)
        object.__setattr__(self, "attrs", _normalise_json(f"{where}.attrs", dict(self.attrs)))
        object.__setattr__(self, "channels", channels)

    @property
    def checksum(self) -> str:
        """SHA-256 hex digest of the values as little-endian float32 bytes, C order."""
        return _checksum(self.values)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Table):
            return NotImplemented
        return (
            self.name == other.name
            and self.grid == other.grid
            and self.kind == other.kind
            and self.sets == other.sets
            and self.margin == other.margin
            and self.margin_source == other.margin_source
            and self.attrs == other.attrs
            and self.channels == other.channels
            and self.interpolation == other.interpolation
            and self.values.shape == other.values.shape
            and np.array_equal(self.values, other.values)
        )

    __hash__ = None  # type: ignore[assignment]

    def write(self, parent: Any, *, compress: bool = True) -> None:
        g = parent.create_group(self.name)
        opts = (
            {"compression": "gzip", "compression_opts": 4, "shuffle": True}
            if compress and self.values.size > 1024
            else {}
        )
        g.create_dataset("values", data=self.values.astype("<f4"), **opts)
        self.grid.write(g)
        a = g.attrs
        a["kind"] = self.kind
        a["sets"] = _to_json("sets", {k: s.to_dict() for k, s in self.sets.items()})
        a["margin"] = np.float64(self.margin)
        a["margin_source"] = self.margin_source
        a["attrs"] = _to_json("attrs", self.attrs)
        a["channels"] = _to_json("channels", list(self.channels))
        a["interpolation"] = self.interpolation
        a["sha256"] = self.checksum

    @classmethod
    def read(cls, group: Any, path: str | Path) -> Table:
        name = group.name.rsplit("/", 1)[-1]
        where = f"table '{name}'"
        grid = GridSpec.read(group, path)
        kind = _read_str(group, "kind", path, where)
        sets_raw = _read_json(group, "sets", path, where, want=dict)
        margin = _read_scalar(group, "margin", path, where)
        margin_source = _read_str(group, "margin_source", path, where)
        attrs = _read_json(group, "attrs", path, where, want=dict)
        channels = _read_json(group, "channels", path, where, want=list)
        interpolation = _read_str(group, "interpolation", path, where)
        sha = _read_str(group, "sha256", path, where)
        if "values" not in group:
            raise ArtifactError(path, "missing dataset", f"{where} has no 'values' dataset")
        ds = group["values"]
        if not hasattr(ds, "dtype") or ds.dtype != np.dtype("<f4"):
            raise ArtifactError(
                path,
                "bad values",
                f"{where}: 'values' must be a little-endian float32 "
                f"dataset, got {getattr(ds, 'dtype', type(ds).__name__)}",
            )
        try:
            values = np.empty(ds.shape, dtype="<f4")
            if values.size:
                ds.read_direct(values)
        except (OSError, ValueError, RuntimeError) as e:
            raise ArtifactError(
                path,
                "read table data",
                f"{where}: cannot read 'values' ({e}); the file is truncated or corrupt",
            ) from None
        got = _checksum(values)
        if (
            got != sha
        ):  # integrity first: a damaged dataset is reported as such, not by its symptoms
            raise ArtifactError(
                path,
                "checksum mismatch",
                f"{where}: SHA-256 of 'values' is {got}, the file records {sha}; "
                "the data were altered after writing",
            )
        try:
            sets = {k: SetSpec.from_dict(v) for k, v in sets_raw.items()}
            expect = grid.shape + ((len(channels),) if channels else ())
            if values.shape != expect:  # checked before Table() so the message names the dataset
                raise _Invalid(
                    "shape mismatch",
                    where,
                    f"'values' has shape {values.shape} but the grid {list(grid.axes)} is "
                    f"{grid.shape}"
                    + (f" with {len(channels)} channels" if channels else "")
                    + f" (expected {expect})",
                )
            table = cls(
                name,
                grid,
                values,
                kind,
                sets,
                margin,
                margin_source,
                attrs,
                tuple(channels),
                interpolation,
            )
        except _Invalid as e:
            raise ArtifactError(path, e.check, f"{where}: {e}") from None
        return table


def _check_float32_rounding(
    where: str, given: np.ndarray, stored: np.ndarray, sets: Mapping[str, SetSpec], margin: float
) -> None:
    """Refuse a table whose float32 storage turns a node's answer to the side that claims safety.

    Rounding to float32 moves a value by up to |V| 2^-24; near a non-zero level, with a margin that
    does not cover it (`hjreach.margins.float32_term`), a node just outside a set can be stored
    inside it. (A check at the nodes: the margin still has to bound the rounding between them.)
    """
    g = given.astype(np.float64)
    st = stored.astype(np.float64)  # compare in float64: numpy would round thr to float32 otherwise
    for name, spec in sets.items():
        if spec.when_unsure is None:
            continue
        le, thr = spec.sure_test(margin)
        claim64 = g <= thr if le else g > thr
        claim32 = st <= thr if le else st > thr
        flipped = claim32 & ~claim64
        if flipped.any():
            first = tuple(int(i) for i in np.argwhere(flipped)[0])
            raise _Invalid(
                "bad margin",
                f"{where}.margin",
                f"storing the values as float32 moves {int(flipped.sum())} node(s) of set '{name}' "
                f"to its safe side (first at {first}: {g[first]!r} -> {st[first]!r}, "
                f"threshold {thr!r}); add hjreach.margins.float32_term(values) to the margin",
            )


_REQUIRED_ROOT = (
    "format",
    "format_version",
    "model",
    "delta",
    "created",
    "hjreach_version",
    "git_revision",
    "params",
    "command",
    "input_set",
    "ac_period",
    "sc_period",
    "state_axes",
    "tables",
    "meta",
)


@dataclass(frozen=True, eq=False)
class Artifact:
    """Everything the runtime needs for one model: tables, Delta, periods, input set, parameters.

    delta: the DM period Delta [s] (mountain car: plant steps). params: every model/pipeline
    parameter (JSON). command: the command line that made it. input_set: the set Reach(s, *, t)
    ranged over, `Box.to_dict()`/`Ball.to_dict()` plus "topic" (the actuator topic's name).
    ac_period, sc_period: controller periods the margins assume [s]. scalars: named floats (TEB,
    cost*, T_max, ...). state_axes: the state vector the DM predicates take, by axis name (default:
    the union of the tables' axes in order of first appearance). meta: extra JSON; after a read it
    also holds the writer's `format`, `format_version`, `created`, `hjreach_version`, `git_revision`.
    """

    model: str
    delta: float
    params: Mapping[str, Any]
    command: str
    input_set: Mapping[str, Any]
    ac_period: float
    sc_period: float
    tables: Mapping[str, Table]
    scalars: Mapping[str, float] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    state_axes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or not self.model:
            raise _Invalid(
                "bad attribute", "Artifact.model", f"must be a non-empty string, got {self.model!r}"
            )
        object.__setattr__(self, "delta", _float("Artifact.delta", self.delta, positive=True))
        object.__setattr__(
            self, "ac_period", _float("Artifact.ac_period", self.ac_period, positive=True)
        )
        object.__setattr__(
            self, "sc_period", _float("Artifact.sc_period", self.sc_period, positive=True)
        )
        if not isinstance(self.command, str):
            raise _Invalid("bad attribute", "Artifact.command", "must be a string")
        object.__setattr__(self, "params", _normalise_json("Artifact.params", dict(self.params)))
        inp = _normalise_json("Artifact.input_set", dict(self.input_set))
        from hjreach.sets import set_from_dict

        try:
            set_from_dict({k: v for k, v in inp.items() if k != "topic"})
        except (ConfigError, KeyError, TypeError) as e:
            raise _Invalid(
                "bad attribute",
                "Artifact.input_set",
                f"must be a Box/Ball to_dict() plus 'topic', got {inp!r} ({e})",
            ) from None
        object.__setattr__(self, "input_set", inp)
        tables = dict(self.tables)
        for k, t in tables.items():
            if not isinstance(t, Table):
                raise _Invalid(
                    "bad table",
                    f"Artifact.tables['{k}']",
                    f"must be a Table, got {type(t).__name__}",
                )
            if t.name != k:
                raise _Invalid(
                    "bad table",
                    f"Artifact.tables['{k}']",
                    f"key does not match the table's name {t.name!r}",
                )
        object.__setattr__(self, "tables", tables)
        unsure: dict[str, tuple[str, bool | None]] = {}
        for t in tables.values():
            for sname, spec in t.sets.items():
                first = unsure.setdefault(sname, (t.name, spec.when_unsure))
                if first[1] != spec.when_unsure:
                    raise _Invalid(
                        "bad set",
                        f"Artifact.tables['{t.name}'].sets['{sname}']",
                        f"when_unsure={spec.when_unsure} disagrees with table "
                        f"'{first[0]}' (when_unsure={first[1]}) for the same set",
                    )
        scalars = {}
        for k, v in dict(self.scalars).items():
            if not isinstance(k, str) or not k:
                raise _Invalid(
                    "bad attribute",
                    "Artifact.scalars",
                    f"names must be non-empty strings, got {k!r}",
                )
            scalars[k] = _float(f"Artifact.scalars['{k}']", v, finite=False)
        object.__setattr__(self, "scalars", scalars)
        object.__setattr__(self, "meta", _normalise_json("Artifact.meta", dict(self.meta)))
        axes = (
            tuple(self.state_axes)
            if self.state_axes
            else tuple(dict.fromkeys(a for t in tables.values() for a in t.grid.axes))
        )
        axes = _str_tuple("Artifact.state_axes", axes)
        if len(set(axes)) != len(axes):
            raise _Invalid(
                "bad attribute", "Artifact.state_axes", f"names must be unique, got {list(axes)}"
            )
        for t in tables.values():  # a predicate takes its coordinates from the state by axis name
            missing = [a for a in t.grid.axes if a not in axes]
            used = [k for k, sp in t.sets.items() if sp.when_unsure is not None]
            if used and missing:
                raise _Invalid(
                    "bad set",
                    f"Artifact.tables['{t.name}']",
                    f"encodes set(s) {used} over axes {missing} that are not state axes {list(axes)}",
                )
        object.__setattr__(self, "state_axes", axes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Artifact):
            return NotImplemented
        return self.same_content(other) and self.meta == other.meta

    __hash__ = None  # type: ignore[assignment]

    def same_content(self, other: Artifact) -> bool:
        """Equal in everything except the writer-filled meta keys (format, created, versions)."""
        skip = {"format", "format_version", *WRITER_META_KEYS}
        mine = {k: v for k, v in self.meta.items() if k not in skip}
        theirs = {k: v for k, v in other.meta.items() if k not in skip}
        return (
            self.model == other.model
            and self.delta == other.delta
            and self.params == other.params
            and self.command == other.command
            and self.input_set == other.input_set
            and self.ac_period == other.ac_period
            and self.sc_period == other.sc_period
            and self.scalars == other.scalars
            and self.state_axes == other.state_axes
            and list(self.tables) == list(other.tables)
            and all(self.tables[k] == other.tables[k] for k in self.tables)
            and mine == theirs
        )

    def write(self, f: Any, *, compress: bool = True) -> None:
        a = f.attrs
        user_meta = {
            k: v
            for k, v in self.meta.items()
            if k not in ("format", "format_version", *WRITER_META_KEYS)
        }
        a["format"] = FORMAT_NAME
        a["format_version"] = np.int64(FORMAT_VERSION)
        a["model"] = self.model
        a["delta"] = np.float64(self.delta)
        import datetime as _dt

        a["created"] = (
            _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")
        )
        a["hjreach_version"] = _hjreach_version()
        a["git_revision"] = _git_revision()
        a["params"] = _to_json("params", self.params)
        a["command"] = self.command
        a["input_set"] = _to_json("input_set", self.input_set)
        a["ac_period"] = np.float64(self.ac_period)
        a["sc_period"] = np.float64(self.sc_period)
        a["state_axes"] = _to_json("state_axes", list(self.state_axes))
        a["tables"] = _to_json("tables", list(self.tables))
        a["meta"] = _to_json("meta", user_meta)
        sg = f.create_group("scalars")
        for k, v in self.scalars.items():
            sg.attrs[k] = np.float64(v)
        tg = f.create_group("tables")
        for t in self.tables.values():
            t.write(tg, compress=compress)

    @classmethod
    def read(cls, f: Any, path: str | Path, required_tables: tuple[str, ...] = ()) -> Artifact:
        import h5py

        where = "root"
        for k in _REQUIRED_ROOT[:2]:
            if k not in f.attrs:
                raise ArtifactError(
                    path,
                    "missing attribute",
                    f"root attribute '{k}' is absent: not an hjreach artifact",
                )
        fmt = _read_str(f, "format", path, where)
        if fmt != FORMAT_NAME:
            raise ArtifactError(
                path,
                "wrong format",
                f"root attribute 'format' is {fmt!r}, expected {FORMAT_NAME!r}",
            )
        ver = f.attrs["format_version"]
        if not isinstance(ver, (int, np.integer)) or isinstance(ver, (bool, np.bool_)):
            raise ArtifactError(
                path, "unsupported version", f"'format_version' must be an integer, got {ver!r}"
            )
        if int(ver) not in SUPPORTED_VERSIONS:
            raise ArtifactError(
                path,
                "unsupported version",
                f"format_version {int(ver)} is not supported by this hjreach "
                f"(reads {sorted(SUPPORTED_VERSIONS)}); re-synthesize or upgrade",
            )
        for k in _REQUIRED_ROOT:
            if k not in f.attrs:
                raise ArtifactError(
                    path, "missing attribute", f"required root attribute '{k}' is absent"
                )
        names = _read_json(f, "tables", path, where, want=list)
        for g in ("tables", "scalars"):
            if not isinstance(f.get(g), h5py.Group):
                raise ArtifactError(path, "missing group", f"the file has no '/{g}' group")
        for n in list(names) + [n for n in required_tables if n not in names]:
            if n not in f["tables"]:
                listed = (
                    "listed in the root attribute 'tables' but"
                    if n in names
                    else "required by the reader but"
                )
                raise ArtifactError(
                    path,
                    "missing table",
                    f"table '{n}' is {listed} absent from /tables (present: {sorted(f['tables'])})",
                )
        extra = sorted(set(f["tables"]) - set(names))
        if extra:
            raise ArtifactError(
                path,
                "unlisted table",
                f"/tables holds {extra} not listed in the root attribute 'tables'",
            )
        tables = {n: Table.read(f["tables"][n], path) for n in names}
        scalars = {}
        for k in f["scalars"].attrs:
            scalars[k] = _read_scalar(f["scalars"], k, path, "/scalars", finite=False)
        meta = _read_json(f, "meta", path, where, want=dict)
        meta.update({"format": fmt, "format_version": int(ver)})
        for k in WRITER_META_KEYS:
            meta[k] = _read_str(f, k, path, where)
        try:
            return cls(
                model=_read_str(f, "model", path, where),
                delta=_read_scalar(f, "delta", path, where),
                params=_read_json(f, "params", path, where, want=dict),
                command=_read_str(f, "command", path, where),
                input_set=_read_json(f, "input_set", path, where, want=dict),
                ac_period=_read_scalar(f, "ac_period", path, where),
                sc_period=_read_scalar(f, "sc_period", path, where),
                tables=tables,
                scalars=scalars,
                meta=meta,
                state_axes=tuple(_read_json(f, "state_axes", path, where, want=list)),
            )
        except _Invalid as e:
            raise ArtifactError(path, e.check, str(e)) from None


# ---------------------------------------------------------------------------------------------
# attribute readers (each failure names the file, the place and the attribute)
# ---------------------------------------------------------------------------------------------


def _attr(obj: Any, key: str, path: str | Path, where: str) -> Any:
    if key not in obj.attrs:
        raise ArtifactError(
            path, "missing attribute", f"{where}: required attribute '{key}' is absent"
        )
    try:
        return obj.attrs[key]
    except (OSError, ValueError, TypeError) as e:
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' cannot be read ({e})"
        ) from None


def _read_str(obj: Any, key: str, path: str | Path, where: str) -> str:
    v = _attr(obj, key, path, where)
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if not isinstance(v, str):
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' must be a string, got {v!r}"
        )
    return v


def _read_json(obj: Any, key: str, path: str | Path, where: str, *, want: type) -> Any:
    s = _read_str(obj, key, path, where)
    try:
        v = json.loads(s)
    except json.JSONDecodeError as e:
        raise ArtifactError(
            path, "bad JSON", f"{where}: attribute '{key}' is not valid JSON ({e}): {s[:80]!r}"
        ) from None
    if not isinstance(v, want):
        raise ArtifactError(
            path,
            "bad JSON",
            f"{where}: attribute '{key}' must be a JSON {want.__name__}, got {s[:80]!r}",
        )
    return v


def _read_scalar(obj: Any, key: str, path: str | Path, where: str, *, finite: bool = True) -> float:
    v = _attr(obj, key, path, where)
    if isinstance(v, np.ndarray) and v.shape in ((), (1,)):
        v = v.reshape(())[()]
    if not isinstance(v, (float, int, np.floating, np.integer)) or isinstance(v, (bool, np.bool_)):
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' must be a number, got {v!r}"
        )
    f = float(v)
    if math.isnan(f) or (finite and math.isinf(f)):
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' must be finite, got {f}"
        )
    return f


def _read_array(obj: Any, key: str, path: str | Path, where: str) -> np.ndarray:
    v = _attr(obj, key, path, where)
    a = np.atleast_1d(np.asarray(v))
    if a.ndim != 1 or a.dtype.kind not in "fiub":
        raise ArtifactError(
            path, "bad grid", f"{where}: attribute '{key}' must be a 1-D numeric array, got {v!r}"
        )
    return a


# ---------------------------------------------------------------------------------------------
# provenance
# ---------------------------------------------------------------------------------------------


def _hjreach_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hjreach")
    except PackageNotFoundError:
        return "unknown"


def _git_revision() -> str:
    """`git rev-parse HEAD` of the hjreach source tree (+ "-dirty" if tracked files changed), or "unknown"."""
    import subprocess

    src = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        if rev.returncode != 0 or not rev.stdout.strip():
            return "unknown"
        out = rev.stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        if dirty.returncode == 0 and dirty.stdout.strip():
            out += "-dirty"
        return out
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ---------------------------------------------------------------------------------------------
# public entry points
# ---------------------------------------------------------------------------------------------


def write_artifact(path: str | Path, artifact: Artifact, *, compress: bool = True) -> Path:
    """Write `artifact` to `path` atomically (a crash never leaves a partial file); returns the path.

    The file is written to a temporary name in the same directory, flushed and fsync'ed, then moved
    over `path` with `os.replace`. compress: gzip level 4 + shuffle on tables above 1024 entries.
    """
    import tempfile

    import h5py

    if not isinstance(artifact, Artifact):
        raise ConfigError("artifact", f"expected an Artifact, got {type(artifact).__name__}")
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ArtifactError(path, "write", f"directory {directory} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            artifact.write(f, compress=compress)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; an artifact is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def read_artifact(path: str | Path, *, required_tables: tuple[str, ...] = ()) -> Artifact:
    """Read and verify an artifact; every array is loaded into memory before the file is closed.

    Raises ArtifactError(path, check, detail) naming the first failed check: "open" (missing, not
    HDF5, truncated), "wrong format", "unsupported version", "missing attribute", "bad attribute",
    "bad JSON", "missing group", "missing table", "unlisted table", "missing dataset", "bad grid",
    "bad set", "bad table", "bad margin", "shape mismatch", "non-finite values", "read table data",
    "checksum mismatch".
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(path, "open", "no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ArtifactError(
            path, "open", f"not a readable HDF5 file (truncated or not HDF5): {e}"
        ) from None
    try:
        with f:
            return Artifact.read(f, path, tuple(required_tables))
    except ArtifactError:
        raise
    except Exception as e:  # noqa: BLE001  (h5py's errors on a damaged or odd file vary: refuse them all)
        raise ArtifactError(path, "read", f"the file is damaged: {type(e).__name__}: {e}") from None
