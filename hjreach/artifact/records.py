"""Artifact records: frozen dataclasses with paired `write(group)` / `read(group, path)` methods
(mcap's `records.py` style). Layout spec: `artifacts/FORMAT.md`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.artifact._h5 import (
    _checksum,
    _float,
    _Invalid,
    _normalise_json,
    _read_array,
    _read_json,
    _read_scalar,
    _read_str,
    _readonly,
    _str_tuple,
    _to_json,
)
from hjreach.artifact.provenance import _git_revision, _hjreach_version
from hjreach.errors import ArtifactError, ConfigError
from hjreach.grid import Grid

FORMAT_NAME = "hjreach-artifact"
FORMAT_VERSION = 2
#: 1: no time unit (read as seconds; a format-1 mountain-car file, whose Δ counted plant steps, is
#:    refused); 2: root attributes `time_unit` ("s" | "step") and, for "step", `plant_step` [s].
SUPPORTED_VERSIONS = frozenset({1, 2})
TIME_UNITS = ("s", "step")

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


def write_grid(grid: Grid, group: Any) -> None:
    """Store a grid as attributes of its table's group (FORMAT.md "Tables")."""
    a = group.attrs
    a["axes"] = _to_json("axes", list(grid.axes))
    a["units"] = _to_json("units", list(grid.units))
    a["lo"] = np.asarray(grid.lo, dtype="<f8")
    a["hi"] = np.asarray(grid.hi, dtype="<f8")
    a["shape"] = np.asarray(grid.shape, dtype="<i8")
    a["periodic"] = np.asarray(grid.periodic, dtype="u1")


def read_grid(group: Any, path: str | Path) -> Grid:
    """The grid stored by `write_grid`; a malformed one raises ArtifactError "bad grid"."""
    where = f"table '{group.name}'"
    axes = _read_json(group, "axes", path, where, want=list)
    units = _read_json(group, "units", path, where, want=list)
    lo = _read_array(group, "lo", path, where)
    hi = _read_array(group, "hi", path, where)
    shape = _read_array(group, "shape", path, where)
    periodic = _read_array(group, "periodic", path, where)
    try:
        return Grid.named(
            tuple(axes),
            tuple(units),
            tuple(lo.tolist()),
            tuple(hi.tolist()),
            tuple(shape.tolist()),
            tuple(bool(p) for p in periodic.tolist()),
        )
    except ConfigError as e:
        raise ArtifactError(path, "bad grid", f"{where}: {e}") from None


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
    grid: Grid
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
        if not isinstance(self.grid, Grid):
            raise _Invalid(
                "bad table", f"{where}.grid", f"must be a Grid, got {type(self.grid).__name__}"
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
        write_grid(self.grid, g)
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
        grid = read_grid(group, path)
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
    does not cover it (`synth.margins.float32_term`), a node just outside a set can be stored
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
                f"threshold {thr!r}); add synth.margins.float32_term(values) to the margin",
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

    delta: the DM period Delta in `time_unit` ("s", or "step" for a discrete plant, whose step
    lasts `plant_step` seconds of run time). params: every model/pipeline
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
    time_unit: str = "s"
    plant_step: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or not self.model:
            raise _Invalid(
                "bad attribute", "Artifact.model", f"must be a non-empty string, got {self.model!r}"
            )
        if self.time_unit not in TIME_UNITS:
            raise _Invalid(
                "bad attribute",
                "Artifact.time_unit",
                f"must be one of {TIME_UNITS}, got {self.time_unit!r}",
            )
        if self.time_unit == "step":
            object.__setattr__(
                self, "plant_step", _float("Artifact.plant_step", self.plant_step, positive=True)
            )
        elif self.plant_step is not None:
            raise _Invalid(
                "bad attribute", "Artifact.plant_step", "is only meaningful with time_unit 'step'"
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
            and self.time_unit == other.time_unit
            and self.plant_step == other.plant_step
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
        a["time_unit"] = self.time_unit
        if self.plant_step is not None:
            a["plant_step"] = np.float64(self.plant_step)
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
        model = _read_str(f, "model", path, where)
        if int(ver) >= 2:
            time_unit = _read_str(f, "time_unit", path, where)
            plant_step = (
                _read_scalar(f, "plant_step", path, where) if "plant_step" in f.attrs else None
            )
        elif model == "mountaincar":
            raise ArtifactError(
                path,
                "unsupported version",
                "a format-1 mountain-car artifact counts Δ in plant steps without saying so; "
                "re-synthesize it (format 2 records the time unit)",
            )
        else:
            time_unit, plant_step = "s", None
        try:
            return cls(
                model=model,
                time_unit=time_unit,
                plant_step=plant_step,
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
