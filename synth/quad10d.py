"""The quadrotor pipeline: tracking error bounds, phi_safe, and the DM's reach tables (SOTER §5.1).

`synthesize` runs, for one DM period Delta and one map:

1. **Tracking** (per axis, `dynamics.quad10d`). FaSTrack's max-cost game ``V <- max(V, x_r^2)``
   (tracker min, reference/planner + disturbance max) solved to convergence (the solver's interior
   test) for both reference models:

   - kinematic planner (|b| <= 0.5 m/s): FaSTrack's bound sqrt(min V) -> the planner's padding;
   - double-integrator reference (|a_ref| <= a_ref_max): the hand-over level
     c = max V(0, 0, theta, omega) over the AC contract |theta| <= ac_theta_max, |omega| <= ac_omega_max
     (z: c_z = V_z(0, 0)); TEB = sqrt(c) inflates phi_safe and sets the planar grid spacing.

   The tracking controller is stored as tables of optimal (bang-bang) controls
   (`hjreach.control.optimal_control_table`).

   **Default AC contract: |theta| <= 10 deg, |omega| <= 1 rad/s** (`ac_theta_max_deg`,
   `ac_omega_max`), not the issue's starting point 20 deg / 2 rad/s. With a_ref_max = 0.5 m/s^2 the
   hand-over bound at 20 deg / 2 rad/s is sqrt(c) = 1.444 m, and the TEB-inflated phi_safe then
   leaves PhiSafer empty on the default city map; at 10 deg / 1 rad/s it is sqrt(c) = 0.652 m
   (both measured by the pipeline's author on the default tracking grid). The price: the AC may
   tilt at most 10 deg, so it accelerates at most g tan 10 deg = 1.73 m/s^2 per axis (the reach
   tables' input bound). Override with `--set ac_theta_max_deg=20 --set ac_omega_max=2`.
2. **Workspace** (`dynamics.workspace`, `synth.workspace`). phi_safe in closed form (the SC brakes the
   reference at a_ref_max along a straight line; the TEB-inflated path misses every obstacle), then
   the BRT of "leave phi_safe" with the AC's input and the disturbance cooperating, on the planar
   grid (p_x, p_y, v_x, v_y) and the vertical grid (p_z, v_z): V at 2 Delta (TTF2D <=> V <= 0), at
   k Delta (PhiSafer <=> V > 0) and T(s) up to k Delta (for plots). Each set table is shipped as
   V - e(x), e the per-node sound error bound of `hjreach.margins.node_error_bound`: at every node
   the max over its cells of interpolation sum_i L_i dx_i/2 + command hold sum_i L_i |f_i|max T
   (slopes of the cell and its neighbours: the held state can cross a cell face) + the
   discretization gap to a half-resolution solve, all three added (FORMAT.md "Margins"); the
   table's scalar margin then only covers float32 rounding, and e is shipped as
   `<table>_error_bound` so that `check` can recompute it. (A single scalar epsilon is dominated
   by the steep high-speed cells, where the stop distance v^2/2a makes V steep in v, and empties
   PhiSafer.)
3. One artifact (`hjreach.artifact.write_artifact`).

`check` verifies P3 and the TEB level *without* the tables' set logic: worst-case bang-bang rollouts
from sampled PhiSafer states against the closed-form phi_safe, a per-cell reach bound, and tracker
rollouts from hand-over states against the value gradient's worst case; and the margins, recomputed
with `hjreach.margins` from the shipped bounds and the closed-form phi_safe.
"""

from __future__ import annotations

import json
import math
import resource
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.checks import CheckResult
from hjreach.errors import ConfigError
from synth import _rollouts as ro
from synth._params import merge_params
from synth.workspace import (
    SafeSetSpec,
    WorkspaceMap,
    load_map,
    map_from_dict,
    planar_margin,
    vertical_margin,
)

MODEL = "quad10d"
G = 9.81

#: Every overridable parameter (``--set name=value``). Angles in degrees where the name says so.
DEFAULT_PARAMS: dict[str, float | int] = {
    # 10D near-hover model (shared/reference/models.md, first column)
    "n0": 10.0, "d1": 8.0, "d0": 10.0, "kT": 0.91, "g": G,
    "u_max_deg": 20.0,          # tracker pitch/roll command bound (fastrack)
    "u_T_min": 0.0, "u_T_max": 1.5 * G,  # thrust command range (fastrack)
    "b_max": 0.5, "b_z_max": 0.5,        # kinematic planner speed (m/s)
    "d_x_max": 0.1, "d_v_max": 0.1,      # disturbance on position rate (m/s) and velocity rate (m/s^2)
    # double-integrator reference (project choice) and the AC contract at hand-over
    "a_ref_max": 0.5, "a_ref_max_z": 2.0,
    "ac_theta_max_deg": 10.0, "ac_omega_max": 1.0,   # the AC's output contract (the TEB lever)
    "ac_az_max": 2.0,                    # AC vertical acceleration contract |kT u_T - g| <= this
    # workspace
    "v_max_xy": 2.0, "v_max_z": 2.0,     # speed limits that are part of phi_safe (m/s)
    "k": 3,                              # PhiSafer = {T > k Delta}, k >= 2
    # tracking grids (half-widths)
    "track_x_range": 3.0, "track_v_range": 3.0, "track_theta_range": 0.45, "track_omega_range": 3.5,
    "track_z_range": 3.0, "track_vz_range": 3.0,
    "track_tol": 0.025, "track_max_time": 6.0,
    "teb_hold_factor": 1.0,              # weight of the one-hold allowance in TEB = sqrt(c + f * hold)
}

#: Grid presets. "planar_spacing_per_teb" = TEB / dx (the default's 3 is the design rule dx <= TEB/3);
#: planar/vertical velocity and vertical position counts are fixed; the discretization margin uses a
#: second solve at half resolution ((n - 1) / 2 + 1 points per axis).
PRESETS: dict[str, dict[str, Any]] = {
    "coarse": {"track_xy": (17, 17, 9, 11), "track_z": (41, 41), "planner_xy": (17, 17, 9, 11),
               "planar_spacing_per_teb": 1.5, "planar_v": 13, "vertical": (41, 41),
               "track_scheme": "eno2", "reach_scheme": "eno2",
               "note": "tests and smoke runs (< 60 s)"},
    "default": {"track_xy": (25, 25, 13, 17), "track_z": (81, 81), "planner_xy": (17, 17, 9, 11),
                "planar_spacing_per_teb": 3.0, "planar_v": 23, "vertical": (121, 101),
                "track_scheme": "eno2", "reach_scheme": "eno2",
                "note": "planar dx <= TEB/3 (design rule); target <= 5 min on 2 cores"},
    "fine": {"track_xy": (25, 25, 13, 17), "track_z": (81, 81), "planner_xy": (17, 17, 9, 11),
             "planar_spacing_per_teb": 4.0, "planar_v": 29, "vertical": (121, 101),
             "track_scheme": "eno2", "reach_scheme": "eno2",
             "note": "planar dx <= TEB/4 (85x85x29x29); about 2.5 min and 2.2 GB on 2 cores"},
}

INPUT_TOPIC = "quad10d/attitude_thrust_cmd"


# ---------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True)
class Config:
    delta: float
    resolution: str
    params: dict
    ac_period: float
    sc_period: float

    @property
    def p(self) -> dict:
        return self.params

    @property
    def k(self) -> int:
        return int(self.params["k"])

    @property
    def preset(self) -> dict:
        return PRESETS[self.resolution]


def make_config(*, delta: float, resolution: str, params: dict | None, ac_period: float,
                sc_period: float) -> Config:
    """Validate the inputs before any solve; ConfigError names the field."""
    if not (isinstance(delta, (int, float)) and math.isfinite(delta) and delta > 0):
        raise ConfigError("delta", f"must be a finite number > 0 (seconds), got {delta!r}")
    if resolution not in PRESETS:
        raise ConfigError("resolution", f"unknown preset {resolution!r}; choose one of {', '.join(PRESETS)}")
    for name, v in (("ac_period", ac_period), ("sc_period", sc_period)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(name, f"must be a finite number > 0 (seconds), got {v!r}")
        if v > delta + 1e-12:
            raise ConfigError(name, f"{v:g} s exceeds delta {delta:g} s (P1a: controller periods <= delta)")
    merged = merge_params(MODEL, DEFAULT_PARAMS, params)
    positive = [k for k in merged if k not in ("u_T_min", "teb_hold_factor")]
    for key in positive:
        if not merged[key] > 0:
            raise ConfigError(key, f"must be > 0, got {merged[key]!r}")
    if not 0.0 <= merged["teb_hold_factor"] <= 1.0:
        raise ConfigError("teb_hold_factor", f"must be in [0, 1], got {merged['teb_hold_factor']!r}")
    if merged["k"] < 2:
        raise ConfigError("k", f"PhiSafer = {{T > k Delta}} needs k >= 2 (P3), got {merged['k']}")
    if not merged["u_T_min"] * merged["kT"] < merged["g"] < merged["u_T_max"] * merged["kT"]:
        raise ConfigError("u_T_min/u_T_max", "the thrust range must contain hover (kT u_T = g)")
    if merged["a_ref_max"] >= merged["g"] * math.tan(math.radians(merged["u_max_deg"])):
        raise ConfigError("a_ref_max", "must be below the tracker's acceleration g tan(u_max)")
    if not merged["ac_az_max"] < min(merged["g"] - merged["kT"] * merged["u_T_min"],
                                     merged["kT"] * merged["u_T_max"] - merged["g"]):
        raise ConfigError("ac_az_max", "the AC's vertical acceleration contract must lie inside the thrust range")
    if math.radians(merged["ac_theta_max_deg"]) >= merged["track_theta_range"]:
        raise ConfigError("track_theta_range", "must exceed the AC contract's tilt bound (rad)")
    if merged["ac_omega_max"] >= merged["track_omega_range"]:
        raise ConfigError("track_omega_range", "must exceed the AC contract's rate bound (rad/s)")
    return Config(float(delta), resolution, merged, float(ac_period), float(sc_period))


def models(p: dict):
    """The four tracking models and two workspace models built from the parameters."""
    from dynamics.quad10d import (
        PlannerTrackingX,
        PlannerTrackingZ,
        ReferenceTrackingX,
        ReferenceTrackingZ,
    )
    from dynamics.workspace import PlanarWorkspace, VerticalWorkspace

    u_max = math.radians(p["u_max_deg"])
    ref_x = ReferenceTrackingX(n0=p["n0"], d1=p["d1"], d0=p["d0"], g=p["g"], u_max=u_max,
                               a_ref_max=p["a_ref_max"], d_x_max=p["d_x_max"], d_v_max=p["d_v_max"])
    ref_z = ReferenceTrackingZ(kT=p["kT"], g=p["g"], u_T_min=p["u_T_min"], u_T_max=p["u_T_max"],
                               a_ref_max=p["a_ref_max_z"], d_z_max=p["d_x_max"], d_v_max=p["d_v_max"])
    plan_x = PlannerTrackingX(n0=p["n0"], d1=p["d1"], d0=p["d0"], g=p["g"], u_max=u_max,
                              b_max=p["b_max"], d_x_max=p["d_x_max"])
    plan_z = PlannerTrackingZ(kT=p["kT"], g=p["g"], u_T_min=p["u_T_min"], u_T_max=p["u_T_max"],
                              b_z_max=p["b_z_max"], d_z_max=p["d_x_max"])
    planar = PlanarWorkspace(g=p["g"], theta_max=math.radians(p["ac_theta_max_deg"]),
                             d_p_max=p["d_x_max"], d_v_max=p["d_v_max"])
    vertical = VerticalWorkspace(a_z_min=-p["ac_az_max"], a_z_max=p["ac_az_max"],
                                 d_p_max=p["d_x_max"], d_v_max=p["d_v_max"])
    return ref_x, ref_z, plan_x, plan_z, planar, vertical


def _settings(scheme: str):
    from hjreach.solver import SolverSettings

    return SolverSettings(scheme=scheme, integrator="rk3" if scheme == "weno5" else "rk2")


def _say(progress: bool, msg: str) -> None:
    if progress:
        print(f"[quad10d] {msg}", flush=True)


# ---------------------------------------------------------------------------------------------
# 1. tracking


@dataclass(frozen=True)
class Tracking:
    grid_x: Any
    value_x: np.ndarray
    control_x: np.ndarray
    grid_z: Any
    value_z: np.ndarray
    control_z: np.ndarray
    c_xy: float
    c_z: float
    hold_xy: float
    hold_z: float
    handover_argmax: tuple[float, float]
    v0_xy: float
    planner_min_xy: float
    planner_min_z: float
    converged: dict
    residual: dict


def _track_grid(shape, halfwidths):
    from hjreach.grid import Grid

    h = tuple(float(v) for v in halfwidths)
    return Grid(tuple(-v for v in h), h, tuple(shape))


def _max_cost(model, grid, p: dict, scheme: str, progress: bool):
    """Converged FaSTrack value V = opt sup_t x_r^2 with the cost capped at (0.8 x_range)^2.

    Capping the cost leaves every level set below the cap unchanged (a trajectory whose sup cost is
    below the cap never sees it) and stops values creeping at the grid edge, so the solver's
    interior convergence test can succeed.
    """
    from hjreach.solver import solve_to_convergence

    cap = (0.8 * grid.hi[0]) ** 2
    l = np.minimum(grid.states[..., 0] ** 2, cap)
    sol = solve_to_convergence(model, grid, l, kind="max_cost", tol=p["track_tol"],
                               max_time=p["track_max_time"], interior_margin=2, check_every=100,
                               settings=_settings(scheme), progress=progress)
    return sol


def handover_level(grid, values, theta_max: float, omega_max: float, samples: int = 81):
    """c = max over |theta| <= theta_max, |omega| <= omega_max of the interpolated V(0, 0, theta, omega).

    The interpolant is multilinear, so its max over the box is attained on the box's grid lines or at
    its boundary: a dense sample that contains every node in the box and the box's edges is exact.
    """
    npg = ro.NpGrid(grid.lo, grid.hi, grid.shape)
    th_nodes = npg.coordinates[2][np.abs(npg.coordinates[2]) <= theta_max]
    om_nodes = npg.coordinates[3][np.abs(npg.coordinates[3]) <= omega_max]
    th = np.unique(np.concatenate([np.linspace(-theta_max, theta_max, samples), th_nodes]))
    om = np.unique(np.concatenate([np.linspace(-omega_max, omega_max, samples), om_nodes]))
    TH, OM = np.meshgrid(th, om, indexing="ij")
    pts = np.stack([np.zeros(TH.size), np.zeros(TH.size), TH.ravel(), OM.ravel()], axis=-1)
    vals = npg.interpolate(np.asarray(values, float), pts)
    i = int(np.argmax(vals))
    return float(vals[i]), (float(pts[i, 2]), float(pts[i, 3]))


def hold_allowance(model, grid, values: np.ndarray, level: float, period: float) -> float:
    """Rise of V during one held tracker command: sum_i L_i |f_i|max T (m^2).

    L_i is the largest finite-difference slope of V along axis i between nodes of the region the
    tracker holds ({V <= 2 level}, at least the 3^d nodes around the origin), and |f_i|max the bound on
    |dx_i/dt| there over every input (the model's Lax-Friedrichs partial bound at p = e_i). The TEB is
    sqrt(level + allowance): the continuous-time game does not see the SC's command hold.
    """
    import jax
    import jax.numpy as jnp

    v = np.asarray(values, float)
    region = v <= max(2.0 * level, 1e-9)
    centre = tuple(slice(n // 2 - 1, n // 2 + 2) for n in grid.shape)
    region[centre] = True
    xs = jnp.asarray(grid.states[region], dtype=jnp.float32)
    fmax = np.asarray(jax.vmap(model.partial_bounds)(xs)).max(axis=0)
    total = 0.0
    for i, dx in enumerate(grid.spacing):
        d = np.abs(np.diff(v, axis=i)) / dx
        n = region.shape[i]
        pair = region.take(range(n - 1), axis=i) | region.take(range(1, n), axis=i)
        L = float(d[pair].max()) if pair.any() else 0.0
        total += L * float(fmax[i]) * period
    return total


def solve_tracking(cfg: Config, progress: bool = False) -> Tracking:
    from hjreach.control import optimal_control_table

    p = cfg.p
    ref_x, ref_z, plan_x, plan_z, _, _ = models(p)
    pre = cfg.preset
    gx = _track_grid(pre["track_xy"], (p["track_x_range"], p["track_v_range"], p["track_theta_range"],
                                       p["track_omega_range"]))
    gz = _track_grid(pre["track_z"], (p["track_z_range"], p["track_vz_range"]))
    gpx = _track_grid(pre["planner_xy"], (p["track_x_range"], p["track_v_range"], p["track_theta_range"],
                                          p["track_omega_range"]))
    _say(progress, f"tracking x/y (double-integrator reference) on {gx.shape}")
    sx = _max_cost(ref_x, gx, p, pre["track_scheme"], progress)
    _say(progress, f"tracking z (double-integrator reference) on {gz.shape}")
    sz = _max_cost(ref_z, gz, p, pre["track_scheme"], progress)
    _say(progress, f"tracking x/y (kinematic planner) on {gpx.shape}")
    spx = _max_cost(plan_x, gpx, p, pre["track_scheme"], progress)
    spz = _max_cost(plan_z, gz, p, pre["track_scheme"], progress)
    vx, vz = np.asarray(sx.final, float), np.asarray(sz.final, float)
    c, arg = handover_level(gx, vx, math.radians(p["ac_theta_max_deg"]), p["ac_omega_max"])
    npz = ro.NpGrid(gz.lo, gz.hi, gz.shape)
    c_z = max(float(npz.interpolate(vz, np.zeros((1, 2)))[0]), 0.0)
    hold_xy = hold_allowance(ref_x, gx, vx, c, cfg.sc_period)
    hold_z = hold_allowance(ref_z, gz, vz, c_z, cfg.sc_period)
    v0 = float(ro.NpGrid(gx.lo, gx.hi, gx.shape).interpolate(vx, np.zeros((1, 4)))[0])
    # bang-bang tracker: u*(x) from the central-difference gradient of V (float32, as solved)
    ux = optimal_control_table(ref_x, gx, vx.astype(np.float32))
    uz = optimal_control_table(ref_z, gz, vz.astype(np.float32))
    return Tracking(grid_x=gx, value_x=vx, control_x=ux, grid_z=gz, value_z=vz,
                    control_z=uz, c_xy=c, c_z=c_z, handover_argmax=arg,
                    hold_xy=hold_xy, hold_z=hold_z,
                    v0_xy=v0, planner_min_xy=float(np.min(spx.final)), planner_min_z=float(np.min(spz.final)),
                    converged={"ref_xy": bool(sx.converged), "ref_z": bool(sz.converged),
                               "planner_xy": bool(spx.converged), "planner_z": bool(spz.converged)},
                    residual={"ref_xy": float(sx.residual), "ref_z": float(sz.residual),
                              "planner_xy": float(spx.residual), "planner_z": float(spz.residual)})


# ---------------------------------------------------------------------------------------------
# 2. workspace reach tables


def safe_set_spec(p: dict, teb_xy: float, teb_z: float) -> SafeSetSpec:
    return SafeSetSpec(teb_xy=teb_xy, teb_z=teb_z, a_brake_xy=p["a_ref_max"], a_brake_z=p["a_ref_max_z"],
                       v_max_xy=p["v_max_xy"], v_max_z=p["v_max_z"])


def planar_grid_shape(wmap: WorkspaceMap, teb: float, spacing_per_teb: float, n_v: int) -> tuple[int, ...]:
    """Position counts with dx <= TEB / spacing_per_teb and an even number of cells (so the half
    resolution shares nodes); velocity count n_v (made odd for the same reason)."""
    counts = []
    for lo, hi in zip(wmap.lo[:2], wmap.hi[:2]):
        cells = math.ceil((hi - lo) / (teb / spacing_per_teb) - 1e-9)
        cells += cells % 2
        counts.append(max(cells, 4) + 1)
    n_v = n_v + (1 - n_v % 2)
    return (counts[0], counts[1], n_v, n_v)


def _half(shape):
    return tuple((n - 1) // 2 + 1 for n in shape)


def _reach(model, grid, l, times, scheme, progress):
    from hjreach.solver import solve

    return solve(model, grid, l, times, kind="brt", settings=_settings(scheme), progress=progress)


def _time_to_failure(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """T(x) = first tau with V(x, tau) <= 0 (linear in tau between outputs), +inf if none."""
    T = np.full(values.shape[1:], np.inf)
    T[values[0] <= 0] = 0.0
    for j in range(1, len(times)):
        a, b = values[j - 1], values[j]
        cross = np.isinf(T) & (b <= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(a - b > 0, a / (a - b), 1.0)
        T[cross] = times[j - 1] + np.clip(frac[cross], 0, 1) * (times[j] - times[j - 1])
    return T


def shipped_table(values: np.ndarray, bound, *, what: str):
    """V - e(x) and its (margin, margin_source) for the artifact (margin = float32 rounding only).

    `bound` is a `hjreach.margins.NodeBound` (interpolation + command hold + discretization per node).
    """
    from hjreach.margins import float32_term

    shifted = np.asarray(values, float) - bound.total
    f32 = float32_term(shifted)
    band = np.abs(values) <= 2.0 * bound.total
    source = (f"epsilon = {f32.value:.3g} = float32 storage ({f32.how}); the values are {what} minus a per-node "
              f"sound error bound e(x) (hjreach.margins.node_error_bound: interpolation sum_i L_i dx_i/2 with "
              f"cell-edge slopes, command hold sum_i L_i |f_i|max T with the slopes of the cell and its "
              f"neighbours, discretization gap between two resolutions; each node the max over its cells): "
              f"{bound.describe(band)}")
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


def reach_f_bounds(p: dict, part: str) -> list[float]:
    """|ds_i/dt| bounds on the reach grid over every admissible input and disturbance (per axis):
    planar |p'| <= 1.1 v_max + d_x, |v'| <= g tan(theta_max) + d_v; vertical |z'| <= 1.1 v_max_z + d_x,
    |v_z'| <= ac_az_max + d_v (the grids span 1.1 v_max)."""
    if part == "planar":
        a = p["g"] * math.tan(math.radians(p["ac_theta_max_deg"]))
        vmax = 1.1 * p["v_max_xy"]
        return [vmax + p["d_x_max"]] * 2 + [a + p["d_v_max"]] * 2
    return [1.1 * p["v_max_z"] + p["d_x_max"], p["ac_az_max"] + p["d_v_max"]]


def _solve_part(model, lo, hi, shape, margin_fn, part: str, cfg: Config, scheme: str,
                progress: bool) -> ReachResult:
    from hjreach.grid import Grid
    from hjreach.margins import node_error_bound

    axes, units = (PLANAR_AXES, PLANAR_UNITS) if part == "planar" else (VERTICAL_AXES, VERTICAL_UNITS)
    horizon = cfg.k * cfg.delta
    n_out = max(cfg.k * 4, 8)
    times = np.unique(np.concatenate([np.linspace(0, horizon, n_out + 1), [2 * cfg.delta]]))
    t0 = time.perf_counter()
    out = {}
    for res, shp in (("fine", shape), ("half", _half(shape))):
        grid = Grid(lo, hi, shp)
        l = margin_fn(grid.states)
        _say(progress and res == "fine", f"{part} reach on {grid.shape} (and {_half(shape)} for the "
                                         f"discretization margin), horizon {horizon:g} s")
        sol = _reach(model, grid, l.astype(np.float32), times, scheme, progress and res == "fine")
        out[res] = (grid, l, np.asarray(sol.values, float))
    grid, l, vals = out["fine"]
    _, _, vals_h = out["half"]
    spec = _gridspec(grid, axes, units)
    i2 = int(np.argmin(np.abs(times - 2 * cfg.delta)))
    period = max(cfg.ac_period, cfg.sc_period)
    f_bound = reach_f_bounds(cfg.p, part)
    shipped, margins, bounds = {}, {}, {}
    for key, fine, coarse, what in (("v2", vals[i2], vals_h[i2], "V_2Delta"), ("vk", vals[-1], vals_h[-1], "V_kDelta")):
        b = node_error_bound(spec, fine, coarse=coarse, f_bound=f_bound, period=period)
        s, m, src = shipped_table(fine, b, what=what)
        shipped[key], margins[key], bounds[key] = s, (m, src), b
    b = node_error_bound(spec, l)
    s, m, src = shipped_table(l, b, what="the closed-form phi_safe margin (exact at the nodes)")
    shipped["l"], margins["l"] = s, (m, src)
    return ReachResult(grid, shipped["l"], shipped["v2"], shipped["vk"], _time_to_failure(vals, times), times,
                       margins, bounds, {"l": l, "v2": vals[i2], "vk": vals[-1]}, time.perf_counter() - t0)


def solve_planar(cfg: Config, wmap: WorkspaceMap, spec: SafeSetSpec, progress: bool = False) -> ReachResult:
    p, pre = cfg.p, cfg.preset
    planar = models(p)[4]
    vmax = p["v_max_xy"] * 1.1
    shape = planar_grid_shape(wmap, spec.teb_xy, pre["planar_spacing_per_teb"], pre["planar_v"])
    lo = (wmap.lo[0], wmap.lo[1], -vmax, -vmax)
    hi = (wmap.hi[0], wmap.hi[1], vmax, vmax)
    return _solve_part(planar, lo, hi, shape, lambda X: planar_margin(X, wmap, spec), "planar", cfg,
                       pre["reach_scheme"], progress)


def solve_vertical(cfg: Config, wmap: WorkspaceMap, spec: SafeSetSpec, progress: bool = False) -> ReachResult:
    p, pre = cfg.p, cfg.preset
    vertical = models(p)[5]
    vmax = p["v_max_z"] * 1.1
    shape = tuple(n + (1 - n % 2) for n in pre["vertical"])
    lo, hi = (wmap.lo[2], -vmax), (wmap.hi[2], vmax)
    return _solve_part(vertical, lo, hi, shape, lambda X: vertical_margin(X, wmap, spec), "vertical", cfg,
                       pre["reach_scheme"], False)


# ---------------------------------------------------------------------------------------------
# 3. the artifact


PLANAR_AXES, PLANAR_UNITS = ("p_x", "p_y", "v_x", "v_y"), ("m", "m", "m/s", "m/s")
VERTICAL_AXES, VERTICAL_UNITS = ("p_z", "v_z"), ("m", "m/s")
STATE_AXES = ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z")


def _gridspec(grid, axes, units):
    from hjreach.artifact import GridSpec

    return GridSpec(axes=axes, units=units, lo=grid.lo, hi=grid.hi, shape=grid.shape,
                    periodic=(False,) * grid.ndim)


def build_artifact(cfg: Config, wmap: WorkspaceMap, track: Tracking, planar: ReachResult,
                   vertical: ReachResult, *, command: str):
    from hjreach.artifact import Artifact, SetSpec, Table

    p, k, d = cfg.p, cfg.k, cfg.delta
    f = p["teb_hold_factor"]
    teb_xy, teb_z = math.sqrt(track.c_xy + f * track.hold_xy), math.sqrt(track.c_z + f * track.hold_z)
    pad_xy, pad_z = math.sqrt(max(track.planner_min_xy, 0.0)), math.sqrt(max(track.planner_min_z, 0.0))
    tables = {}
    for part, res, axes, units in (("planar", planar, PLANAR_AXES, PLANAR_UNITS),
                                   ("vertical", vertical, VERTICAL_AXES, VERTICAL_UNITS)):
        gs = _gridspec(res.grid, axes, units)
        (m2, s2), (mk, sk), (ml, sl) = res.margins["v2"], res.margins["vk"], res.margins["l"]
        common = {"value_units": "m (signed phi_safe margin, min along the worst trajectory, minus the "
                                 "per-node error bound: see margin_source)"}
        tables[f"v_2delta_{part}"] = Table(
            f"v_2delta_{part}", gs, res.v2, "value",
            {"ttf2d": SetSpec(0.0, "le", f"TTF2D ({part}): some admissible input leaves phi_safe within "
                                         f"2 Delta = {2 * d:g} s")},
            m2, s2, {**common, "horizon_s": 2 * d})
        tables[f"v_kdelta_{part}"] = Table(
            f"v_kdelta_{part}", gs, res.vk, "value",
            {"phi_safer": SetSpec(0.0, "gt", f"PhiSafer ({part}): no admissible input leaves phi_safe "
                                             f"within k Delta = {k * d:g} s (k = {k})")},
            mk, sk, {**common, "horizon_s": k * d, "k": k})
        for key, name in (("v2", f"v_2delta_{part}"), ("vk", f"v_kdelta_{part}")):
            b = res.bounds[key]
            tables[f"{name}_error_bound"] = Table(
                f"{name}_error_bound", gs, b.total, "error_bound", {}, 0.0,
                f"the per-node bound e(x) subtracted from {name} (not a DM table)",
                {"value_units": "m", "shipped_as": f"{name} = V - e",
                 "parts_max": {k_: float(a.max()) for k_, a in b.parts.items()},
                 "f_bound": reach_f_bounds(p, part), "period_s": max(cfg.ac_period, cfg.sc_period)})
        tables[f"phi_safe_{part}"] = Table(
            f"phi_safe_{part}", gs, res.l, "value",
            {"phi_safe": SetSpec(0.0, "gt", f"phi_safe ({part}): the straight braking path at a_ref_max, "
                                            "inflated by the TEB, misses every obstacle and stays in the map")},
            ml, sl, {"value_units": "m (closed-form margin minus its per-node interpolation bound)"})
        tables[f"ttf_{part}"] = Table(
            f"ttf_{part}", gs, res.T, "time_to_failure", {}, 0.0, "for plots only (not a DM table)",
            {"horizon_s": k * d, "output_times_s": [float(t) for t in res.times]})
    gx = track.grid_x
    tables["tracking_value_xy"] = Table(
        "tracking_value_xy", _gridspec(gx, ("x_r", "v_r", "theta", "omega"), ("m", "m/s", "rad", "rad/s")),
        track.value_x, "value", {}, 0.0, "not a set table",
        {"value_units": "m^2 (sup_t x_r^2 under the optimal tracker)", "cost_cap_m2": (0.8 * gx.hi[0]) ** 2,
         "reference": "double integrator |a_ref| <= a_ref_max", "axes_apply_to": "x and y"})
    tables["tracking_control_xy"] = Table(
        "tracking_control_xy", tables["tracking_value_xy"].grid, track.control_x, "control", {}, 0.0,
        "bang-bang table", {"control_set": {"type": "box", "lo": [-math.radians(p["u_max_deg"])],
                                            "hi": [math.radians(p["u_max_deg"])]}, "units": "rad"},
        channels=("u",), interpolation="nearest")
    gz = track.grid_z
    tables["tracking_value_z"] = Table(
        "tracking_value_z", _gridspec(gz, ("z_r", "v_zr"), ("m", "m/s")), track.value_z, "value", {}, 0.0,
        "not a set table", {"value_units": "m^2", "cost_cap_m2": (0.8 * gz.hi[0]) ** 2})
    tables["tracking_control_z"] = Table(
        "tracking_control_z", tables["tracking_value_z"].grid, track.control_z, "control", {}, 0.0,
        "bang-bang table", {"control_set": {"type": "box", "lo": [p["u_T_min"]], "hi": [p["u_T_max"]]},
                            "units": "thrust command (kT u_T = acceleration)"},
        channels=("u_T",), interpolation="nearest")
    th = math.radians(p["ac_theta_max_deg"])
    scalars = {"teb_xy": teb_xy, "teb_z": teb_z, "handover_level_xy": track.c_xy, "handover_level_z": track.c_z,
               "hold_allowance_xy": track.hold_xy, "hold_allowance_z": track.hold_z,
               "teb_xy_without_hold": math.sqrt(track.c_xy),
               "teb_origin_xy": math.sqrt(max(track.v0_xy, 0.0)),
               "planner_padding_xy": pad_xy, "planner_padding_z": pad_z, "k": float(k),
               "a_ac_xy": p["g"] * math.tan(th), "planar_dx": planar.grid.spacing[0]}
    from synth.workspace import DEFAULT_MAP

    source = "artifacts/maps/city.json (default map)" if Path(wmap.source) == DEFAULT_MAP else wmap.source
    meta = {"map": wmap.to_dict(), "map_source": source,
            "planner_obstacles": wmap.inflated(max(pad_xy, pad_z)),
            "phi_safe_inflated_obstacles": wmap.inflated(teb_xy),
            "resolution": cfg.resolution, "preset": {k_: list(v) if isinstance(v, tuple) else v
                                                      for k_, v in cfg.preset.items()},
            "handover_argmax": {"theta": track.handover_argmax[0], "omega": track.handover_argmax[1]},
            "tracking_converged": track.converged, "tracking_residual": track.residual,
            "conventions": "T = min(T_planar, T_vertical): phi_safe/phi_safer are the intersection of the "
                           "planar and vertical parts, ttf2d their union (FORMAT.md)."}
    input_set = {"type": "box", "lo": [-th, -th, (p["g"] - p["ac_az_max"]) / p["kT"]],
                 "hi": [th, th, (p["g"] + p["ac_az_max"]) / p["kT"]],
                 "topic": INPUT_TOPIC, "channels": ["pitch_cmd_rad", "roll_cmd_rad", "thrust_cmd"]}
    return Artifact(model=MODEL, delta=d, params=p, command=command, input_set=input_set,
                    ac_period=cfg.ac_period, sc_period=cfg.sc_period, tables=tables, scalars=scalars,
                    meta=meta, state_axes=STATE_AXES)


def estimate_memory(*, resolution: str = "default", params: dict | None = None,
                    map_file: str | None = None) -> int:
    """Rough peak bytes: 0.5 GiB of runtime plus ~400 bytes per planar node (the solve's output stack
    of ~14 horizons in float32 and float64, the error-bound arrays). Measured 1.23 GB RSS at default
    (2.1M nodes), 0.6 GB at coarse. The TEB is not known before the tracking solve; 1 m is assumed
    (the default contract's TEB is about that; a smaller TEB means a finer planar grid)."""
    cfg = make_config(delta=0.1, resolution=resolution, params=params, ac_period=0.01, sc_period=0.01)
    shape = planar_grid_shape(load_map(map_file), 1.0, cfg.preset["planar_spacing_per_teb"],
                              cfg.preset["planar_v"])
    return int(512 * 2**20 + int(np.prod(shape)) * 400)


def make_artifact(*, delta: float, resolution: str = "default", params: dict | None = None,
                  ac_period: float = 0.01, sc_period: float = 0.01, map_file: str | None = None,
                  progress: bool = True, command: str = ""):
    """Run the whole pipeline (module docstring) and return the `Artifact` record (no file I/O)."""
    cfg = make_config(delta=delta, resolution=resolution, params=params, ac_period=ac_period,
                      sc_period=sc_period)
    wmap = load_map(map_file)
    t0 = time.perf_counter()
    track = solve_tracking(cfg, progress)
    t1 = time.perf_counter()
    f = cfg.p["teb_hold_factor"]
    teb_xy, teb_z = math.sqrt(track.c_xy + f * track.hold_xy), math.sqrt(track.c_z + f * track.hold_z)
    _say(progress, f"TEB x/y {teb_xy:.3f} m (hand-over level {track.c_xy:.3f} m^2 + hold {track.hold_xy:.3f}), "
                   f"z {teb_z:.3f} m (level {track.c_z:.4f} + hold {track.hold_z:.4f}); "
                   f"planner padding {math.sqrt(max(track.planner_min_xy, 0)):.3f} m")
    spec = safe_set_spec(cfg.p, teb_xy, teb_z)
    planar = solve_planar(cfg, wmap, spec, progress)
    vertical = solve_vertical(cfg, wmap, spec, progress)
    t2 = time.perf_counter()
    timings = {"tracking": round(t1 - t0, 2), "planar": round(planar.wall, 2),
               "vertical": round(vertical.wall, 2), "total_solve": round(t2 - t0, 2),
               "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}
    _say(progress, f"solved in {t2 - t0:.1f} s; timings {json.dumps(timings)}")
    return build_artifact(cfg, wmap, track, planar, vertical, command=command)


def synthesize(*, delta: float, out: str | Path, resolution: str = "default", params: dict | None = None,
               ac_period: float = 0.01, sc_period: float = 0.01, map_file: str | None = None,
               progress: bool = True, command: str = "") -> Path:
    """Run the whole pipeline and write one artifact; returns its path (see the module docstring)."""
    from hjreach.artifact import write_artifact

    make_config(delta=delta, resolution=resolution, params=params, ac_period=ac_period, sc_period=sc_period)
    load_map(map_file)
    out = Path(out)
    if not out.parent.exists():
        raise ConfigError("out", f"directory {out.parent} does not exist", source=out)
    art = make_artifact(delta=delta, resolution=resolution, params=params, ac_period=ac_period,
                        sc_period=sc_period, map_file=map_file, progress=progress, command=command)
    return Path(write_artifact(out, art))


# ---------------------------------------------------------------------------------------------
# check and summary


def _load(artifact):
    from hjreach.artifact import Artifact, read_artifact

    return artifact if isinstance(artifact, Artifact) else read_artifact(artifact)


def _np_grid(table) -> ro.NpGrid:
    g = table.grid
    return ro.NpGrid(tuple(g.lo), tuple(g.hi), tuple(g.shape))


def spec_from_artifact(art) -> tuple[WorkspaceMap, SafeSetSpec]:
    wmap = map_from_dict(art.meta["map"], source=str(art.meta.get("map_source", "artifact meta")))
    return wmap, safe_set_spec(art.params, art.scalars["teb_xy"], art.scalars["teb_z"])


def sample_phi_safer(art, n: int, rng: np.random.Generator, part: str = "planar", band: float | None = None):
    """Sample states where the table says PhiSafer (V_kDelta > eps), optionally within `band` of it."""
    t = art.tables[f"v_kdelta_{part}"]
    npg = _np_grid(t)
    lo, hi = np.asarray(npg.lo), np.asarray(npg.hi)
    got = []
    total = 0
    for _ in range(200):
        xs = rng.uniform(lo, hi, size=(20000, len(lo)))
        v = npg.interpolate(np.asarray(t.values, float), xs)
        ok = v > t.margin
        if band is not None:
            ok &= v <= t.margin + band
        got.append(xs[ok])
        total += int(ok.sum())
        if total >= n:
            break
    xs = np.concatenate(got)[:n] if got else np.zeros((0, len(lo)))
    return xs


def planar_inputs(p: dict) -> ro.PlanarInputs:
    return ro.PlanarInputs(a_max=p["g"] * math.tan(math.radians(p["ac_theta_max_deg"])),
                           d_p_max=p["d_x_max"], d_v_max=p["d_v_max"])


def tracker_params(p: dict) -> ro.TrackerParams:
    return ro.TrackerParams(n0=p["n0"], d1=p["d1"], d0=p["d0"], g=p["g"], u_max=math.radians(p["u_max_deg"]),
                            a_ref_max=p["a_ref_max"], d_x_max=p["d_x_max"], d_v_max=p["d_v_max"])


def tracker_z_params(p: dict) -> ro.TrackerZParams:
    return ro.TrackerZParams(kT=p["kT"], g=p["g"], u_T_min=p["u_T_min"], u_T_max=p["u_T_max"],
                             a_ref_max=p["a_ref_max_z"], d_z_max=p["d_x_max"], d_v_max=p["d_v_max"])


def handover_states(p: dict, n_side: int = 7) -> np.ndarray:
    """(0, 0, theta, omega) on an n_side x n_side lattice of the AC contract box (corners included)."""
    th = np.linspace(-math.radians(p["ac_theta_max_deg"]), math.radians(p["ac_theta_max_deg"]), n_side)
    om = np.linspace(-p["ac_omega_max"], p["ac_omega_max"], n_side)
    TH, OM = np.meshgrid(th, om, indexing="ij")
    return np.stack([np.zeros(TH.size), np.zeros(TH.size), TH.ravel(), OM.ravel()], axis=-1)


def check(artifact, *, ac_period: float | None = None, sc_period: float | None = None,
          samples: int = 600, seed: int = 0) -> list[CheckResult]:
    """P3 and the TEB level, checked independently of the tables' own set logic."""
    art = _load(artifact)
    p = art.params
    ac = ac_period if ac_period is not None else art.ac_period
    sc = sc_period if sc_period is not None else art.sc_period
    wmap, spec = spec_from_artifact(art)
    rng = np.random.default_rng(seed)
    horizon = 2 * art.delta
    results = []
    inputs = planar_inputs(p)

    # P3 planar: rollouts from sampled PhiSafer states (half near its boundary)
    xs = np.concatenate([sample_phi_safer(art, samples // 2, rng),
                         sample_phi_safer(art, samples - samples // 2, rng, band=0.3)])
    if xs.shape[0] == 0:
        results.append(CheckResult("P3 planar rollouts", False, "no PhiSafer state found to sample"))
    else:
        r = ro.planar_worst_case_rollouts(xs, wmap, spec, inputs, horizon=horizon, ac_period=ac)
        worst = float(np.min(r["min_margin"]))
        results.append(CheckResult(
            "P3 planar rollouts", worst > 0,
            f"{xs.shape[0]} PhiSafer states x {r['signals']} bang-bang signals over 2 Delta = {horizon:g} s (AC period "
            f"{ac:g} s): min closed-form phi_safe margin {worst:.4f} m"))
    # P3 planar per-cell bound
    results.append(_cell_check(art, "planar", wmap, spec, horizon))
    # P3 vertical
    zs = sample_phi_safer(art, samples, rng, part="vertical")
    if zs.shape[0]:
        a_lo, a_hi = -p["ac_az_max"], p["ac_az_max"]
        rz = ro.vertical_worst_case_rollouts(zs, wmap, spec, (a_lo, a_hi), p["d_x_max"], p["d_v_max"],
                                             horizon=horizon, ac_period=ac)
        worst = float(np.min(rz["min_margin"]))
        results.append(CheckResult("P3 vertical rollouts", worst > 0,
                                   f"{zs.shape[0]} PhiSafer states x 27 thrust signals: min margin {worst:.4f} m"))
    else:
        results.append(CheckResult("P3 vertical rollouts", False, "no PhiSafer state found to sample"))
    results.append(_cell_check(art, "vertical", wmap, spec, horizon))
    results += _margin_checks(art, wmap, spec, period=max(ac, sc))
    # TEB level: tracker rollouts from hand-over states, worst case from the value gradient
    tv = art.tables["tracking_value_xy"]
    x0 = handover_states(p)
    r = ro.tracker_rollouts_x(_np_grid(tv), np.asarray(tv.values, float), x0, tracker_params(p),
                              horizon=5.0, sc_period=sc)
    worst = float(r["max_err"].max())
    teb = art.scalars["teb_xy"]
    results.append(CheckResult(
        "TEB x/y level", worst <= teb and not r["left_grid"].any(),
        f"{x0.shape[0]} hand-over states (0,0,theta,omega) on the contract box, 5 s, tracker held "
        f"{sc:g} s, worst-case reference/disturbance from the value gradient: max |x_r| {worst:.4f} m "
        f"<= TEB {teb:.4f} m"))
    tz = art.tables["tracking_value_z"]
    rz = ro.tracker_rollouts_z(_np_grid(tz), np.asarray(tz.values, float), np.zeros((1, 2)),
                               tracker_z_params(p), horizon=5.0, sc_period=sc)
    worst_z = float(rz["max_err"].max())
    results.append(CheckResult("TEB z level", worst_z <= art.scalars["teb_z"] + 1e-9,
                               f"from (0, 0): max |z_r| {worst_z:.4f} m <= TEB_z {art.scalars['teb_z']:.4f} m"))
    return results


def _margin_checks(art, wmap: WorkspaceMap, spec: SafeSetSpec, *, period: float,
                   parts: tuple[str, ...] = ("planar", "vertical")) -> list[CheckResult]:
    """The set tables' error bounds, recomputed with `hjreach.margins` from what the file holds.

    V tables (shipped as V - e with the per-node bound e in `<table>_error_bound`): with V = table + e,
    e must be at least the interpolation + command-hold bound recomputed from V for the controller
    period `period` (the discretization part needs the half-resolution solve and is not recomputed;
    it only adds). phi_safe tables: the closed form l at the nodes, recomputed from the map and the
    TEBs, minus its interpolation bound, must be at least the table. Every set table's scalar margin
    must cover float32 storage.
    """
    from hjreach.errors import ConfigError as _CE
    from hjreach.margins import float32_term, node_error_bound

    out = []
    for part in parts:
        detail = []
        ok = True
        for name in (f"v_2delta_{part}", f"v_kdelta_{part}"):
            t, eb = art.tables[name], art.tables.get(f"{name}_error_bound")
            if eb is None:
                ok = False
                detail.append(f"{name}: no table {name}_error_bound to check its shift against")
                continue
            e = np.asarray(eb.values, float)
            raw = np.asarray(t.values, float) + e
            try:
                need = node_error_bound(t.grid, raw, f_bound=reach_f_bounds(art.params, part), period=period).total
            except _CE as exc:
                ok = False
                detail.append(f"{name}: {exc}")
                continue
            tol = 2.0**-20 * (np.abs(raw).max() + np.abs(e).max())
            slack = float(np.min(e - need))
            ok &= slack >= -tol
            f32 = float32_term(t.values).value
            ok &= t.margin >= f32 * (1 - 1e-6)
            detail.append(f"{name}: min(e - recomputed) {slack:.3g} m, margin {t.margin:.3g} >= float32 {f32:.3g}")
        t = art.tables[f"phi_safe_{part}"]
        X = t.grid.states
        l = planar_margin(X, wmap, spec) if part == "planar" else vertical_margin(X, wmap, spec)
        need = l - node_error_bound(t.grid, l).total
        tol = 2.0**-20 * np.abs(l).max()
        slack = float(np.min(need - np.asarray(t.values, float)))
        ok &= slack >= -tol and t.margin >= float32_term(t.values).value * (1 - 1e-6)
        detail.append(f"phi_safe_{part}: min(closed form - interpolation bound - table) {slack:.3g} m")
        out.append(CheckResult(f"margins {part}", bool(ok),
                               f"recomputed with hjreach.margins for a controller period {period:g} s: "
                               + "; ".join(detail)))
    return out


def _cell_check(art, part: str, wmap: WorkspaceMap, spec: SafeSetSpec, horizon: float) -> CheckResult:
    """Every grid cell containing a PhiSafer point: its worst-case 2 Delta reach box stays in phi_safe.

    A cell contains PhiSafer points iff its largest corner value exceeds eps (the interpolant is
    multilinear). Cells the one-level bound cannot certify are split in 2 per axis once (subcell
    corner values by interpolation, exact for a multilinear interpolant) and re-tested.
    """
    t = art.tables[f"v_kdelta_{part}"]
    npg = _np_grid(t)
    v = np.asarray(t.values, float)
    d = v.ndim
    cmax = v
    for j in range(d):
        cmax = np.maximum(cmax.take(range(cmax.shape[j] - 1), axis=j), cmax.take(range(1, cmax.shape[j]), axis=j))
    idx = np.argwhere(cmax > t.margin)
    dx = np.asarray(npg.spacing)
    lo = np.asarray(npg.lo) + idx * dx
    hi = lo + dx
    p = art.params

    def bound(clo, chi):
        if part == "planar":
            return ro.planar_cell_bound(clo, chi, wmap, spec, planar_inputs(p), horizon=horizon)
        a_lo, a_hi = -p["ac_az_max"], p["ac_az_max"]
        return ro.vertical_cell_bound(clo, chi, wmap, spec, (a_lo, a_hi), p["d_x_max"], p["d_v_max"],
                                      horizon=horizon)

    ok = bound(lo, hi) if idx.size else np.zeros(0, bool)
    failed = np.flatnonzero(~ok)
    refined_fail = 0
    if failed.size:
        import itertools
        for offs in itertools.product((0.0, 0.5), repeat=d):
            slo = lo[failed] + np.asarray(offs) * dx
            shi = slo + dx / 2
            corners = np.stack([slo + np.asarray(c) * dx / 2 for c in itertools.product((0, 1), repeat=d)], 1)
            vals = npg.interpolate(v, corners.reshape(-1, d)).reshape(len(failed), -1)
            need = vals.max(axis=1) > t.margin
            sub_ok = bound(slo, shi)
            refined_fail += int(np.sum(need & ~sub_ok))
    passed = refined_fail == 0
    return CheckResult(f"P3 {part} per-cell bound", passed,
                       f"{idx.shape[0]} cells contain PhiSafer points; {idx.shape[0] - failed.size} certified "
                       f"directly, {failed.size} split in 2^{d} subcells, {refined_fail} subcells not certified "
                       f"(worst-case reach box over 2 Delta in 20 windows vs the closed-form phi_safe)")


def summary(artifact) -> str:
    """Extra lines for `hjreach info`: the TEB figures (planner padding, hand-over level, TEB used)."""
    art = _load(artifact)
    s, p = art.scalars, art.params
    m = art.meta.get("map", {})
    lines = [
        "  quad10d tracking error bounds:",
        (f"    FaSTrack planner padding (kinematic planner |b| <= {p['b_max']:g} m/s): "
         f"x/y {s['planner_padding_xy']:.3f} m, z {s['planner_padding_z']:.3f} m"),
        (f"    hand-over level c = max V(0, 0, theta, omega) over the AC contract |theta| <= "
         f"{p['ac_theta_max_deg']:g} deg, |omega| <= {p['ac_omega_max']:g} rad/s (a_ref_max {p['a_ref_max']:g} m/s^2): "
         f"{s['handover_level_xy']:.4f} m^2 (sqrt c = {s['teb_xy_without_hold']:.3f} m; "
         f"{s['teb_origin_xy']:.3f} m from rest); z: c_z = {s['handover_level_z']:.4f} m^2"),
        (f"    TEB used (phi_safe inflation, grid spacing) = sqrt(c + {p['teb_hold_factor']:g} x hold "
         f"allowance): x/y {s['teb_xy']:.3f} m (hold {s['hold_allowance_xy']:.4f} m^2), "
         f"z {s['teb_z']:.3f} m (hold {s['hold_allowance_z']:.4f} m^2)"),
        (f"    map {m.get('name', '?')}: {len(m.get('obstacles', []))} obstacles; planar dx "
         f"{s['planar_dx']:.3f} m (TEB / {s['teb_xy'] / s['planar_dx']:.2f}); PhiSafer = T > {int(s['k'])} Delta"),
    ]
    return "\n".join(lines)
