"""The workspace reach problems the DM reads: planar (p_x, p_y, v_x, v_y) and vertical (p_z, v_z)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from synth.quad10d.config import Config, _say, _settings, ac_acceleration, models
from synth.workspace import SafeSetSpec, WorkspaceMap, planar_margin, vertical_margin

PLANAR_AXES, PLANAR_UNITS = ("p_x", "p_y", "v_x", "v_y"), ("m", "m", "m/s", "m/s")
VERTICAL_AXES, VERTICAL_UNITS = ("p_z", "v_z"), ("m", "m/s")
ATTITUDE_AXES = ("theta_x", "theta_y", "omega_x", "omega_y")
#: the DM's state: position and velocity (the reach tables), then the model's attitude per horizontal
#: axis (the hand-back gate of PhiSafer, FORMAT.md "attitude gate")
STATE_AXES = ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z", *ATTITUDE_AXES)


def _gridspec(grid, axes, units):
    from hjreach.artifact import Grid

    return Grid(
        axes=axes,
        units=units,
        lo=grid.lo,
        hi=grid.hi,
        shape=grid.shape,
        periodic=(False,) * grid.ndim,
    )


# ---------------------------------------------------------------------------------------------
# 2. workspace reach tables


def safe_set_spec(p: dict, teb_xy: float, teb_z: float) -> SafeSetSpec:
    return SafeSetSpec(
        teb_xy=teb_xy,
        teb_z=teb_z,
        a_brake_xy=p["a_ref_max"],
        a_brake_z=p["a_ref_max_z"],
        v_max_xy=p["v_max_xy"],
        v_max_z=p["v_max_z"],
    )


def planar_grid_shape(
    wmap: WorkspaceMap, teb: float, spacing_per_teb: float, n_v: int
) -> tuple[int, ...]:
    """Position counts with dx <= TEB / spacing_per_teb and a number of cells divisible by 4 (so the
    half and quarter resolutions of the order estimate share nodes); velocity count n_v rounded up
    to 4 m + 1 for the same reason."""
    counts = []
    for lo, hi in zip(wmap.lo[:2], wmap.hi[:2]):
        cells = math.ceil((hi - lo) / (teb / spacing_per_teb) - 1e-9)
        counts.append(max(_up4(cells), 8) + 1)
    n_v = _up4(n_v - 1) + 1
    return (counts[0], counts[1], n_v, n_v)


#: fewest vertical cells per axis (see `solve_vertical`)
MIN_VERTICAL_CELLS = 160


def _up4(cells: int) -> int:
    return int(cells + (-cells) % 4)


def _half(shape):
    return tuple((n - 1) // 2 + 1 for n in shape)


#: ghost cells of the workspace reach solves. Pinned: with the solver's default 'constant' ghosts the
#: coarse planar solve shows no convergence near the level (observed order -0.47 on V_2Delta and
#: -0.64 on V_kDelta, 33 x 33 x 13 x 13 / half / quarter, measured at 70ca146) and synthesis refuses it;
#: with 'extrapolate_away' it shows 0.84 and 0.66 (the shipped artifact).
REACH_BOUNDARY = "extrapolate_away"


def _reach(model, grid, l, times, scheme, progress, solver: dict | None = None):
    import dataclasses

    from hjreach.solver import solve

    # float32 as the shipped tables (their margins carry the float32 storage term, and the audit
    # re-checks them); float64 would double the main job's reach time
    settings = dataclasses.replace(
        _settings(scheme, solver), boundary=REACH_BOUNDARY, dtype="float32"
    )
    return solve(
        model,
        grid,
        l,
        times,
        kind="brt",
        settings=settings,
        progress=progress,
        with_time_to_reach=True,
    )


def shipped_table(values: np.ndarray, bound, *, what: str, order=None):
    """V - e(x) and its (margin, margin_source) for the artifact (margin = float32 rounding only).

    `bound` is a `synth.margins.NodeBound` (interpolation + command hold + discretization per node).
    """
    from synth.margins import float32_term

    shifted = np.asarray(values, float) - bound.total
    f32 = float32_term(shifted)
    band = np.abs(values) <= 2.0 * bound.total
    source = (
        f"epsilon = {f32.value:.3g} = float32 storage ({f32.how}); the values are {what} minus a per-node "
        f"sound error bound e(x) (synth.margins.node_error_bound: interpolation sum_i L_i dx_i/2 with "
        f"cell-edge slopes, command hold sum_i L_i |f_i|max T with the slopes of the cell and its "
        f"neighbours, discretization gap between two resolutions; each node the max over its cells): "
        f"{bound.describe(band)}"
    )
    if order is not None:
        source += "; " + order.describe()
    return shifted, f32.value, source


@dataclass(frozen=True)
class ReachResult:
    """Shipped (error-shifted) tables of one part, their (margin, source), the per-node bounds e(x)
    of the V tables (shipped too: `hjreach check` recomputes their interpolation and hold parts),
    and the raw V for diagnostics."""

    grid: Any
    l: np.ndarray
    v2: np.ndarray
    vk: np.ndarray
    T: np.ndarray
    times: np.ndarray
    margins: dict
    bounds: dict
    raw: dict
    wall: float
    # key ("v2" | "vk") -> why its convergence order could not be observed: that table's HJ values
    # are not trusted, and `artifact.certify_reach` ships it certified-only
    uncertain: dict = field(default_factory=dict)
    # key ("v2" | "vk") -> `CellTable`: the DM reads that set from a cell table (`certify_reach`)
    cells: dict = field(default_factory=dict)


def reach_f_bounds(p: dict, part: str) -> list[float]:
    """|ds_i/dt| bounds on the reach grid over every admissible input and disturbance (per axis):
    planar |p'| <= 1.1 v_max + d_x, |v'| <= g tan(theta_max) + d_v (theta_max of the hand-over set); vertical |z'| <= 1.1 v_max_z + d_x,
    |v_z'| <= ac_az_max + d_v (the grids span 1.1 v_max)."""
    if part == "planar":
        a = ac_acceleration(p)
        vmax = 1.1 * p["v_max_xy"]
        return [vmax + p["d_x_max"]] * 2 + [a + p["d_v_max"]] * 2
    return [1.1 * p["v_max_z"] + p["d_x_max"], p["ac_az_max"] + p["d_v_max"]]


def _solve_part(
    model, lo, hi, shape, margin_fn, part: str, cfg: Config, scheme: str, progress: bool
) -> ReachResult:
    from hjreach.grid import Grid
    from synth.margins import node_error_bound, observed_order

    axes, units = (
        (PLANAR_AXES, PLANAR_UNITS) if part == "planar" else (VERTICAL_AXES, VERTICAL_UNITS)
    )
    horizon = cfg.k * cfg.delta
    n_out = max(cfg.k * 4, 8)
    times = np.unique(np.concatenate([np.linspace(0, horizon, n_out + 1), [2 * cfg.delta]]))
    t0 = time.perf_counter()
    out = {}
    for res, shp in (("fine", shape), ("half", _half(shape)), ("quarter", _half(_half(shape)))):
        grid = Grid(lo, hi, shp)
        l = margin_fn(grid.states)
        _say(
            progress and res == "fine",
            f"{part} reach on {grid.shape} (and {_half(shape)} for the "
            f"discretization margin), horizon {horizon:g} s",
        )
        sol = _reach(
            model,
            grid,
            l.astype(np.float32),
            times,
            scheme,
            progress and res == "fine",
            cfg.preset["solver"],
        )
        out[res] = (grid, l, np.asarray(sol.values, float), sol.time_to_reach)
    grid, l, vals, ttf = out["fine"]
    _, _, vals_h, _ = out["half"]
    vals_q = out["quarter"][2]
    spec = _gridspec(grid, axes, units)
    i2 = int(np.argmin(np.abs(times - 2 * cfg.delta)))
    period = max(cfg.ac_period, cfg.sc_period)
    f_bound = reach_f_bounds(cfg.p, part)
    shipped, margins, bounds = {}, {}, {}
    orders = {}
    uncertain = {}
    for key, j, what, tname in (
        ("v2", i2, "V_2Delta", f"v_2delta_{part}"),
        ("vk", -1, "V_kDelta", f"v_kdelta_{part}"),
    ):
        try:
            order = observed_order(vals[j], vals_h[j], vals_q[j], level=0.0, table=tname)
        except ConfigError as exc:
            # no discretization bound can be derived: the HJ values are refused as evidence, and
            # only the cells the reach-box proof certifies will be granted (`certify_reach`)
            order = None
            uncertain[key] = str(exc)
            _say(progress, f"{exc} -> {tname} ships certified-only (the reach-box proof)")
        b = node_error_bound(
            spec,
            vals[j],
            coarse=None if order is None else vals_h[j],
            f_bound=f_bound,
            period=period,
            order=1.0 if order is None else order,
        )
        s, m, src = shipped_table(vals[j], b, what=what, order=order)
        shipped[key], margins[key], bounds[key], orders[key] = s, (m, src), b, order
    b = node_error_bound(spec, l)
    s, m, src = shipped_table(l, b, what="the closed-form phi_safe margin (exact at the nodes)")
    shipped["l"], margins["l"] = s, (m, src)
    T, margins["T"] = _sound_ttf(spec, vals, vals_h, times, f_bound, period, orders)
    return ReachResult(
        grid,
        shipped["l"],
        shipped["v2"],
        shipped["vk"],
        T,
        times,
        margins,
        bounds,
        {"l": l, "v2": vals[i2], "vk": vals[-1], "T": ttf},
        time.perf_counter() - t0,
        uncertain,
    )


def _sound_ttf(spec, vals, vals_h, times, f_bound, period, orders):
    """The T table on the safe side (`synth.margins.sound_time_to_failure`) and its margin source,
    with the lower of the orders observed on V_2Delta and V_kDelta at every output time (so a node
    T certifies at 2 Delta or k Delta is one those tables grant too); all zero (before the
    certificates, `artifact.certify_reach`) when either order could not be observed."""
    from synth.margins import sound_time_to_failure

    if orders["v2"] is None or orders["vk"] is None:
        why = (
            "T = 0 everywhere: a convergence order of the V tables was not observed, so no node's "
            "time to failure is bounded by the HJ values (the V tables ship certified-only)"
        )
        return np.zeros(vals.shape[1:]), (0.0, why)
    order = min(orders["v2"], orders["vk"], key=lambda o: o.used)
    T, e_max = sound_time_to_failure(
        spec, vals, vals_h, times, f_bound=f_bound, period=period, order=order
    )
    why = (
        "safe side: T(x) = the largest output time tau_j at which V_j' - e_j'(x) > 0 for every "
        "j' <= j (e_j the per-node bound of synth.margins.node_error_bound at each output time, "
        f"largest {e_max:.4g}; the discretization part by the lower order estimated on V_2Delta "
        f"and V_kDelta, {order.used:.3g}), +inf "
        "where the horizon is certified; never later than the true time at a node (the raw first "
        "crossing of V can be); read it between nodes with the minimum over the cell's corners "
        "(synth.margins.sound_time_to_failure)"
    )
    return T, (0.0, why)


def solve_planar(
    cfg: Config, wmap: WorkspaceMap, spec: SafeSetSpec, progress: bool = False
) -> ReachResult:
    p, pre = cfg.p, cfg.preset
    planar = models(p)[4]
    vmax = p["v_max_xy"] * 1.1
    shape = planar_grid_shape(wmap, spec.teb_xy, pre["planar_spacing_per_teb"], pre["planar_v"])
    lo = (wmap.lo[0], wmap.lo[1], -vmax, -vmax)
    hi = (wmap.hi[0], wmap.hi[1], vmax, vmax)
    return _solve_part(
        planar,
        lo,
        hi,
        shape,
        lambda X: planar_margin(X, wmap, spec),
        "planar",
        cfg,
        pre["reach_scheme"],
        progress,
    )


def solve_vertical(
    cfg: Config, wmap: WorkspaceMap, spec: SafeSetSpec, progress: bool = False
) -> ReachResult:
    p, pre = cfg.p, cfg.preset
    vertical = models(p)[5]
    vmax = p["v_max_z"] * 1.1
    # at least 161 nodes per axis (cheap in 2D): on coarser vertical grids the quarter-resolution
    # solve of the order estimate does not resolve the band around the level (the coarse preset's
    # 41 x 41 gave an observed order of -0.9 on V_2Delta); n - 1 divisible by 4 for the nesting
    shape = tuple(max(_up4(n - 1), MIN_VERTICAL_CELLS) + 1 for n in pre["vertical"])
    lo, hi = (wmap.lo[2], -vmax), (wmap.hi[2], vmax)
    return _solve_part(
        vertical,
        lo,
        hi,
        shape,
        lambda X: vertical_margin(X, wmap, spec),
        "vertical",
        cfg,
        pre["reach_scheme"],
        False,
    )
