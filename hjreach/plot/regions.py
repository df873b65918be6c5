"""2D region slices, table slices and 3D isosurfaces of an artifact (the SOTER paper's Figure 6).

A **region slice** picks two state axes by name and fixes every other state axis by value. On a
raster over the two axes each set of the artifact is evaluated as the decision module evaluates it
(`hjreach.rta.lookup`): every table that encodes the set is interpolated with its own
interpolation (multilinear, or nearest node), its margin ε is applied on the conservative side
(`margins=True`, the default; `False` compares with the bare level), parts of a set held by
several tables are intersected (`when_unsure = false`: φ_safe, φ_safer) or united
(`when_unsure = true`: TTF2D), and states off a table's grid get the conservative answer. Each
raster cell then falls in one region:

=========  =============================================================  ============
code       region                                                         colour
=========  =============================================================  ============
0 unsafe   outside φ_safe                                                 grey
1 switch   φ_safe ∩ TTF2D: some admissible input leaves φ_safe within 2Δ  red
           (the DM switches AC → SC)
2 keep     φ_safe \\ (TTF2D ∪ φ_safer): whoever is in control keeps it     yellow
3 back     φ_safe ∩ φ_safer \\ TTF2D: the DM hands back SC → AC            green
=========  =============================================================  ============

(A cell in both TTF2D and φ_safer is counted as "switch" and reported in `RegionSlice.conflicts`;
a well-formed artifact has none.)

**Fixed axes** (`at`): `method="nearest"` slices every table at its node nearest to the given
value (each table on its own grid; the title says "nearest node"); `method="interpolate"` uses the
value itself, interpolated as the runtime does. An axis left out of `at` is fixed at the middle of
its range (0 for symmetric velocity ranges).

**Raster** (`resolution`): `"nodes"` evaluates at the nodes of one table (the one named by
`table`, else the set table with the most nodes on the plane), so each raster cell is one table
node; an integer n (or a pair) a uniform n-point mesh over the window; None (default) a uniform
mesh with about two points per node of the finest table, 201 to 801 points per axis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.artifact import Artifact, SetSpec, Table
from hjreach.errors import ConfigError

#: Region codes, in the order of `REGION_COLORS` (see the module docstring).
REGION_NAMES = ("unsafe", "switch", "keep", "hand_back")
REGION_COLORS = ("#bdbdbd", "#f7b2a8", "#ffe9b3", "#c7e9c0")
REGION_LABELS = (
    "outside φ_safe",
    "TTF2D band: may leave φ_safe within 2Δ → switch to SC",
    "φ_safe: no switch (the controller in charge keeps control)",
    "φ_safer: hand back to AC",
)
#: Contour colour of each well-known set's boundary; other sets cycle through `_EXTRA_COLORS`.
SET_COLORS = {"phi_safe": "#000000", "ttf2d": "#b2182b", "phi_safer": "#1b7837"}
_ISO_COLORS = {"phi_safe": "#9e9e9e", "ttf2d": "#d6604d", "phi_safer": "#5aae61"}
_EXTRA_COLORS = ("#2166ac", "#762a83", "#e08214", "#01665e")
_WELL_KNOWN = ("phi_safe", "ttf2d", "phi_safer")
#: Axis names that address the stored map's workspace dimensions (x, y, z).
WORKSPACE_DIMS = {"p_x": 0, "p_y": 1, "p_z": 2, "x": 0, "y": 1, "z": 2}
_GREEK = {
    "theta": "θ",
    "omega": "ω",
    "phi": "φ",
    "psi": "ψ",
    "delta": "δ",
    "alpha": "α",
    "beta": "β",
    "gamma": "γ",
}
METHODS = ("nearest", "interpolate")


# ------------------------------------------------------------------------------------ inputs


def _loaded(art: Any) -> Any:
    """A `LoadedArtifact` from a path, an `Artifact` or a `LoadedArtifact`."""
    from hjreach.rta.lookup import LoadedArtifact, load_artifact

    if isinstance(art, LoadedArtifact):
        return art
    if isinstance(art, Artifact):
        return LoadedArtifact(art)
    if isinstance(art, (str, Path)):
        p = Path(art)
        if not p.is_file():
            raise ConfigError("artifact", "no such file", source=p)
        return load_artifact(p)
    raise ConfigError(
        "artifact", f"expected a path, an Artifact or a LoadedArtifact, got {type(art).__name__}"
    )


def axis_label(name: str, unit: str) -> str:
    """'p_x' + 'm' -> '$p_{x}$ [m]'; 'theta' -> 'θ [rad]'; unit '1' -> '(fraction)'."""
    base, _, sub = name.partition("_")
    base = _GREEK.get(base, base)
    pretty = f"${base}_{{{sub}}}$" if sub and base.isascii() else (f"{base}_{sub}" if sub else base)
    if sub and not base.isascii():
        pretty = f"{base}$_{{{sub}}}$"
    u = "(fraction)" if unit in ("1", "") else f"[{unit}]"
    return f"{pretty} {u}"


def _short(text: str, n: int = 48) -> str:
    """`text` cut at a word boundary to at most n characters, with an ellipsis if cut."""
    if len(text) <= n:
        return text
    cut = text[:n].rsplit(" ", 1)[0].rstrip(",;:")
    return cut + "…"


def _delta_text(delta: float, unit: str) -> str:
    if unit == "steps":
        return f"Δ = {delta:g} plant step" + ("" if delta == 1 else "s")
    return f"Δ = {delta:g} {unit}"


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _range_of(tables: Sequence[Table], axis: str) -> tuple[float, float]:
    lo = min(t.grid.lo[t.grid.axes.index(axis)] for t in tables)
    hi = max(t.grid.hi[t.grid.axes.index(axis)] for t in tables)
    return lo, hi


def _unit_of(tables: Sequence[Table], axis: str) -> str:
    for t in tables:
        if axis in t.grid.axes:
            return t.grid.units[t.grid.axes.index(axis)]
    return ""


def _nearest_node(t: Table, axis: str, value: float) -> float:
    """The coordinate of table t's node nearest to `value` along `axis` (periodic axes wrap)."""
    i = t.grid.axes.index(axis)
    lo, n, dx = t.grid.lo[i], t.grid.shape[i], t.grid.spacing[i]
    if t.grid.periodic[i]:
        j = math.floor((value - lo) / dx + 0.5) % n
    else:
        j = min(max(math.floor((value - lo) / dx + 0.5), 0), n - 1)
    return lo + j * dx


def _check_axes(axes: Any, universe: Sequence[str], count: int, where: str) -> tuple[str, ...]:
    if isinstance(axes, str) or not isinstance(axes, Sequence) or len(axes) != count:
        raise ConfigError("axes", f"give {count} axis names, got {axes!r}")
    axes = tuple(str(a) for a in axes)
    for a in axes:
        if a not in universe:
            raise ConfigError("axes", f"unknown axis {a!r}; {where} has axes {list(universe)}")
    if len(set(axes)) != count:
        raise ConfigError("axes", f"the {count} axes must differ, got {list(axes)}")
    return axes


def _check_at(
    at: Mapping[str, float] | None,
    plane: Sequence[str],
    universe: Sequence[str],
    tables: Sequence[Table],
    where: str,
) -> dict[str, float]:
    """Validated fixed values; axes left out are fixed at the middle of their range."""
    given = dict(at or {})
    out: dict[str, float] = {}
    for k, v in given.items():
        if k not in universe:
            raise ConfigError("at", f"unknown axis {k!r}; {where} has axes {list(universe)}")
        if k in plane:
            raise ConfigError("at", f"{k!r} is a plotted axis; it cannot also be fixed")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ConfigError("at", f"{k}={v!r} is not a number") from None
        if not math.isfinite(f):
            raise ConfigError("at", f"{k}={v!r} must be finite")
        having = [t for t in tables if k in t.grid.axes]
        if having:
            lo, hi = _range_of(having, k)
            if not lo <= f <= hi:
                raise ConfigError(
                    "at", f"{k}={f:g} is outside the tables' range [{lo:g}, {hi:g}] of {k!r}"
                )
        out[k] = f
    for k in universe:
        if k in plane or k in out:
            continue
        having = [t for t in tables if k in t.grid.axes]
        if having:
            lo, hi = _range_of(having, k)
            out[k] = 0.5 * (lo + hi)
    return out


def _check_lims(
    lims: Mapping[str, tuple[float, float]] | None, plane: Sequence[str]
) -> dict[str, tuple[float, float]]:
    out = {}
    for k, v in dict(lims or {}).items():
        if k not in plane:
            raise ConfigError("lims", f"{k!r} is not a plotted axis {list(plane)}")
        try:
            lo, hi = (float(v[0]), float(v[1]))
        except (TypeError, ValueError, IndexError):
            raise ConfigError("lims", f"{k}: expected (lo, hi), got {v!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError("lims", f"{k}: need finite lo < hi, got ({v[0]!r}, {v[1]!r})")
        out[k] = (lo, hi)
    return out


def _raster(
    plane: tuple[str, str],
    tables: Sequence[Table],
    lims: dict[str, tuple[float, float]],
    resolution: Any,
    reference: Table | None,
) -> tuple[np.ndarray, np.ndarray, str, Table | None]:
    """(x, y, kind, reference table): the raster coordinates along the two plotted axes."""
    spanning = [t for t in tables if all(a in t.grid.axes for a in plane)]
    if isinstance(resolution, str):
        if resolution != "nodes":
            raise ConfigError(
                "resolution", f"must be 'nodes', an integer or a pair, got {resolution!r}"
            )
        ref = reference
        if ref is None:
            if not spanning:
                raise ConfigError(
                    "resolution",
                    f"'nodes' needs a table over both axes {list(plane)}; none has them "
                    "(give a number of points)",
                )
            ref = max(
                spanning, key=lambda t: np.prod([t.grid.shape[t.grid.axes.index(a)] for a in plane])
            )
        coords = []
        for a in plane:
            c = ref.grid.coordinates[ref.grid.axes.index(a)]
            if a in lims:
                c = c[(c >= lims[a][0]) & (c <= lims[a][1])]
                if c.size < 2:
                    raise ConfigError(
                        "lims", f"{a}: fewer than 2 nodes of table '{ref.name}' in {lims[a]}"
                    )
            coords.append(c)
        return coords[0], coords[1], "nodes", ref
    if resolution is None:
        counts = []
        for a in plane:
            having = [
                t for t in ([reference] if reference is not None else tables) if a in t.grid.axes
            ]
            lo, hi = lims.get(a, _range_of(having, a))
            dx = min(t.grid.spacing[t.grid.axes.index(a)] for t in having)
            counts.append(int(min(max(2 * math.ceil((hi - lo) / dx) + 1, 201), 801)))
    else:
        counts = [resolution, resolution] if np.ndim(resolution) == 0 else list(resolution)
        if len(counts) != 2:
            raise ConfigError("resolution", f"give one or two point counts, got {resolution!r}")
        for c in counts:
            if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 2 <= c <= 4000:
                raise ConfigError(
                    "resolution", f"point counts must be integers in [2, 4000], got {c!r}"
                )
    coords = []
    for a, n in zip(plane, counts):
        having = [t for t in ([reference] if reference is not None else tables) if a in t.grid.axes]
        lo, hi = lims.get(a, _range_of(having, a))
        coords.append(np.linspace(lo, hi, int(n)))
    return coords[0], coords[1], "uniform", reference


def _evaluate(
    la: Any,
    t: Table,
    plane: tuple[str, str],
    x: np.ndarray,
    y: np.ndarray,
    at: dict[str, float],
    method: str,
) -> tuple[np.ndarray, dict[str, float]]:
    """Table t on the raster -> (values (nx, ny) float64, NaN off its grid; fixed values used)."""
    X, Y = np.meshgrid(x, y, indexing="ij")
    used: dict[str, float] = {}
    cols = []
    for a in t.grid.axes:
        if a == plane[0]:
            cols.append(X)
        elif a == plane[1]:
            cols.append(Y)
        else:
            v = _nearest_node(t, a, at[a]) if method == "nearest" else at[a]
            used[a] = v
            cols.append(np.full(X.shape, v))
    pts = np.stack(cols, axis=-1)
    return np.asarray(la.value(t.name, pts), dtype=np.float64).reshape(X.shape), used


def _sure(v: np.ndarray, spec: SetSpec, margin: float, margins: bool) -> tuple[np.ndarray, float]:
    """(mask of the part, threshold): the DM's "surely in" (when_unsure False) or "surely out"
    (True) test with the margin, or the bare comparison with the level (margins False)."""
    with np.errstate(invalid="ignore"):
        if not margins or spec.when_unsure is None:
            thr = spec.level
            le = spec.holds == "le"
            inside = (v <= thr) if le else (v > thr)
            if spec.when_unsure:  # NaN (off the grid) counts as inside: the conservative answer
                inside |= np.isnan(v)
            return inside, thr
        le, thr = spec.sure_test(margin)
        return ((v <= thr) if le else (v > thr)), thr


# ------------------------------------------------------------------------------------ slices


@dataclass(frozen=True)
class SetPart:
    """One table's share of a set on the slice: its values and the threshold of its test."""

    set_name: str
    table: str
    values: np.ndarray  # (nx, ny), NaN off the table's grid
    threshold: float  # the level (margins False) or the level shifted by ε to the safe side
    varies: bool  # False where the table does not depend on the plotted axes


@dataclass(frozen=True)
class RegionSlice:
    """The sets and regions of an artifact on a 2D raster (arrays indexed [ix, iy])."""

    model: str
    axes: tuple[str, str]
    units: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    at: dict[str, float]  # the fixed values asked for (or defaulted)
    at_used: dict[str, dict[str, float]]  # table -> the fixed values it was evaluated at
    method: str
    margins: bool
    raster: str  # "nodes" or "uniform"
    reference: str | None  # the table whose nodes make the raster ("nodes")
    masks: dict[str, np.ndarray]  # set name -> bool (nx, ny)
    parts: tuple[SetPart, ...]
    region: np.ndarray  # int8 (nx, ny), codes of REGION_NAMES
    conflicts: int  # cells in both TTF2D and φ_safer
    delta: float
    meta: dict = field(default_factory=dict)

    def shares(self) -> dict[str, float]:
        """Fraction of the raster cells in each region (REGION_NAMES order)."""
        n = self.region.size
        return {name: float((self.region == k).sum()) / n for k, name in enumerate(REGION_NAMES)}

    def counts(self) -> dict[str, int]:
        """Raster cells in each region."""
        return {name: int((self.region == k).sum()) for k, name in enumerate(REGION_NAMES)}

    def fixed_text(self) -> str:
        """The fixed values as a line, saying how they were applied."""
        vals: dict[str, set] = {}
        for used in self.at_used.values():
            for k, v in used.items():
                vals.setdefault(k, set()).add(round(v, 12))
        if not vals:
            return ""
        parts = []
        for k in sorted(vals, key=lambda a: list(self.at).index(a) if a in self.at else 0):
            vs = sorted(vals[k])
            unit = self.meta.get("units", {}).get(k, "")
            u = "" if unit in ("", "1") else f" {unit}"
            shown = _fmt(vs[0]) if len(vs) == 1 else "/".join(_fmt(v) for v in vs)
            parts.append(f"{k} = {shown}{u}")
        how = "nearest node" if self.method == "nearest" else "interpolated"
        return ", ".join(parts) + f" ({how})"


def region_slice(
    art: Any,
    axes: Sequence[str] | None = None,
    at: Mapping[str, float] | None = None,
    *,
    table: str | None = None,
    method: str = "nearest",
    resolution: Any = None,
    lims: Mapping[str, tuple[float, float]] | None = None,
    margins: bool = True,
) -> RegionSlice:
    """The regions of `art` (path, Artifact or LoadedArtifact) on the plane of two state `axes`.

    table: use this table's range and (with resolution="nodes") its nodes as the raster. See the
    module docstring for `at`, `method`, `resolution` and `margins`; lims: {axis: (lo, hi)} window.
    Raises ConfigError naming the field for unknown axes, values off every table, bad options.
    """
    la = _loaded(art)
    if method not in METHODS:
        raise ConfigError("method", f"must be one of {METHODS}, got {method!r}")
    state = tuple(la.axes)
    set_tables = [t for t in la.tables.values() if t.sets]
    if not set_tables:
        raise ConfigError(
            "artifact", "encodes no sets: nothing to shade (use plot_table)", source=la.path
        )
    ref = None
    if table is not None:
        if table not in la.tables:
            raise ConfigError("table", f"no table {table!r}; tables: {list(la.tables)}")
        ref = la.tables[table]
    if axes is None:
        axes = ref.grid.axes[:2] if ref is not None else state[:2]
    plane = _check_axes(axes, state, 2, "the artifact's state")
    if ref is not None and not all(a in ref.grid.axes for a in plane):
        raise ConfigError(
            "axes", f"table {table!r} has axes {list(ref.grid.axes)}, not {list(plane)}"
        )
    at_v = _check_at(at, plane, state, set_tables, "the artifact's state")
    lim = _check_lims(lims, plane)
    # the window: the range of the tables holding the DM's sets (extra sets are drawn where they are)
    main = [t for t in set_tables if any(s in t.sets for s in _WELL_KNOWN)] or set_tables
    for a in plane:
        if a not in lim and not any(a in t.grid.axes for t in main):
            main = set_tables
    x, y, kind, ref_used = _raster(plane, main, lim, resolution, ref)
    by_set: dict[str, list[tuple[Table, SetSpec]]] = {}
    for t in set_tables:
        for s, spec in t.sets.items():
            by_set.setdefault(s, []).append((t, spec))
    masks: dict[str, np.ndarray] = {}
    parts: list[SetPart] = []
    at_used: dict[str, dict[str, float]] = {}
    cache: dict[str, np.ndarray] = {}
    for s, members in by_set.items():
        union = bool(members[0][1].when_unsure)
        acc = None
        for t, spec in members:
            if t.name not in cache:
                cache[t.name], at_used[t.name] = _evaluate(la, t, plane, x, y, at_v, method)
            v = cache[t.name]
            ok, thr = _sure(v, spec, t.margin, margins)
            if margins and spec.when_unsure:  # ok = surely outside: the part's set is ~ok
                ok = ~ok
            acc = ok if acc is None else (acc | ok if union else acc & ok)
            parts.append(SetPart(s, t.name, v, thr, any(a in t.grid.axes for a in plane)))
        masks[s] = acc
    shape = (x.size, y.size)
    full, none = np.ones(shape, bool), np.zeros(shape, bool)
    safe = masks.get("phi_safe", full)
    ttf = masks.get("ttf2d", none)
    safer = masks.get("phi_safer", none)
    region = np.where(safe, np.where(ttf, 1, np.where(safer, 3, 2)), 0).astype(np.int8)
    units = tuple(_unit_of(set_tables, a) for a in plane)
    return RegionSlice(
        model=la.model,
        axes=plane,  # type: ignore[arg-type]
        units=units,  # type: ignore[arg-type]
        x=x,
        y=y,
        at=at_v,
        at_used={k: v for k, v in at_used.items() if v},
        method=method,
        margins=margins,
        raster=kind,
        reference=None if ref_used is None else ref_used.name,
        masks=masks,
        parts=tuple(parts),
        region=region,
        conflicts=int((ttf & safer).sum()),
        delta=la.delta,
        meta={
            "map": la.artifact.meta.get("map"),
            "padded": {
                k: la.artifact.meta[k]
                for k in ("planner_obstacles", "phi_safe_inflated_obstacles")
                if isinstance(la.artifact.meta.get(k), list)
            },
            "units": {a: _unit_of(list(la.tables.values()), a) for a in state},
            "descriptions": {s: m[0][1].description for s, m in by_set.items()},
            "time_unit": "steps" if la.artifact.meta.get("time_unit") == "plant step" else "s",
        },
    )


# ------------------------------------------------------------------------------------ drawing


def _new_axes(ax: Any, figsize: tuple[float, float], projection: str | None = None) -> Any:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=figsize)
    return fig.add_subplot(111, projection=projection)


def _edges(c: np.ndarray) -> tuple[float, float]:
    if c.size < 2:
        return float(c[0]) - 0.5, float(c[0]) + 0.5
    return float(c[0] - (c[1] - c[0]) / 2), float(c[-1] + (c[-1] - c[-2]) / 2)


def draw_obstacles(
    ax: Any,
    meta: Mapping[str, Any],
    plane: Sequence[str],
    at: Mapping[str, float],
    *,
    padded: bool = True,
) -> int:
    """Draw a stored map's boxes on a workspace slice; returns how many were drawn.

    meta: the artifact's meta (its "map": {"obstacles": [{"name", "min", "max"}], "bounds"}) or a
    RegionSlice.meta. Only when both plotted axes are workspace axes (p_x, p_y, p_z or x, y, z).
    A box is filled where the slice crosses it (the fixed workspace axis inside the box's extent)
    and outlined (dotted) where it lies above or below the slice. With `padded`, the boxes padded
    for the planner and inflated by the TEB (meta "planner_obstacles", "phi_safe_inflated_obstacles")
    are outlined too.
    """
    from matplotlib.patches import Rectangle

    wmap = meta.get("map")
    if not isinstance(wmap, Mapping) or not all(a in WORKSPACE_DIMS for a in plane):
        return 0
    i, j = WORKSPACE_DIMS[plane[0]], WORKSPACE_DIMS[plane[1]]
    fixed = {WORKSPACE_DIMS[a]: v for a, v in at.items() if a in WORKSPACE_DIMS}
    drawn = 0
    bounds = wmap.get("bounds")
    if isinstance(bounds, Mapping) and "min" in bounds and "max" in bounds:
        lo, hi = bounds["min"], bounds["max"]
        ax.add_patch(
            Rectangle(
                (lo[i], lo[j]),
                hi[i] - lo[i],
                hi[j] - lo[j],
                fill=False,
                ec="#424242",
                lw=1.2,
                ls="-",
                zorder=3,
            )
        )
    first = True
    for ob in wmap.get("obstacles", []):
        lo, hi = ob["min"], ob["max"]
        crosses = all(lo[k] <= v <= hi[k] for k, v in fixed.items() if k not in (i, j))
        kw = (
            {"fc": "#5f5f5f", "ec": "k", "lw": 1.0, "alpha": 0.9}
            if crosses
            else {"fill": False, "ec": "#424242", "lw": 1.0, "ls": ":"}
        )
        ax.add_patch(
            Rectangle(
                (lo[i], lo[j]),
                hi[i] - lo[i],
                hi[j] - lo[j],
                zorder=4,
                label="obstacle (map)" if first and crosses else None,
                **kw,
            )
        )
        first = first and not crosses
        ax.text(
            (lo[i] + hi[i]) / 2,
            (lo[j] + hi[j]) / 2,
            ob.get("name", ""),
            ha="center",
            va="center",
            fontsize=7,
            color="white" if crosses else "#424242",
            zorder=5,
        )
        drawn += 1
    if padded:
        styles = {
            "planner_obstacles": ("--", "#2166ac", "padded for the planner"),
            "phi_safe_inflated_obstacles": ("-.", "#7f0000", "inflated by the TEB"),
        }
        src = meta.get("padded", meta)
        for key, (ls, color, label) in styles.items():
            boxes = src.get(key) if isinstance(src, Mapping) else None
            if not isinstance(boxes, list):
                continue
            for n, ob in enumerate(boxes):
                lo, hi = ob["min"], ob["max"]
                ax.add_patch(
                    Rectangle(
                        (lo[i], lo[j]),
                        hi[i] - lo[i],
                        hi[j] - lo[j],
                        fill=False,
                        ec=color,
                        lw=1.0,
                        ls=ls,
                        zorder=4,
                        label=label if n == 0 else None,
                    )
                )
    return drawn


def plot_regions(
    art: Any,
    axes: Sequence[str] | None = None,
    at: Mapping[str, float] | None = None,
    *,
    table: str | None = None,
    method: str = "nearest",
    resolution: Any = None,
    lims: Mapping[str, tuple[float, float]] | None = None,
    margins: bool = True,
    contours: bool = True,
    obstacles: bool = True,
    legend: bool = True,
    title: str | None = None,
    extra_handles: Sequence[Any] = (),
    ax: Any = None,
) -> tuple[Any, RegionSlice]:
    """Shade the regions of a slice (see `region_slice`), draw the set boundaries and the map.

    Returns (matplotlib Axes, RegionSlice). The regions are drawn cell by cell without smoothing
    (pcolormesh, no antialiasing), so pixel areas are raster-cell areas; the set boundaries are the
    zero level sets of (table value − threshold) of every table that varies over the plane.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    sl = region_slice(
        art, axes, at, table=table, method=method, resolution=resolution, lims=lims, margins=margins
    )
    ax = _new_axes(ax, (10.0, 5.6))
    cmap = ListedColormap(list(REGION_COLORS))
    ax.pcolormesh(
        sl.x,
        sl.y,
        sl.region.T,
        cmap=cmap,
        vmin=-0.5,
        vmax=3.5,
        shading="nearest",
        antialiased=False,
        rasterized=True,
        zorder=1,
    )
    ax.set_xlim(*_edges(sl.x))
    ax.set_ylim(*_edges(sl.y))
    handles: list[Any] = []
    shares = sl.shares()
    for k, name in enumerate(REGION_NAMES):
        if name == "unsafe" and "phi_safe" not in sl.masks:
            continue
        if name == "switch" and "ttf2d" not in sl.masks:
            continue
        if name == "hand_back" and "phi_safer" not in sl.masks:
            continue
        handles.append(
            Patch(color=REGION_COLORS[k], label=f"{REGION_LABELS[k]} ({shares[name]:.1%})")
        )
    if contours:
        extra = 0
        shown = set()
        for p in sl.parts:
            if not p.varies:
                continue
            z = p.values - p.threshold
            finite = z[np.isfinite(z)]
            if finite.size == 0 or finite.min() >= 0 or finite.max() <= 0:
                continue
            if p.set_name in SET_COLORS:
                color, ls, lw = SET_COLORS[p.set_name], "-", 1.3
            else:
                color, ls, lw = _EXTRA_COLORS[extra % len(_EXTRA_COLORS)], "--", 1.6
                if p.set_name not in shown:
                    extra += 1
            ax.contour(
                sl.x,
                sl.y,
                np.where(np.isfinite(z), z, np.nan).T,
                levels=[0.0],
                colors=[color],
                linewidths=lw,
                linestyles=ls,
                zorder=2,
            )
            if p.set_name not in shown:
                shown.add(p.set_name)
                label = f"boundary of {p.set_name}"
                if p.set_name not in SET_COLORS:
                    desc = sl.meta["descriptions"].get(p.set_name, "")
                    label += f" ({_short(desc)})" if desc else ""
                handles.append(Line2D([], [], color=color, ls=ls, lw=lw, label=label))
    if obstacles and draw_obstacles(ax, sl.meta, sl.axes, sl.at):
        handles.append(Patch(fc="#5f5f5f", ec="k", label="obstacle (map)"))
        for key, (ls, color, label) in {
            "planner_obstacles": ("--", "#2166ac", "obstacle padded for the planner"),
            "phi_safe_inflated_obstacles": ("-.", "#7f0000", "obstacle inflated by the TEB"),
        }.items():
            if key in sl.meta.get("padded", {}):
                handles.append(Line2D([], [], color=color, ls=ls, label=label))
    ax.set_xlabel(axis_label(sl.axes[0], sl.units[0]))
    ax.set_ylabel(axis_label(sl.axes[1], sl.units[1]))
    if title is None:
        title = f"{sl.model}: regions over ({sl.axes[0]}, {sl.axes[1]}), {_delta_text(sl.delta, sl.meta['time_unit'])}"
        fixed = sl.fixed_text()
        title += ("\n" + fixed) if fixed else ""
        if not sl.margins:
            title += "  [margins off]"
    ax.set_title(title, fontsize=10)
    if legend:
        ax.legend(
            handles=handles + list(extra_handles),
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize=8,
            framealpha=0.95,
            borderaxespad=0.0,
        )
    return ax, sl


# ------------------------------------------------------------------------------------ tables


@dataclass(frozen=True)
class TableSlice:
    """One table's values on a 2D raster (arrays indexed [ix, iy]); NaN off its grid."""

    table: str
    kind: str
    axes: tuple[str, str]
    units: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    values: np.ndarray
    at_used: dict[str, float]
    method: str
    channel: str | None


def table_slice(
    art: Any,
    table: str,
    axes: Sequence[str] | None = None,
    at: Mapping[str, float] | None = None,
    *,
    channel: str | int | None = None,
    method: str = "nearest",
    resolution: Any = "nodes",
) -> TableSlice:
    """Any table's values over two of its own axes, the others fixed (nearest node or interpolated).

    resolution "nodes" (default) samples the table's nodes; an integer a uniform mesh (multilinear
    or nearest-node lookup as the table says). Control tables need `channel` (name or index) when
    they have more than one.
    """
    la = _loaded(art)
    if method not in METHODS:
        raise ConfigError("method", f"must be one of {METHODS}, got {method!r}")
    if table not in la.tables:
        raise ConfigError("table", f"no table {table!r}; tables: {list(la.tables)}")
    t = la.tables[table]
    if t.grid.ndim < 2:
        raise ConfigError(
            "table", f"table {table!r} has one axis {list(t.grid.axes)}; a slice needs two"
        )
    plane = _check_axes(
        axes if axes is not None else t.grid.axes[:2], t.grid.axes, 2, f"table {table!r}"
    )
    at_v = _check_at(at, plane, t.grid.axes, [t], f"table {table!r}")
    x, y, _, _ = _raster(plane, [t], {}, resolution, t)
    ch = None
    if t.channels:
        if channel is None and len(t.channels) == 1:
            channel = 0
        if isinstance(channel, str):
            if channel not in t.channels:
                raise ConfigError(
                    "channel", f"no channel {channel!r}; channels: {list(t.channels)}"
                )
            channel = t.channels.index(channel)
        if not isinstance(channel, int) or not 0 <= channel < len(t.channels):
            raise ConfigError(
                "channel", f"name one of the channels {list(t.channels)}, got {channel!r}"
            )
        ch = t.channels[channel]
    X, Y = np.meshgrid(x, y, indexing="ij")
    cols, used = [], {}
    for a in t.grid.axes:
        if a == plane[0]:
            cols.append(X)
        elif a == plane[1]:
            cols.append(Y)
        else:
            v = _nearest_node(t, a, at_v[a]) if method == "nearest" else at_v[a]
            used[a] = v
            cols.append(np.full(X.shape, v))
    pts = np.stack(cols, axis=-1)
    if t.channels:
        vals = np.asarray(la.control(pts, table), dtype=np.float64)[..., channel]
    elif t.kind == "time_to_failure" and resolution == "nodes" and method == "nearest":
        idx = tuple(
            slice(None) if a in plane else t.grid.coordinates[i].tolist().index(used[a])
            for i, a in enumerate(t.grid.axes)
        )
        vals = np.asarray(t.values[idx], dtype=np.float64)  # +inf kept exactly
        if t.grid.axes.index(plane[0]) > t.grid.axes.index(plane[1]):
            vals = vals.T
    else:
        vals = np.asarray(la.value(table, pts), dtype=np.float64)
    units = (t.grid.units[t.grid.axes.index(plane[0])], t.grid.units[t.grid.axes.index(plane[1])])
    return TableSlice(table, t.kind, plane, units, x, y, vals, used, method, ch)  # type: ignore[arg-type]


def plot_table(
    art: Any,
    table: str,
    axes: Sequence[str] | None = None,
    at: Mapping[str, float] | None = None,
    *,
    channel: str | int | None = None,
    method: str = "nearest",
    resolution: Any = "nodes",
    obstacles: bool = True,
    title: str | None = None,
    ax: Any = None,
) -> tuple[Any, TableSlice]:
    """A heat map of one table's slice with a labelled colour bar and the levels of its sets.

    Time-to-failure tables show +inf ("never within the horizon") in white. Returns (Axes, TableSlice).
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    la = _loaded(art)
    ts = table_slice(la, table, axes, at, channel=channel, method=method, resolution=resolution)
    t = la.tables[table]
    ax = _new_axes(ax, (8.4, 5.6))
    cmap = {"time_to_failure": "magma", "control": "coolwarm", "error_bound": "cividis"}.get(
        t.kind, "viridis"
    )
    cm = plt.get_cmap(cmap).with_extremes(bad="white")
    shown = np.ma.masked_invalid(ts.values)
    mesh = ax.pcolormesh(ts.x, ts.y, shown.T, cmap=cm, shading="nearest", rasterized=True)
    ax.set_xlim(*_edges(ts.x))
    ax.set_ylim(*_edges(ts.y))
    cb = ax.figure.colorbar(mesh, ax=ax, pad=0.02)
    vunits = (
        t.attrs.get("value_units")
        or t.attrs.get("units")
        or ("s" if t.kind == "time_to_failure" else "")
    )
    vunits = str(vunits).split(" (")[0]
    cb.set_label(
        f"{table}{'[' + ts.channel + ']' if ts.channel else ''}"
        + (f" [{vunits}]" if vunits else "")
    )
    handles: list[Any] = []
    for k, (s, spec) in enumerate(t.sets.items()):
        z = ts.values - spec.level
        f = z[np.isfinite(z)]
        if f.size and f.min() < 0 < f.max():
            color = "white" if cmap in ("viridis", "magma") else "k"
            ls = ("-", "--", ":")[k % 3]
            ax.contour(ts.x, ts.y, z.T, levels=[0.0], colors=[color], linewidths=1.4, linestyles=ls)
            handles.append(Line2D([], [], color=color, ls=ls, label=f"{s}: level {spec.level:g}"))
    if not t.sets and t.kind == "value":
        f = ts.values[np.isfinite(ts.values)]
        if f.size and f.min() < 0 < f.max():
            ax.contour(ts.x, ts.y, ts.values.T, levels=[0.0], colors=["white"], linewidths=1.2)
            handles.append(Line2D([], [], color="white", label="zero level set"))
    if t.kind == "time_to_failure" and np.isinf(ts.values).any():
        handles.append(Patch(fc="white", ec="k", label="never within the horizon (+inf)"))
    if obstacles and draw_obstacles(ax, la.artifact.meta, ts.axes, ts.at_used, padded=False):
        handles.append(Patch(fc="#5f5f5f", ec="k", label="obstacle (map)"))
    ax.set_xlabel(axis_label(ts.axes[0], ts.units[0]))
    ax.set_ylabel(axis_label(ts.axes[1], ts.units[1]))
    if title is None:
        title = f"{la.model}: table {table} ({t.kind})"
        if ts.at_used:
            how = "nearest node" if method == "nearest" else "interpolated"
            title += (
                "\n" + ", ".join(f"{k} = {_fmt(v)}" for k, v in ts.at_used.items()) + f" ({how})"
            )
    ax.set_title(title, fontsize=10)
    if handles:
        leg = ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
        leg.get_frame().set_facecolor("#d9d9d9")
    return ax, ts


# ------------------------------------------------------------------------------------ 3D


@dataclass(frozen=True)
class Isosurface:
    """A closed triangle mesh of one set over three axes (vertices in axis units)."""

    set_name: str
    table: str
    axes: tuple[str, str, str]
    verts: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    threshold: float
    node_volume: float  # trapezoid-rule volume of the set from the node values
    at_used: dict[str, float]

    @property
    def volume(self) -> float:
        """Enclosed volume of the mesh (divergence theorem; the mesh is closed by padding)."""
        v = self.verts[self.faces]
        return float(abs(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum()) / 6.0)


def isosurface(
    art: Any,
    set_name: str | None = None,
    axes: Sequence[str] | None = None,
    at: Mapping[str, float] | None = None,
    *,
    table: str | None = None,
    method: str = "nearest",
    margins: bool = True,
    ax: Any = None,
    color: str | None = None,
    title: str | None = None,
) -> tuple[Any, Isosurface]:
    """3D view of one set's boundary over three of a table's axes (scikit-image marching cubes).

    set_name: the set to show (default: the first of ttf2d, phi_safer, phi_safe held by a table of
    at least three axes); table: which of its tables (default: the first with >= 3 axes). The set
    is meshed on the table's nodes (the other axes fixed at the nearest node, or interpolated),
    padded by one node outside the set so the surface closes at the grid's edge.
    """
    la = _loaded(art)
    if method not in METHODS:
        raise ConfigError("method", f"must be one of {METHODS}, got {method!r}")
    cands = [t for t in la.tables.values() if t.sets and t.grid.ndim >= 3]
    if table is not None:
        if table not in la.tables:
            raise ConfigError("table", f"no table {table!r}; tables: {list(la.tables)}")
        if la.tables[table].grid.ndim < 3:
            raise ConfigError(
                "table",
                f"table {table!r} has {la.tables[table].grid.ndim} axes; an isosurface needs 3",
            )
        cands = [la.tables[table]]
    if set_name is None:
        names = [s for s in ("ttf2d", "phi_safer", "phi_safe") if any(s in t.sets for t in cands)]
        names += [s for t in cands for s in t.sets if s not in names]
        if not names:
            raise ConfigError(
                "set", "no table with three or more axes encodes a set", source=la.path
            )
        set_name = names[0]
    hold = [t for t in cands if set_name in t.sets]
    if not hold:
        raise ConfigError("set", f"no table with >= 3 axes encodes {set_name!r}", source=la.path)
    t = hold[0]
    spec = t.sets[set_name]
    plane = _check_axes(
        axes if axes is not None else t.grid.axes[:3], t.grid.axes, 3, f"table {t.name!r}"
    )
    at_v = _check_at(at, plane, t.grid.axes, [t], f"table {t.name!r}")
    try:
        from skimage.measure import marching_cubes
    except ImportError as exc:  # pragma: no cover - optional dependency
        raise ImportError("isosurface needs scikit-image: pip install 'hjreach[plot]'") from exc
    coords = [t.grid.coordinates[t.grid.axes.index(a)] for a in plane]
    mesh = np.meshgrid(*coords, indexing="ij")
    cols, used = [], {}
    for a in t.grid.axes:
        if a in plane:
            cols.append(mesh[plane.index(a)])
        else:
            v = _nearest_node(t, a, at_v[a]) if method == "nearest" else at_v[a]
            used[a] = v
            cols.append(np.full(mesh[0].shape, v))
    vals = np.asarray(la.value(t.name, np.stack(cols, axis=-1)), dtype=np.float64)
    if margins and spec.when_unsure is not None:
        le, thr = spec.sure_test(t.margin)
        if spec.when_unsure:  # the test is "surely outside": the set's own threshold is the same
            le = not le
    else:
        le, thr = spec.holds == "le", spec.level
    # F <= 0 inside the set (as drawn), F > 0 outside
    F = (vals - thr) if le else (thr - vals)
    F = np.nan_to_num(F, nan=1.0, posinf=1e30, neginf=-1e30)
    inside = F <= 0 if le else F < 0
    if t.interpolation == "nearest":
        # a cell table is constant on each node's box: mesh the indicator, whose level runs
        # halfway between nodes (the box faces), not the jump's interpolated zero
        F = np.where(inside, -0.5, 0.5)
    w = np.ones(F.shape)
    for d in range(3):
        sh = [1, 1, 1]
        sh[d] = F.shape[d]
        wd = np.ones(F.shape[d])
        wd[0] = wd[-1] = 0.5
        w = w * wd.reshape(sh)
    dx = np.array([c[1] - c[0] for c in coords])
    node_volume = float((w * inside).sum() * dx.prod())
    big = 1e4 * max(float(np.abs(F).max()), 1.0)  # the closing cap sits within 1e-4 dx of the edge
    Fp = np.pad(F, 1, constant_values=big)
    if not (Fp.min() < 0 < Fp.max()):
        raise ConfigError(
            "set", f"{set_name!r} is empty on this slice of table {t.name!r}: no surface"
        )
    verts, faces, _, _ = marching_cubes(Fp, level=0.0, spacing=tuple(dx))
    verts = verts + (np.array([c[0] for c in coords]) - dx)
    ax = _new_axes(ax, (7.5, 6.5), projection="3d")
    col = color or _ISO_COLORS.get(set_name, "#2166ac")
    from matplotlib.colors import LightSource

    # draw the level set itself: leave out the caps the padding puts on the grid's faces
    lo3 = np.array([c[0] for c in coords])
    hi3 = np.array([c[-1] for c in coords])
    tol = 1e-6 * dx
    fv = verts[faces]  # (F, 3 vertices, 3 coords)
    cap = np.zeros(len(faces), dtype=bool)
    for d in range(3):
        cap |= (fv[:, :, d] <= lo3[d] + tol[d]).all(axis=1)  # between the edge node and the pad
        cap |= (fv[:, :, d] >= hi3[d] - tol[d]).all(axis=1)
    shown = faces[~cap] if (~cap).any() else faces
    ax.plot_trisurf(
        verts[:, 0],
        verts[:, 1],
        shown,
        verts[:, 2],
        color=col,
        shade=True,
        lightsource=LightSource(azdeg=315, altdeg=35),
        linewidth=0,
        antialiased=True,
        alpha=0.9,
    )
    for k, c in enumerate(coords):
        getattr(ax, "set_" + "xyz"[k] + "lim")(c[0], c[-1])
    units = [t.grid.units[t.grid.axes.index(a)] for a in plane]
    ax.set_xlabel(axis_label(plane[0], units[0]))
    ax.set_ylabel(axis_label(plane[1], units[1]))
    ax.set_zlabel(axis_label(plane[2], units[2]))
    if title is None:
        how = "nearest node" if method == "nearest" else "interpolated"
        fixed = ", ".join(f"{k} = {_fmt(v)}" for k, v in used.items())
        border = np.ones(inside.shape, dtype=bool)
        border[1:-1, 1:-1, 1:-1] = False
        side = "outside" if inside[border].mean() > 0.5 else "inside"
        title = (
            f"{la.model}: boundary of {set_name} (table {t.name}; the set is {side} the surface)"
            + (f"\n{fixed} ({how})" if fixed else "")
        )
    ax.set_title(title, fontsize=10)
    return ax, Isosurface(set_name, t.name, plane, verts, faces, thr, node_volume, used)  # type: ignore[arg-type]


__all__ = [
    "REGION_COLORS",
    "REGION_LABELS",
    "REGION_NAMES",
    "Isosurface",
    "RegionSlice",
    "SetPart",
    "TableSlice",
    "axis_label",
    "draw_obstacles",
    "isosurface",
    "plot_regions",
    "plot_table",
    "region_slice",
    "table_slice",
]
