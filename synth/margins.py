"""Conservative margins epsilon for value tables (numpy only; FORMAT.md "Margins").

A lookup's "safe" answer needs the interpolated value I(s) to clear the set's level by epsilon, where
epsilon bounds |V_true(s) - I(s)| for every s on the grid. The bound is a sum of terms:

- interpolation: the multilinear interpolant at s is a convex combination sum_k w_k V(c_k) of its
  cell's corners, w_k = prod_i (f_i or 1 - f_i), f_i in [0, 1] the position in the cell. If V is
  Lipschitz with constant L_i along axis i, |V(s) - V(c_k)| <= sum_i L_i |s_i - c_k,i|, hence
  |V(s) - I(s)| <= sum_i L_i * sum_k w_k |s_i - c_k,i| = sum_i L_i * 2 f_i (1 - f_i) dx_i
  <= sum_i L_i dx_i / 2. (One Euclidean constant L gives L * half the cell diagonal.) Evaluated per
  cell with local slopes and maximised over the cells near the sets' level (`interpolation_term`).
- discretization: the solver's own error at the nodes, from the gap between two resolutions and the
  convergence order observed on a third (`observed_order`, Richardson: error <= gap / (2^p - 1));
  an estimate, stated as such in `margin_source`, which the audit (`synth.audit`) then tests.
- command hold: while a command is held for one controller period the state moves by at most
  |f_i|max * period along axis i, so V moves by at most sum_i L_i |f_i|max * period.
- float32 storage: rounding to float32 moves each value by at most max|V| * 2^-24.

Each helper returns a `MarginTerm`; `combine` sums them into a `Margin` whose `total` and `source`
the pipeline stores as `Table.margin` and `Table.margin_source`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.artifact import Grid, Table
from hjreach.errors import ConfigError


@dataclass(frozen=True)
class MarginTerm:
    """One term of a margin: its name, value (value units, >= 0) and how it was obtained."""

    name: str
    value: float
    how: str

    def __post_init__(self) -> None:
        v = float(self.value)
        if not np.isfinite(v) or v < 0:
            raise ConfigError(
                f"margin term '{self.name}'", f"must be finite and >= 0, got {self.value}"
            )
        object.__setattr__(self, "value", v)


@dataclass(frozen=True)
class Margin:
    """A margin epsilon = the sum of its terms. `source` is the text for `Table.margin_source`."""

    terms: tuple[MarginTerm, ...]

    @property
    def total(self) -> float:
        return float(sum(t.value for t in self.terms))

    @property
    def components(self) -> dict[str, float]:
        return {t.name: t.value for t in self.terms}

    @property
    def source(self) -> str:
        if not self.terms:
            return "no margin terms (epsilon = 0)"
        return f"epsilon = {self.total:.6g} = " + " + ".join(
            f"{t.name} {t.value:.6g} ({t.how})" for t in self.terms
        )


def combine(*terms: MarginTerm) -> Margin:
    """Sum margin terms into one `Margin` (the triangle inequality: the error bounds add)."""
    for t in terms:
        if not isinstance(t, MarginTerm):
            raise ConfigError("margin term", f"expected a MarginTerm, got {type(t).__name__}")
    return Margin(tuple(terms))


def _grid_values(table_or_grid: Any, values: np.ndarray | None) -> tuple[Grid, np.ndarray]:
    if isinstance(table_or_grid, Table):
        return table_or_grid.grid, np.asarray(table_or_grid.values, dtype=np.float64)
    if isinstance(table_or_grid, Grid) and values is not None:
        v = np.asarray(values, dtype=np.float64)
        if v.shape != table_or_grid.shape:
            raise ConfigError(
                "values", f"shape {v.shape} does not match the grid {table_or_grid.shape}"
            )
        return table_or_grid, v
    raise ConfigError("table", "pass a Table, or a Grid and its values array")


def lipschitz(table_or_grid: Table | Grid, values: np.ndarray | None = None) -> np.ndarray:
    """Per-axis Lipschitz estimate L_i = max |V(x + dx_i e_i) - V(x)| / dx_i over the table.

    Periodic axes include the wrap-around pair (last node, first node). Units: value units per axis
    unit. This is the largest slope the table shows; a function steeper between nodes than at them
    is not seen (use `safety` in `interpolation_term` for extra headroom).
    """
    grid, v = _grid_values(table_or_grid, values)
    if not np.all(np.isfinite(v)):
        raise ConfigError(
            "values", "the table holds non-finite entries; a Lipschitz bound needs finite values"
        )
    out = np.empty(grid.ndim)
    for i, (dx, per) in enumerate(zip(grid.spacing, grid.periodic)):
        d = np.diff(v, axis=i)
        m = float(np.max(np.abs(d))) if d.size else 0.0
        if per:
            wrap = np.take(v, [0], axis=i) - np.take(v, [-1], axis=i)
            m = max(m, float(np.max(np.abs(wrap))))
        out[i] = m / dx
    return out


def _extend_periodic(grid: Grid, v: np.ndarray) -> np.ndarray:
    """Append the first slice after the last along each periodic axis (the wrap-around cell)."""
    for i, per in enumerate(grid.periodic):
        if per:
            v = np.concatenate([v, np.take(v, [0], axis=i)], axis=i)
    return v


def _pair_max(a: np.ndarray, axis: int, fn=np.maximum) -> np.ndarray:
    """fn of neighbouring entries along `axis` (nodes -> cells)."""
    n = a.shape[axis]
    return fn(np.take(a, range(n - 1), axis=axis), np.take(a, range(1, n), axis=axis))


def _dilate(a: np.ndarray, periodic: tuple[bool, ...]) -> np.ndarray:
    """Max over each cell and its neighbours (3 per axis; wraps on periodic axes)."""
    for i, per in enumerate(periodic):
        if a.shape[i] < 2:
            continue
        if per:
            a = np.maximum(a, np.maximum(np.roll(a, 1, axis=i), np.roll(a, -1, axis=i)))
        else:
            n = a.shape[i]
            up = np.concatenate(
                [np.take(a, range(1, n), axis=i), np.take(a, [n - 1], axis=i)], axis=i
            )
            dn = np.concatenate([np.take(a, [0], axis=i), np.take(a, range(n - 1), axis=i)], axis=i)
            a = np.maximum(a, np.maximum(up, dn))
    return a


def cell_lipschitz(
    table_or_grid: Table | Grid, values: np.ndarray | None = None, *, neighbours: bool = True
) -> list[np.ndarray]:
    """Per-cell, per-axis Lipschitz estimates L_i(C): the largest |dV|/dx_i on the 2^(d-1) edges of
    cell C parallel to axis i (and, with `neighbours`, of the adjacent cells too, so that a slope
    steeper between nodes than at the cell's own edges is still seen). Arrays of the cell shape
    (n_i - 1 per axis, n_i on a periodic axis, whose last cell wraps to the first node)."""
    grid, v = _grid_values(table_or_grid, values)
    ve = _extend_periodic(grid, v)
    out = []
    for i, dx in enumerate(grid.spacing):
        D = np.abs(np.diff(ve, axis=i)) / dx
        for j in range(grid.ndim):
            if j != i:
                D = _pair_max(D, j)
        out.append(_dilate(D, grid.periodic) if neighbours else D)
    return out


def interpolation_term(
    table_or_grid: Table | Grid,
    values: np.ndarray | None = None,
    *,
    level: float | Sequence[float] | None = None,
    slack: float = 0.0,
    safety: float = 1.0,
    neighbours: bool = True,
) -> MarginTerm:
    """Interpolation error bound: max over cells of e_C = safety * sum_i L_i(C) dx_i / 2.

    Derivation in the module docstring; L_i(C) from `cell_lipschitz`. With `level` (the level(s)
    of the sets the table encodes) the max runs only over the cells where a decision can be wrong:
    in cell C, |V_true - I| <= e_C + slack (slack = the other margin terms: discretization, command
    hold, float32), and a wrong answer needs I(s) within that distance of the level; I(s) lies in
    [min corner, max corner], so only cells with min - e_C - slack <= level <= max + e_C + slack
    matter, and epsilon = max of their e_C + slack is sound. Without `level`: every cell.
    """
    if not safety >= 1.0:
        raise ConfigError("safety", f"must be >= 1, got {safety}")
    if not (np.isfinite(slack) and slack >= 0):
        raise ConfigError("slack", f"must be finite and >= 0, got {slack}")
    grid, v = _grid_values(table_or_grid, values)
    Ls = cell_lipschitz(grid, v, neighbours=neighbours)
    dx = np.asarray(grid.spacing)
    e = sum(L * (h / 2) for L, h in zip(Ls, dx)) * safety
    where = "all cells"
    if level is not None:
        ve = _extend_periodic(grid, v)
        cmin, cmax = ve, ve
        for j in range(grid.ndim):
            cmin = _pair_max(cmin, j, np.minimum)
            cmax = _pair_max(cmax, j, np.maximum)
        band = np.zeros(e.shape, dtype=bool)
        for c in np.atleast_1d(np.asarray(level, dtype=float)):
            band |= (cmin - e - slack <= c) & (c <= cmax + e + slack)
        where = f"{int(band.sum())} of {band.size} cells within reach of level {np.atleast_1d(level).tolist()}"
        e = e[band] if band.any() else np.zeros(1)
    value = float(np.max(e))
    Lg = np.array([float(np.max(L)) for L in Ls])
    return MarginTerm(
        "interpolation",
        value,
        f"max over {where} of sum_i L_i(C) dx_i/2"
        + (f" x {safety:g}" if safety != 1.0 else "")
        + ", L_i(C) = max finite-difference slope on the cell"
        + (" and its neighbours" if neighbours else "")
        + f" (global max L={_fmt(Lg)}), dx={_fmt(dx)}",
    )


def _cells_to_nodes(cell: np.ndarray) -> np.ndarray:
    """Per node, the max of a per-cell quantity over the (up to 2^d) cells that share the node
    (non-periodic axes: cell array of shape n_i - 1 -> node array of shape n_i)."""
    out = cell
    for j in range(cell.ndim):
        pad = [(0, 0)] * out.ndim
        pad[j] = (1, 1)
        out = _pair_max(np.pad(out, pad, constant_values=0.0), j)
    return out


def richardson_factor(order: float, refinement: float = 2.0) -> float:
    """1 / (r^p - 1): the fine table's error per unit of the fine-coarse gap (Richardson)."""
    if not (np.isfinite(order) and order > 0):
        raise ConfigError("order", f"must be finite and > 0, got {order}")
    return 1.0 / (refinement**order - 1.0)


@dataclass(frozen=True)
class OrderEstimate:
    """The convergence order observed from three resolutions on the band around a level set.

    gap_fine = max |V_fine - V_half| and gap_coarse = max |V_half - V_quarter| over the band's
    shared nodes (max norm); observed = log2(gap_coarse / gap_fine); used = min(observed, cap) (a
    higher order seen on coarse grids is not trusted); factor = 1 / (2^used - 1). An estimate, not
    a proof: the audit (`synth.audit`) is what tests it.
    """

    table: str
    observed: float
    used: float
    gap_fine: float
    gap_coarse: float
    band: float
    nodes: tuple[int, int]

    @property
    def factor(self) -> float:
        return richardson_factor(self.used)

    def describe(self) -> str:
        return (
            f"discretization x {self.factor:.3g} = 1/(2^p - 1) for the ESTIMATED order p = {self.used:.3g} "
            f"(observed {self.observed:.3g} in the max norm on the band |V - level| <= {self.band:.3g}, "
            f"boundary node layer left out: "
            f"gaps fine-half {self.gap_fine:.4g} at {self.nodes[0]} nodes, half-quarter "
            f"{self.gap_coarse:.4g} at {self.nodes[1]} nodes; an estimate from three resolutions, not "
            f"a proof, tested by the audit)"
        )


def _interior(shape: tuple[int, ...], layers: int) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[tuple(slice(layers, n - layers) for n in shape)] = True
    return m


def _band_gap(
    fine: np.ndarray, coarse: np.ndarray, levels: np.ndarray, width: float, layers: int
) -> tuple[float, int]:
    """max |fine[shared] - coarse| over the coarse nodes within `width` of a level (either table),
    leaving out `layers` node layers at the grid boundary."""
    sl = tuple(slice(None, None, 2) for _ in range(coarse.ndim))
    f = fine[sl]
    near = np.zeros(coarse.shape, bool)
    for c in levels:
        near |= (np.abs(coarse - c) <= width) | (np.abs(f - c) <= width)
    near &= _interior(coarse.shape, layers)
    if not near.any():
        return 0.0, 0
    return float(np.max(np.abs(f - coarse)[near])), int(near.sum())


def observed_order(
    fine: np.ndarray,
    half: np.ndarray,
    quarter: np.ndarray,
    *,
    level: float | Sequence[float] = 0.0,
    band: float | None = None,
    table: str = "table",
    min_order: float = 0.3,
    max_order: float = 1.0,
    boundary_layers: int = 1,
) -> OrderEstimate:
    """Estimate the convergence order on the band the DM reads, from three nested resolutions.

    fine (n points per axis, n - 1 divisible by 4), half ((n - 1)/2 + 1) and quarter
    ((n - 1)/4 + 1) are the same problem solved at three spacings. The band: the shared nodes
    within `band` of a level in either table of the pair (default: the largest half-quarter gap,
    the widest region where the coarse solves' sign can differ, widened if need be to hold the 2^d
    quarter nodes nearest the level), less `boundary_layers` node
    layers at the grid's faces, whose values the ghost-cell extrapolation rather than the scheme
    sets (their own gaps still enter e(x) node by node in `node_error_bound`). Raises ConfigError
    naming `table` if the order is below `min_order` (the gaps do not shrink as the grid is
    refined, so a Richardson bound would be meaningless) or cannot be measured.
    """
    v = np.asarray(fine, float)
    h = np.asarray(half, float)
    q = np.asarray(quarter, float)
    want_h = tuple((n - 1) // 2 + 1 for n in v.shape)
    want_q = tuple((n - 1) // 2 + 1 for n in want_h)
    if any((n - 1) % 4 for n in v.shape) or h.shape != want_h or q.shape != want_q:
        raise ConfigError(
            table,
            f"the order estimate needs nested grids with n - 1 divisible by 4: fine {v.shape}, "
            f"half {h.shape} (want {want_h}), quarter {q.shape} (want {want_q})",
        )
    levels = np.atleast_1d(np.asarray(level, dtype=float))
    if band is None:
        d = np.abs(h[tuple(slice(None, None, 2) for _ in h.shape)] - q)
        inner = _interior(q.shape, boundary_layers)
        band = float(np.max(d[inner], initial=0.0))
        # at least the 2^d interior quarter nodes nearest the level (one cell's worth) are in it
        dist = np.min(np.abs(q[inner][:, None] - levels[None]), axis=1)
        if dist.size:
            band = max(band, float(np.sort(dist)[min(2**q.ndim, dist.size) - 1]))
    g_f, n_f = _band_gap(v, h, levels, band, boundary_layers)
    g_c, n_c = _band_gap(h, q, levels, band, boundary_layers)
    if n_f == 0 or n_c == 0:
        raise ConfigError(
            table, f"no node within {band:.3g} of the level {levels.tolist()}: no order to estimate"
        )
    if g_f <= 0.0:
        observed = np.inf if g_c > 0 else 0.0
    else:
        observed = float(np.log2(g_c / g_f)) if g_c > 0 else -np.inf
    if not observed >= min_order:
        raise ConfigError(
            table,
            f"refused: the observed convergence order on the band |V - level| <= {band:.3g} is "
            f"{observed:.3g} < {min_order:g} (max gap fine-half {g_f:.4g}, half-quarter {g_c:.4g}); "
            "the solve is not converging there, so no discretization bound can be derived. Refine the "
            "grid or change the scheme.",
        )
    return OrderEstimate(
        table, float(observed), float(min(observed, max_order)), g_f, g_c, float(band), (n_f, n_c)
    )


@dataclass(frozen=True)
class NodeBound:
    """A per-node error bound e(x) (value units, shape of the table) and its named parts."""

    total: np.ndarray
    parts: dict[str, np.ndarray]

    def describe(self, band: np.ndarray | None = None) -> str:
        sel = band if band is not None and band.any() else np.ones(self.total.shape, bool)
        return "; ".join(
            f"{name} max {float(a.max()):.4g}, median near the level {float(np.median(a[sel])):.4g}"
            for name, a in self.parts.items()
        )


def node_error_bound(
    grid: Grid,
    values: np.ndarray,
    *,
    coarse: np.ndarray | None = None,
    f_bound: Sequence[float] | None = None,
    period: float | None = None,
    order: OrderEstimate | float = 1.0,
) -> NodeBound:
    """Per-node error bound e(x) for shipping a table as V - e (FORMAT.md "Margins").

    Every part is a per-cell bound b(C) put on the nodes as e(x) = max over the cells C at x; then
    every corner of C carries at least b(C), and for s in C the shipped interpolant satisfies
    I(V - e)(s) = I(V)(s) - sum_k w_k e(c_k) <= I(V)(s) - b(C) (the weights sum to 1). Parts:

    - interpolation: b(C) = sum_i L_i(C) dx_i / 2, L_i(C) the largest slope on C's edges along i;
    - command hold (with `f_bound`, `period`): b(C) = sum_i L_i(N(C)) |f_i|max T, the slopes taken
      over C and its neighbours (`cell_lipschitz(neighbours=True)`), since a state held for T moves
      at most |f_i|max T <= dx_i along axis i and so stays within the neighbouring cells;
    - discretization (with `coarse`, the same problem at half resolution, (n - 1)/2 + 1 points per
      axis): b(C) = max |V - V_half| over the corners of the half-resolution cell holding C, times
      the Richardson factor 1 / (2^p - 1) of the convergence order p (`order`: an `OrderEstimate`
      from `observed_order`, or a number). An error C h^p gives V_half - V = C h^p (2^p - 1), so
      the fine table's error is the gap / (2^p - 1): the gap itself only for p = 1, and
      2.4 x the gap at p = 0.5. The order is an estimate from three resolutions, not a proof.

    The parts add (triangle inequality) in `total`. A selection of "cells near the level" by one part
    only would be unsound: a cell whose corners clear the level by more than the interpolation term
    but less than the total can flip. Here nothing is selected: every node carries its whole bound.
    """
    if any(grid.periodic):
        raise ConfigError("grid", "node_error_bound supports non-periodic grids only")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != grid.shape:
        raise ConfigError("values", f"shape {v.shape} does not match the grid {grid.shape}")
    dx = np.asarray(grid.spacing)
    parts: dict[str, np.ndarray] = {}
    own = cell_lipschitz(grid, v, neighbours=False)
    parts["interpolation"] = _cells_to_nodes(sum(L * (h / 2) for L, h in zip(own, dx)))
    if (f_bound is None) != (period is None):
        raise ConfigError("f_bound/period", "give both (for the command-hold term) or neither")
    if f_bound is not None:
        f = np.asarray(f_bound, dtype=float)
        if f.shape != (grid.ndim,) or not np.all(np.isfinite(f) & (f >= 0)):
            raise ConfigError("f_bound", f"needs {grid.ndim} finite entries >= 0, got {f_bound!r}")
        if not (np.isfinite(period) and period > 0):
            raise ConfigError("period", f"must be finite and > 0, got {period}")
        if np.any(f * period > dx):
            raise ConfigError(
                "period",
                f"a held command moves the state up to |f|max T = {_fmt(f * period)} per axis, more "
                f"than one cell ({_fmt(dx)}): the neighbouring-cell slopes no longer bound the drift",
            )
        near = cell_lipschitz(grid, v, neighbours=True)
        parts["command hold"] = _cells_to_nodes(sum(L * fi for L, fi in zip(near, f)) * period)
    if coarse is not None:
        c = np.asarray(coarse, dtype=np.float64)
        sl = tuple(slice(None, None, 2) for _ in range(v.ndim))
        if c.shape != v[sl].shape or any((n - 1) % 2 for n in v.shape):
            raise ConfigError(
                "coarse",
                f"must be the half-resolution table ((n - 1)/2 + 1 points per axis, n odd): "
                f"got {c.shape} for a fine table {v.shape}",
            )
        gap = np.abs(v[sl] - c)
        for j in range(gap.ndim):  # coarse nodes -> coarse cells (max over corners)
            gap = _pair_max(gap, j)
        disc = _cells_to_nodes(gap)  # coarse cells -> coarse nodes
        for j in range(v.ndim):  # coarse nodes -> fine nodes (max of the enclosing coarse nodes)
            idx = np.arange(v.shape[j])
            disc = np.maximum(disc.take(idx // 2, axis=j), disc.take((idx + 1) // 2, axis=j))
        factor = order.factor if isinstance(order, OrderEstimate) else richardson_factor(order)
        parts["discretization"] = disc * factor
    return NodeBound(sum(parts.values()), parts)


def sound_time_to_failure(
    grid: Grid,
    values: np.ndarray,
    coarse: np.ndarray,
    times: Sequence[float],
    *,
    f_bound: Sequence[float] | None = None,
    period: float | None = None,
    order: OrderEstimate | float = 1.0,
) -> tuple[np.ndarray, float]:
    """Time to failure on the safe side, from the avoid tube's values at its output times.

    ``values[j]`` is V(x, tau_j) of the tube (``times[0] = 0``, failure where V <= 0) and
    ``coarse[j]`` the same solve at half resolution. Each V_j - e_j(x) with e_j from
    `node_error_bound` (interpolation, command hold, discretization by the estimated `order`) is
    taken as a lower bound of the true value, as for the shipped V tables: where it is > 0 the
    node is certified to stay out of the failure set for tau_j. The table is
    T(x) = max {tau_j : V_j' - e_j' > 0 for every j' <= j} (0 where tau_1 is not certified; +inf
    where the last time is, i.e. never within the horizon). So T is never later than the true time
    to failure at a node, where the raw first crossing of V (`hjreach.solver.time_to_reach`) can be.
    The price is the output-time step: T is one of the ``times``. Between nodes the sound reading is
    the minimum over the cell's corners (every corner certified for tau_j gives the interpolant of
    V_j - e_j > 0 on the whole cell), not the nearest node. Returns (T, largest e_j on the grid).
    """
    v = np.asarray(values, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    if v.shape != (times.size, *grid.shape):
        raise ConfigError(
            "values", f"shape {v.shape} is not (len(times), *grid) = ({times.size}, *{grid.shape})"
        )
    if times.size < 2 or times[0] != 0.0 or np.any(np.diff(times) <= 0):
        raise ConfigError("times", "must start at 0 and increase")
    T = np.zeros(grid.shape)
    alive = np.ones(grid.shape, bool)
    e_max = 0.0
    for j in range(1, times.size):
        b = node_error_bound(
            grid, v[j], coarse=coarse[j], f_bound=f_bound, period=period, order=order
        )
        e_max = max(e_max, float(b.total.max()))
        alive &= v[j] - b.total > 0
        T[alive] = times[j]
    T[alive] = np.inf
    return T, e_max


def _shared_slices(coarse: Grid, fine: Grid) -> tuple[slice, ...]:
    if coarse.ndim != fine.ndim or coarse.axes != fine.axes:
        raise ConfigError("grids", f"axes differ: coarse {coarse.axes}, fine {fine.axes}")
    sl = []
    for i, ax in enumerate(coarse.axes):
        if (coarse.lo[i], coarse.hi[i], coarse.periodic[i]) != (
            fine.lo[i],
            fine.hi[i],
            fine.periodic[i],
        ):
            raise ConfigError(
                "grids", f"axis '{ax}': bounds or periodic flag differ between resolutions"
            )
        nc, nf = coarse.shape[i], fine.shape[i]
        cells_c, cells_f = (nc, nf) if coarse.periodic[i] else (nc - 1, nf - 1)
        if cells_f % cells_c:
            raise ConfigError(
                "grids",
                f"axis '{ax}': the fine grid ({nf} points) is not a refinement "
                f"of the coarse one ({nc} points); choose n_fine - 1 = r (n_coarse - 1) "
                "(periodic: n_fine = r n_coarse) so that nodes are shared",
            )
        sl.append(slice(None, None, cells_f // cells_c))
    return tuple(sl)


def discretization_term(
    coarse: Table | tuple[Grid, np.ndarray],
    fine: Table | tuple[Grid, np.ndarray],
    *,
    order: float = 1.0,
    shipped: str = "fine",
) -> MarginTerm:
    """Solver error from two resolutions: gap = max |V_fine - V_coarse| over the shared nodes.

    For a scheme converging with order p (error ~ C h^p, fine spacing = coarse / r), the error of
    the shipped table is gap / (r^p - 1) (fine) or gap * r^p / (r^p - 1) (coarse). Default p = 1:
    near the kinks of a value function first order is what WENO/ENO schemes deliver.
    """
    gc, vc = _grid_values(*coarse) if isinstance(coarse, tuple) else _grid_values(coarse, None)
    gf, vf = _grid_values(*fine) if isinstance(fine, tuple) else _grid_values(fine, None)
    if shipped not in ("fine", "coarse"):
        raise ConfigError("shipped", f"must be 'fine' or 'coarse', got {shipped!r}")
    if not order > 0:
        raise ConfigError("order", f"must be > 0, got {order}")
    sl = _shared_slices(gc, gf)
    gap = float(np.max(np.abs(vf[sl] - vc)))
    ratios = {
        (gf.shape[i] if gf.periodic[i] else gf.shape[i] - 1)
        / (gc.shape[i] if gc.periodic[i] else gc.shape[i] - 1)
        for i in range(gc.ndim)
    }
    r = min(ratios)
    if r <= 1:
        raise ConfigError(
            "grids", "the fine grid must be strictly finer than the coarse one on every axis"
        )
    rp = r**order
    factor = 1.0 / (rp - 1.0) if shipped == "fine" else rp / (rp - 1.0)
    return MarginTerm(
        "discretization",
        gap * factor,
        f"max |V_{_fmt_shape(gf.shape)} - V_{_fmt_shape(gc.shape)}| = {gap:.6g} at "
        f"{vc.size} shared nodes, x {factor:.3g} for the {shipped} table (order {order:g}, "
        f"refinement {r:g})",
    )


def hold_drift_term(
    f_bound: float | Sequence[float], period: float, lipschitz_constants: float | Sequence[float]
) -> MarginTerm:
    """Drift while a command is held: sum_i L_i |f_i|max * period.

    f_bound: bound on |ds_i/dt| per axis (axis units / s) or one bound on ||f|| with one Euclidean L;
    period: the controller period [s]; lipschitz_constants: L_i per axis (as from `lipschitz`).
    """
    f = np.atleast_1d(np.asarray(f_bound, dtype=float))
    L = np.atleast_1d(np.asarray(lipschitz_constants, dtype=float))
    if f.shape != L.shape:
        raise ConfigError(
            "f_bound", f"has {f.size} entries but there are {L.size} Lipschitz constants"
        )
    if not (
        np.all(np.isfinite(f)) and np.all(f >= 0) and np.all(np.isfinite(L)) and np.all(L >= 0)
    ):
        raise ConfigError("f_bound/lipschitz", "must be finite and >= 0")
    if not (np.isfinite(period) and period > 0):
        raise ConfigError("period", f"must be finite and > 0, got {period}")
    value = float(np.sum(L * f) * period)
    return MarginTerm(
        "command hold", value, f"sum_i L_i |f_i|max T, |f|max={_fmt(f)}, T={period:g} s"
    )


def float32_term(values: np.ndarray) -> MarginTerm:
    """Rounding the table to float32: at most max|V| * 2^-24 per value."""
    v = np.asarray(values, dtype=np.float64)
    finite = v[np.isfinite(v)]
    m = float(np.max(np.abs(finite))) if finite.size else 0.0
    return MarginTerm("float32 storage", m * 2.0**-24, f"max|V| 2^-24, max|V|={m:.6g}")


def table_margin(
    table_or_grid: Table | Grid,
    values: np.ndarray | None = None,
    *,
    level: float | Sequence[float] | None = None,
    coarse: Table | tuple[Grid, np.ndarray] | None = None,
    order: float = 1.0,
    f_bound: float | Sequence[float] | None = None,
    period: float | None = None,
    safety: float = 1.0,
    extra: Sequence[MarginTerm] = (),
) -> Margin:
    """The usual margin of a shipped (fine) table: interpolation (restricted to the cells near
    `level` if given) + discretization (if `coarse` is given) + command hold (if `f_bound` and
    `period` are given; global Lipschitz constants) + float32 storage + `extra` terms."""
    grid, v = _grid_values(table_or_grid, values)
    others = []
    if coarse is not None:
        others.append(discretization_term(coarse, (grid, v), order=order, shipped="fine"))
    if (f_bound is None) != (period is None):
        raise ConfigError("f_bound/period", "give both (for the command-hold term) or neither")
    if f_bound is not None:
        others.append(hold_drift_term(f_bound, period, lipschitz(grid, v) * safety))
    others.append(float32_term(v))
    others.extend(extra)
    slack = float(sum(t.value for t in others))
    interp = interpolation_term(grid, v, level=level, slack=slack, safety=safety)
    return combine(interp, *others)


def _fmt(a: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in np.atleast_1d(a)) + "]"


def _fmt_shape(s: tuple[int, ...]) -> str:
    return "x".join(str(n) for n in s)
