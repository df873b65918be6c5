"""Tracking error bounds (FaSTrack max-cost games per axis) and the bang-bang tracking tables."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.quad10d.config import Config, _say, _settings, models

# ---------------------------------------------------------------------------------------------
# 1. tracking

#: The tracking solves stop when the interior rate is below this share of its largest value.
TRACK_RTOL = 1e-2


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
    below the cap never sees it) and stops values creeping at the grid edge. The uncapped cost
    converges on the coarse tracking grid only after more than the default
    ``track_max_time`` and moves the TEB and with it the planar grid, where the observed-order rule
    then refuses the coarse reach tables: it stays for the next wave, with the grid-refinement study
    in benchmarks/quad_teb_refinement.py.

    float32 (the tables ship in float32). Zero-slope ghost cells (`hjreach.solver.boundary.constant`,
    the monotone closure, which also keeps float32 round-off from being amplified): the state
    beyond the grid edge is treated as the edge state, so V never exceeds the largest cost on the
    grid and nothing creeps in from the edge (with extrapolated ghosts the uncapped solve keeps
    rising at the x edges and never passes the interior test). The solve stops when the interior
    rate max |dV/dtau| is below ``track_tol`` and below 1 % of its largest value in the solve
    (`solve_to_convergence`); ``track_max_time`` is only a safeguard, and a solve that reaches it
    reports ``converged=False``.
    """
    import dataclasses

    from hjreach.solver import solve_to_convergence

    cap = (0.8 * grid.hi[0]) ** 2
    l = np.minimum(grid.states[..., 0] ** 2, cap)
    settings = dataclasses.replace(_settings(scheme), boundary="constant", dtype="float32")
    return solve_to_convergence(
        model,
        grid,
        l,
        kind="max_cost",
        tol=p["track_tol"],
        rtol=TRACK_RTOL,
        max_time=p["track_max_time"],
        interior_margin=2,
        check_every=100,
        settings=settings,
        progress=progress,
    )


def _require_converged(sols: dict, p: dict) -> None:
    """Refuse tracking values that were still rising when ``track_max_time`` cut the solve off.

    A max-cost value below its limit gives a TEB that is too small, so a cut-off solve is an
    error, not a warning (raise ``track_max_time`` or loosen ``track_tol``).
    """
    from hjreach.errors import SolverError

    bad = {k: s for k, s in sols.items() if not s.converged}
    if bad:
        what = ", ".join(
            f"{k} (interior rate {float(s.residual):.3g} m^2/s at tau = {float(s.times[-1]):.3g} s)"
            for k, s in bad.items()
        )
        raise SolverError(
            f"tracking max-cost solves still rising at track_max_time = {p['track_max_time']:g} s: "
            f"{what}; the test is rate < track_tol = {p['track_tol']:g} m^2/s and < {TRACK_RTOL:g} "
            "x its peak: raise it with --set track_max_time=... (a safeguard, not the horizon)"
        )


def handover_level(grid, values, theta_max: float, omega_max: float, samples: int = 81):
    """c = max over |theta| <= theta_max, |omega| <= omega_max of the interpolated V(0, 0, theta, omega).

    The interpolant is multilinear, so its max over the box is attained on the box's grid lines or at
    its boundary: a dense sample that contains every node in the box and the box's edges is exact.
    """
    npg = grid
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
    from hjreach.solver.control import optimal_control_table

    p = cfg.p
    ref_x, ref_z, plan_x, plan_z, _, _ = models(p)
    pre = cfg.preset
    gx = _track_grid(
        pre["track_xy"],
        (p["track_x_range"], p["track_v_range"], p["track_theta_range"], p["track_omega_range"]),
    )
    gz = _track_grid(pre["track_z"], (p["track_z_range"], p["track_vz_range"]))
    gpx = _track_grid(
        pre["planner_xy"],
        (p["track_x_range"], p["track_v_range"], p["track_theta_range"], p["track_omega_range"]),
    )
    _say(progress, f"tracking x/y (double-integrator reference) on {gx.shape}")
    sx = _max_cost(ref_x, gx, p, pre["track_scheme"], progress)
    _say(progress, f"tracking z (double-integrator reference) on {gz.shape}")
    sz = _max_cost(ref_z, gz, p, pre["track_scheme"], progress)
    _say(progress, f"tracking x/y (kinematic planner) on {gpx.shape}")
    spx = _max_cost(plan_x, gpx, p, pre["track_scheme"], progress)
    spz = _max_cost(plan_z, gz, p, pre["track_scheme"], progress)
    _require_converged({"ref_xy": sx, "ref_z": sz, "planner_xy": spx, "planner_z": spz}, p)
    vx, vz = np.asarray(sx.final, float), np.asarray(sz.final, float)
    c, arg = handover_level(gx, vx, math.radians(p["ac_theta_max_deg"]), p["ac_omega_max"])
    npz = gz
    c_z = max(float(npz.interpolate(vz, np.zeros((1, 2)))[0]), 0.0)
    hold_xy = hold_allowance(ref_x, gx, vx, c, cfg.sc_period)
    hold_z = hold_allowance(ref_z, gz, vz, c_z, cfg.sc_period)
    v0 = float(gx.interpolate(vx, np.zeros((1, 4)))[0])
    # bang-bang tracker: u*(x) from the central-difference gradient of V (float32, as solved)
    ux = optimal_control_table(ref_x, gx, vx.astype(np.float32))
    uz = optimal_control_table(ref_z, gz, vz.astype(np.float32))
    return Tracking(
        grid_x=gx,
        value_x=vx,
        control_x=ux,
        grid_z=gz,
        value_z=vz,
        control_z=uz,
        c_xy=c,
        c_z=c_z,
        handover_argmax=arg,
        hold_xy=hold_xy,
        hold_z=hold_z,
        v0_xy=v0,
        planner_min_xy=float(np.min(spx.final)),
        planner_min_z=float(np.min(spz.final)),
        converged={
            "ref_xy": bool(sx.converged),
            "ref_z": bool(sz.converged),
            "planner_xy": bool(spx.converged),
            "planner_z": bool(spz.converged),
        },
        residual={
            "ref_xy": float(sx.residual),
            "ref_z": float(sz.residual),
            "planner_xy": float(spx.residual),
            "planner_z": float(spz.residual),
        },
    )
