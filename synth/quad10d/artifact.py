"""Assembling and writing the quad10d artifact (tables, sets, margins, TEBs, map)."""

from __future__ import annotations

import dataclasses
import json
import math
import resource
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth.pipeline import validate_run
from synth.quad10d.config import (
    INPUT_TOPIC,
    MODEL,
    SPEC,
    Config,
    _say,
    ac_acceleration,
    gate_set,
    handover_set,
    make_config,
    parameter_source,
    teb_from_level,
)
from synth.quad10d.reach import (
    PLANAR_AXES,
    PLANAR_UNITS,
    STATE_AXES,
    VERTICAL_AXES,
    VERTICAL_UNITS,
    ReachResult,
    _gridspec,
    planar_grid_shape,
    reach_f_bounds,
    safe_set_spec,
    solve_planar,
    solve_vertical,
)
from synth.quad10d.tracking import Tracking, solve_tracking
from synth.workspace import WorkspaceMap, load_map

# ---------------------------------------------------------------------------------------------
# 3. the artifact


def tebs(cfg: Config, track: Tracking, audited: dict | None = None) -> tuple[float, float]:
    """TEB = max(sqrt(c + f hold [+ hold]), TEB_AUDIT_FACTOR x the largest error the tracker audit
    reached with the shipped tables), per axis group (x/y, z).

    Both add one more hold: the SC may use any command (its smooth law) where V <= the smooth level
    (``smooth_level_xy`` >= c, ``smooth_level_z`` >= c_z, from ``smooth_teb_xy``/``_z``), which lifts V by at
    most one hold allowance before the table acts."""
    from synth.quad10d.checks import TEB_AUDIT_FACTOR

    f = cfg.p["teb_hold_factor"]
    a = audited or {"xy": 0.0, "z": 0.0}
    return (
        max(teb_from_level(track.smooth_xy, track.hold_xy, f), TEB_AUDIT_FACTOR * a["xy"]),
        max(teb_from_level(track.smooth_z, track.hold_z, f), TEB_AUDIT_FACTOR * a["z"]),
    )


#: why nodes of the shipped tracking tables command what they do where dV vanishes
CENTRE_REASON_XY = (
    "where dV/d omega = 0 the table commands the box centre, 0 rad: level attitude "
    "(any command is optimal for the game there; level adds no acceleration)"
)
RESTORING_REASON_Z = (
    "where dV/dv_zr = 0 (flat V: beyond the cost cap, or the flat bottom) the table "
    "commands the time-optimal law toward zero error for the authority left after the "
    "disturbance (synth.quad10d.rollouts.restoring_thrust), not the box centre (a "
    "descent of g - kT (u_min + u_max)/2)"
)


def restore_z_table(cfg: Config, track: Tracking) -> tuple[Tracking, int]:
    """Replace the z table's box-centre commands (zero gradient) by `ro.restoring_thrust`."""

    from synth.quad10d.checks import tracker_z_params
    from synth.quad10d.rollouts import restoring_thrust

    p = cfg.p
    u = np.asarray(track.control_z, float).copy()
    centre = np.isclose(u[..., 0], 0.5 * (p["u_T_min"] + p["u_T_max"]))
    u[..., 0] = np.where(centre, restoring_thrust(track.grid_z, tracker_z_params(p)), u[..., 0])
    return dataclasses.replace(track, control_z=u.astype(np.asarray(track.control_z).dtype)), int(
        centre.sum()
    )


def audit_tracker(cfg: Config, track: Tracking) -> dict:
    """The tracker audit (`checks.tracker_errors`) on the tables as they will be shipped."""
    from synth.quad10d.checks import tracker_errors

    t = _tracking_tables(cfg, track)
    return tracker_errors(
        t["tracking_control_xy"],
        t["tracking_value_xy"],
        t["tracking_control_z"],
        t["tracking_value_z"],
        cfg.p,
        sc_period=cfg.sc_period,
    )


def _tracking_tables(cfg: Config, track: Tracking) -> dict:
    from hjreach.artifact import Table

    p = cfg.p
    tables = {}
    gx = track.grid_x
    tables["tracking_value_xy"] = Table(
        "tracking_value_xy",
        _gridspec(gx, ("x_r", "v_r", "theta", "omega"), ("m", "m/s", "rad", "rad/s")),
        track.value_x,
        "value",
        {},
        0.0,
        "not a set table",
        {
            "value_units": "m^2 (sup_t x_r^2 under the optimal tracker)",
            "cost_cap_m2": (0.8 * gx.hi[0]) ** 2,
            "reference": "double integrator |a_ref| <= a_ref_max",
            "axes_apply_to": "x and y",
            "hold_rule": cfg.preset["hold_rule"]["xy"],
        },
    )
    tables["tracking_control_xy"] = Table(
        "tracking_control_xy",
        tables["tracking_value_xy"].grid,
        track.control_x,
        "control",
        {},
        0.0,
        "bang-bang table",
        {
            "control_set": {
                "type": "box",
                "lo": [-math.radians(p["u_max_deg"])],
                "hi": [math.radians(p["u_max_deg"])],
            },
            "units": "rad",
            "centre_reason": CENTRE_REASON_XY,
        },
        channels=("u",),
        interpolation="nearest",
    )
    gz = track.grid_z
    tables["tracking_value_z"] = Table(
        "tracking_value_z",
        _gridspec(gz, ("z_r", "v_zr"), ("m", "m/s")),
        track.value_z,
        "value",
        {},
        0.0,
        "not a set table",
        {
            "value_units": "m^2",
            "cost_cap_m2": (0.8 * gz.hi[0]) ** 2,
            "hold_rule": cfg.preset["hold_rule"]["z"],
        },
    )
    tables["tracking_control_z"] = Table(
        "tracking_control_z",
        tables["tracking_value_z"].grid,
        track.control_z,
        "control",
        {},
        0.0,
        "bang-bang table",
        {
            "control_set": {"type": "box", "lo": [p["u_T_min"]], "hi": [p["u_T_max"]]},
            "units": "thrust command (kT u_T = acceleration)",
            "zero_gradient_rule": RESTORING_REASON_Z,
        },
        channels=("u_T",),
        interpolation="nearest",
    )
    return tables


#: the value a certified node gets where the HJ value is not positive (m): any positive value is sound
CERT_FLOOR = 1e-3


def _cell_bound_fn_cfg(p: dict, part: str, wmap, spec, H: float):
    from synth.quad10d import rollouts as ro
    from synth.quad10d.checks import planar_inputs

    w = 1 if H == 0 else 20  # horizon 0: the box itself
    if part == "planar":
        return lambda lo, hi: ro.planar_cell_bound(
            lo, hi, wmap, spec, planar_inputs(p), horizon=H, windows=w
        )
    return lambda lo, hi: ro.vertical_cell_bound(
        lo,
        hi,
        wmap,
        spec,
        (-p["ac_az_max"], p["ac_az_max"]),
        p["d_x_max"],
        p["d_v_max"],
        horizon=H,
        windows=w,
    )


#: cell tables store V rounded down to multiples of 1/CELL_QUANTUM m (exact in float32; the
#: continuous corner minima do not compress, and the DM reads only the side of the level)
CELL_QUANTUM = 256


@dataclass(frozen=True)
class CellTable:
    """A set table with one value per cell of the reach grid refined by `factors` (looked up nearest
    on the cell centres): max(min over the cell of the node table's interpolant - its margin,
    CERT_FLOOR where the reach-box bound proves the cell), a lower bound of V on the whole cell."""

    factors: tuple[int, ...]
    values: np.ndarray
    certified: int  # cells the reach-box bound proves safe
    positive: int  # cells the table calls safe (certified or by the HJ bound)

    def within(self, other: CellTable) -> CellTable:
        """The cells of both (the min of the two lower bounds)."""
        vals = np.minimum(self.values, other.values)
        return dataclasses.replace(self, values=vals, positive=int((vals > 0).sum()))


def cell_table(grid, node_values, node_margin: float, fine_ok: np.ndarray, factors) -> CellTable:
    """`CellTable` from a node table (values, margin) and the certified fine cells `fine_ok`."""
    from synth.quad10d import rollouts as ro

    hj = ro.cell_min(ro.refine_multilinear(node_values, factors)) - node_margin
    hj = np.floor(hj * CELL_QUANTUM) / CELL_QUANTUM  # down: still a lower bound, and compressible
    vals = np.where(fine_ok, np.maximum(hj, CERT_FLOOR), hj).astype(np.float32)
    return CellTable(
        tuple(int(f) for f in factors), vals, int(fine_ok.sum()), int((vals > 0).sum())
    )


def cell_grid(grid, factors):
    """The grid of the cell centres of `grid` refined by `factors` (a nearest lookup on it finds the
    cell that holds the state; the outer half cells fall off it and read as unsafe)."""
    from hjreach.artifact import Grid

    dx = np.asarray(grid.spacing) / np.asarray(factors)
    shape = tuple(int((n - 1) * f) for n, f in zip(grid.shape, factors))
    lo = tuple(float(v) for v in np.asarray(grid.lo) + dx / 2)
    hi = tuple(float(v) for v in np.asarray(grid.hi) - dx / 2)
    return Grid.named(grid.axes, grid.units, lo, hi, shape, (False,) * grid.ndim)


def certify_reach(cfg: Config, wmap: WorkspaceMap, spec, res: ReachResult, part: str):
    """Grant the sets where a proof independent of the HJ solve says so ("tight enough").

    Every grid cell whose worst-case reach box over the set's horizon (2 Delta for TTF2D, k Delta for
    PhiSafer; any measurable input, `rollouts.planar_cell_bound` / `vertical_cell_bound`) stays in
    the closed-form phi_safe is certified. A node all of whose cells are certified gets
    max(V - e, V, CERT_FLOOR): inside a certified cell every state is proven safe, whatever the
    interpolant says; a cell that is not certified has no certified corner, so there the table is
    V - e and the HJ bound argues as before. With the preset's `<part>_cells` factors the DM's sets
    are also built as cell tables (`CellTable`, FORMAT.md "Cell tables") in `cells` of the result.
    Returns the updated result and the node masks.
    """

    from synth.quad10d import rollouts as ro

    p = cfg.p
    factors = cfg.preset.get(f"{part}_cells")
    masks, shipped, margins, tables = {}, {}, dict(res.margins), {}
    # each horizon's bound is tried only where the shorter one's holds, so the sets nest as the
    # DM's must (PhiSafer inside the safe side of TTF2D inside phi_safe); the true reach sets are
    # monotone in the horizon, and the first window of any horizon holds the cell itself
    prev_cells, prev_fine = None, None
    if factors is not None:
        lbound = _cell_bound_fn_cfg(p, part, wmap, spec, 0.0)
        prev_cells = ro.certify_cells(res.grid, ro.inflated(lbound, ro.CELL_INFLATION))
        prev_fine = ro.certify_fine(res.grid, lbound, factors, coarse=prev_cells)
        tables["l"] = cell_table(res.grid, res.l, margins["l"][0], prev_fine, factors)
    for key, H in (("v2", 2 * cfg.delta), ("vk", cfg.k * cfg.delta)):
        bound = _cell_bound_fn_cfg(p, part, wmap, spec, H)
        # with cell tables, the node grid's cells are certified once, grown as the cell tables' are
        grown = bound if factors is None else ro.inflated(bound, ro.CELL_INFLATION)
        cells = ro.certify_cells(res.grid, grown, within=prev_cells)
        mask = ro.certified_nodes(res.grid, cells)
        t = getattr(res, key)
        raw = res.raw[key]
        granted = np.maximum(t, np.maximum(raw, CERT_FLOOR))
        m, src = margins[key]
        if key in res.uncertain:
            # certified-only: no node the proof does not cover is positive, so no cell without a
            # certificate has a positive corner and its interpolant is <= -CERT_FLOOR throughout
            shipped[key] = np.where(mask, granted, np.minimum(t, -CERT_FLOOR))
            src = (
                f"CERTIFIED-ONLY: the HJ values are not trusted ({res.uncertain[key]}); every node "
                f"the reach-box proof does not certify holds min(V - e, -{CERT_FLOOR:g}) (not safe); "
                + src
            )
        else:
            shipped[key] = np.where(mask, granted, t)
        masks[key] = mask
        margins[key] = (
            m,
            src + f"; certified: {int(cells.sum())} of {cells.size} cells proven safe over "
            f"{H:g} s by the reach-box bound (any input), {int(mask.sum())} nodes whose cells "
            f"are all certified hold max(V - e, V, {CERT_FLOOR:g}) (table {{name}}_certified)",
        )
        if factors is not None:
            fine = ro.certify_fine(res.grid, bound, factors, coarse=cells, within=prev_fine)
            # TTF2D / PhiSafer inside the phi_safe cells: phi_safer within phi_safe as the DM reads
            # both (a certified reach box over [0, H] holds the cell, so no certified cell is lost)
            tables[key] = cell_table(res.grid, shipped[key], m, fine, factors).within(tables["l"])
            prev_cells, prev_fine = cells, fine
    # the T table takes the certificates too: a node whose cells are proven safe over H has T >= H
    cert_T = np.where(masks["vk"], np.inf, np.where(masks["v2"], 2 * cfg.delta, 0.0))
    T = np.maximum(res.T, cert_T)
    m, src = margins["T"]
    margins["T"] = (
        m,
        src
        + f"; raised to 2 Delta on the {int(masks['v2'].sum())} nodes certified over 2 Delta and "
        f"to +inf on the {int(masks['vk'].sum())} certified over k Delta (the reach-box proof)",
    )
    return (
        dataclasses.replace(
            res, v2=shipped["v2"], vk=shipped["vk"], T=T, margins=margins, cells=tables
        ),
        masks,
    )


def _certified_only(res: ReachResult, key: str) -> dict:
    """The table attr that marks a table shipped certified-only (FORMAT.md), with the reason."""
    return {"certified_only": res.uncertain[key]} if key in res.uncertain else {}


#: nodes per axis of the attitude gate tables
GATE_NODES = 81


def attitude_gate_tables(p: dict) -> dict:
    """PhiSafer's hand-back gate per horizontal axis: {(theta, omega) in the gate set `gate_set`, the
    model's AC-reachable set, inside the take-over set where c was taken}.

    The value is the polygon's gauge max_i (n_i z - o_i) (<= 0 inside), a convex function, so the
    bilinear interpolant of its node values is never below it (Jensen on the cell's corner weights):
    {interpolant <= 0} lies inside the polygon, and the table needs no interpolation margin.
    """
    from hjreach.artifact import Grid, SetSpec, Table

    hs = gate_set(p)
    out = {}
    for ax in ("x", "y"):
        lo = (-1.25 * hs.theta_max, -1.25 * hs.omega_max)
        hi = (1.25 * hs.theta_max, 1.25 * hs.omega_max)
        g = Grid.named(
            (f"theta_{ax}", f"omega_{ax}"), ("rad", "rad/s"), lo, hi, (GATE_NODES, GATE_NODES), None
        )
        TH, OM = np.meshgrid(*g.coordinates, indexing="ij")
        vals = hs.excess(np.stack([TH, OM], axis=-1))
        name = f"attitude_gate_{ax}"
        out[name] = Table(
            name,
            g,
            vals,
            "value",
            {
                "phi_safer": SetSpec(
                    0.0,
                    "le",
                    f"PhiSafer (attitude, {ax}): (theta_{ax}, omega_{ax}) inside the attitudes the "
                    "AC contract can produce on the model, inside the take-over set where the "
                    "hand-over level c was taken",
                )
            },
            0.0,
            "none needed: a convex gauge, whose bilinear interpolant is never below it",
            {"value_units": "gauge of the hand-over polygon (mixed rad, rad/s; <= 0 inside)"},
        )
    return out


def _cell_set_table(name: str, node_grid, ct: CellTable, node, node_name: str):
    """The DM's set table `name` as a cell table (`CellTable`) derived from the node table `node`."""
    from hjreach.artifact import Table
    from synth.margins import float32_term

    f32 = float32_term(ct.values)
    n = int(ct.values.size)
    return Table(
        name,
        cell_grid(node_grid, ct.factors),
        ct.values,
        "value",
        node.sets,
        f32.value,
        f"one value per cell of {node_name}'s grid split {'x'.join(map(str, ct.factors))} "
        f"(nearest lookup on the cell centres finds the state's cell): the min over the cell of "
        f"{node_name}'s interpolant minus its margin {node.margin:.3g} (the min of a multilinear "
        f"interpolant over a box is at a corner), rounded down to 1/{CELL_QUANTUM} m, raised to {CERT_FLOOR:g} on the {ct.certified} "
        f"of {n} cells the reach-box bound proves safe over {node.attrs['horizon_s']:g} s (any "
        f"input; boxes grown by 1e-9 of a cell); {ct.positive} cells positive; margin: "
        f"{f32.name} {f32.value:.3g} ({f32.how})",
        {
            **{k: v for k, v in node.attrs.items() if k != "cell_table"},
            "node_table": node_name,
            "cell_factors": list(ct.factors),
            "certified_cells": ct.certified,
            "positive_cells": ct.positive,
        },
        interpolation="nearest",
    )


def to_artifact(
    cfg: Config,
    wmap: WorkspaceMap,
    track: Tracking,
    planar: ReachResult,
    vertical: ReachResult,
    *,
    command: str,
    audited: dict | None = None,
    certified: dict | None = None,
):
    from hjreach.artifact import Artifact, SetSpec, Table

    p, k, d = cfg.p, cfg.k, cfg.delta
    teb_xy, teb_z = tebs(cfg, track, audited)
    pad_xy, pad_z = (
        math.sqrt(max(track.planner_min_xy, 0.0)),
        math.sqrt(max(track.planner_min_z, 0.0)),
    )
    tables = {}
    for part, res, axes, units in (
        ("planar", planar, PLANAR_AXES, PLANAR_UNITS),
        ("vertical", vertical, VERTICAL_AXES, VERTICAL_UNITS),
    ):
        gs = _gridspec(res.grid, axes, units)
        (m2, s2), (mk, sk), (ml, sl) = res.margins["v2"], res.margins["vk"], res.margins["l"]
        common = {
            "value_units": "m (signed phi_safe margin, min along the worst trajectory, minus the "
            "per-node error bound: see margin_source)"
        }
        tables[f"v_2delta_{part}"] = Table(
            f"v_2delta_{part}",
            gs,
            res.v2,
            "value",
            {
                "ttf2d": SetSpec(
                    0.0,
                    "le",
                    f"TTF2D ({part}): some admissible input leaves phi_safe within "
                    f"2 Delta = {2 * d:g} s",
                )
            },
            m2,
            s2,
            {**common, "horizon_s": 2 * d, **_certified_only(res, "v2")},
        )
        tables[f"v_kdelta_{part}"] = Table(
            f"v_kdelta_{part}",
            gs,
            res.vk,
            "value",
            {
                "phi_safer": SetSpec(
                    0.0,
                    "gt",
                    f"PhiSafer ({part}): no admissible input leaves phi_safe "
                    f"within k Delta = {k * d:g} s (k = {k})",
                )
            },
            mk,
            sk,
            {**common, "horizon_s": k * d, "k": k, **_certified_only(res, "vk")},
        )
        for key, name in (("v2", f"v_2delta_{part}"), ("vk", f"v_kdelta_{part}")):
            t_ = tables[name]
            node = f"{name}_nodes" if key in res.cells else name
            tables[name] = Table(
                node,
                t_.grid,
                t_.values,
                t_.kind,
                {} if key in res.cells else t_.sets,
                t_.margin,
                t_.margin_source.replace("{name}", node),
                t_.attrs if key not in res.cells else {**t_.attrs, "cell_table": name},
            )
            if key in res.cells:
                tables[node] = tables.pop(name)
                tables[name] = _cell_set_table(name, gs, res.cells[key], t_, node)
            if certified and part in certified:
                tables[f"{name}_certified"] = Table(
                    f"{name}_certified",
                    gs,
                    certified[part][key].astype(np.float32),
                    "certificate",
                    {},
                    0.0,
                    f"1 at the nodes of {node} all of whose cells the reach-box bound proves safe (not a DM table)",
                    {"horizon_s": 2 * d if key == "v2" else k * d},
                )
            b = res.bounds[key]
            tables[f"{name}_error_bound"] = Table(
                f"{name}_error_bound",
                gs,
                b.total,
                "error_bound",
                {},
                0.0,
                f"the per-node bound e(x) subtracted from {node} (not a DM table)",
                {
                    "value_units": "m",
                    "shipped_as": f"{node} = V - e",
                    "parts_max": {k_: float(a.max()) for k_, a in b.parts.items()},
                    "f_bound": reach_f_bounds(p, part),
                    "period_s": max(cfg.ac_period, cfg.sc_period),
                },
            )
        name = f"phi_safe_{part}"
        node = f"{name}_nodes" if "l" in res.cells else name
        phi_safe = SetSpec(
            0.0,
            "gt",
            f"phi_safe ({part}): the straight braking path at a_ref_max, "
            "inflated by the TEB, misses every obstacle and stays in the map",
        )
        tables[node] = Table(
            node,
            gs,
            res.l,
            "value",
            {} if "l" in res.cells else {"phi_safe": phi_safe},
            ml,
            sl,
            {"value_units": "m (closed-form margin minus its per-node interpolation bound)"}
            | ({"horizon_s": 0.0, "cell_table": name} if "l" in res.cells else {}),
        )
        if "l" in res.cells:
            tables[name] = _cell_set_table(
                name,
                gs,
                res.cells["l"],
                dataclasses.replace(tables[node], sets={"phi_safe": phi_safe}),
                node,
            )
        tables[f"ttf_{part}"] = Table(
            f"ttf_{part}",
            gs,
            res.T,
            "time_to_failure",
            {},
            *res.margins["T"],
            {"horizon_s": k * d, "output_times_s": [float(t) for t in res.times]},
        )
    tables.update(_tracking_tables(cfg, track))
    tables.update(attitude_gate_tables(p))
    th = math.radians(p["ac_theta_max_deg"])
    hs = handover_set(p)
    scalars = {
        "teb_xy": teb_xy,
        "teb_z": teb_z,
        "handover_level_xy": track.c_xy,
        "handover_level_z": track.c_z,
        "smooth_level_xy": track.smooth_xy,
        "smooth_level_z": track.smooth_z,
        "hold_allowance_xy": track.hold_xy,
        "hold_allowance_z": track.hold_z,
        "teb_xy_without_hold": math.sqrt(track.c_xy),
        "teb_origin_xy": math.sqrt(max(track.v0_xy, 0.0)),
        "planner_padding_xy": pad_xy,
        "planner_padding_z": pad_z,
        "k": float(k),
        "a_ac_xy": ac_acceleration(p),
        "handover_theta_max": hs.theta_max,
        "handover_omega_max": hs.omega_max,
        "planar_dx": planar.grid.spacing[0],
        "teb_xy_audited": (audited or {}).get("xy", 0.0),
        "teb_z_audited": (audited or {}).get("z", 0.0),
    }
    from synth.workspace import default_map_path

    source = (
        "artifacts/maps/city.json (default map)"
        if Path(wmap.source) == default_map_path()
        else wmap.source
    )
    meta = {
        "map": wmap.to_dict(),
        "map_source": source,
        "planner_obstacles": wmap.inflated(max(pad_xy, pad_z)),
        "phi_safe_inflated_obstacles": wmap.inflated(teb_xy),
        "resolution": cfg.resolution,
        "parameter_source": parameter_source(p),
        "preset": {k_: list(v) if isinstance(v, tuple) else v for k_, v in cfg.preset.items()},
        "handover_argmax": {"theta": track.handover_argmax[0], "omega": track.handover_argmax[1]},
        "handover_set": {
            **hs.to_dict(),
            "what": "outer polygon {z: normals z <= offsets}, z = (theta, omega) per horizontal "
            "axis, of the attitudes the AC contract can produce from rest (dynamics/attitude.py), "
            "grown by the plant's error attitude_error_deg: the take-over set c is taken over",
        },
        "gate_set": {
            **gate_set(p).to_dict(),
            "what": "the same polygon without the growth: PhiSafer's hand-back gate",
        },
        "sc_command_set": {
            "type": "box",
            "lo": [-math.radians(p["u_max_deg"]), -math.radians(p["u_max_deg"]), p["u_T_min"]],
            "hi": [math.radians(p["u_max_deg"]), math.radians(p["u_max_deg"]), p["u_T_max"]],
            "what": "what the SC (the tracking tables) may command on the input topic; the "
            "input_set is the AC's contract, a subset",
        },
        "tracking_converged": track.converged,
        "tracking_residual": track.residual,
        "conventions": "T = min(T_planar, T_vertical): phi_safe/phi_safer are the intersection of the "
        "planar and vertical parts, ttf2d their union (FORMAT.md).",
    }
    input_set = {
        "type": "box",
        "lo": [-th, -th, (p["g"] - p["ac_az_max"]) / p["kT"]],
        "hi": [th, th, (p["g"] + p["ac_az_max"]) / p["kT"]],
        "topic": INPUT_TOPIC,
        "channels": ["pitch_cmd_rad", "roll_cmd_rad", "thrust_cmd"],
    }
    return Artifact(
        model=MODEL,
        delta=d,
        params=p,
        command=command,
        input_set=input_set,
        ac_period=cfg.ac_period,
        sc_period=cfg.sc_period,
        tables=tables,
        scalars=scalars,
        meta=meta,
        state_axes=STATE_AXES,
    )


def estimate_memory(
    *, resolution: str = "default", params: dict | None = None, map_file: str | None = None
) -> int:
    """Rough peak bytes: 0.5 GiB of runtime plus ~400 bytes per planar node (the solve's output stack
    of ~14 horizons in float32 and float64, the error-bound arrays). Measured 1.23 GB RSS at default
    (2.1M nodes), 0.6 GB at coarse. The TEB is not known before the tracking solve; 1 m is assumed
    (the default contract's TEB is about that; a smaller TEB means a finer planar grid)."""
    cfg = make_config(
        delta=0.1, resolution=resolution, params=params, ac_period=0.01, sc_period=0.01
    )
    shape = planar_grid_shape(
        load_map(map_file), 1.0, cfg.preset["planar_spacing_per_teb"], cfg.preset["planar_v"]
    )
    return int(512 * 2**20 + int(np.prod(shape)) * 400)


def make_artifact(
    *,
    delta: float,
    resolution: str = "default",
    params: dict | None = None,
    ac_period: float = 0.01,
    sc_period: float = 0.01,
    map_file: str | None = None,
    progress: bool = True,
    command: str = "",
):
    """Run the whole pipeline (`synth.quad10d`) and return the `Artifact` record (no file I/O)."""
    run = validate_run(
        SPEC,
        delta=delta,
        ac_period=ac_period,
        sc_period=sc_period,
        resolution=resolution,
        map_file=map_file,
    )
    delta, ac_period, sc_period = run.delta, run.ac_period, run.sc_period
    cfg = make_config(
        delta=delta, resolution=resolution, params=params, ac_period=ac_period, sc_period=sc_period
    )
    wmap = load_map(map_file)
    t0 = time.perf_counter()
    track = solve_tracking(cfg, progress)
    track, n_restored = restore_z_table(cfg, track)
    audited = audit_tracker(cfg, track)
    t1 = time.perf_counter()
    teb_xy, teb_z = tebs(cfg, track, audited)
    _say(
        progress,
        f"tracker audit with the shipped tables ({n_restored} z nodes at the box centre now "
        f"command the restoring law): largest errors x/y {audited['xy']:.4f} m ({audited['xy_how']}), "
        f"z {audited['z']:.4f} m ({audited['z_how']})",
    )
    _say(
        progress,
        f"TEB x/y {teb_xy:.3f} m (hand-over level {track.c_xy:.3f} m^2 + hold {track.hold_xy:.3f}), "
        f"z {teb_z:.3f} m (level {track.c_z:.4f} + hold {track.hold_z:.4f}); "
        f"planner padding {math.sqrt(max(track.planner_min_xy, 0)):.3f} m",
    )
    spec = safe_set_spec(cfg.p, teb_xy, teb_z)
    planar = solve_planar(cfg, wmap, spec, progress)
    vertical = solve_vertical(cfg, wmap, spec, progress)
    certified = {}
    planar, certified["planar"] = certify_reach(cfg, wmap, spec, planar, "planar")
    vertical, certified["vertical"] = certify_reach(cfg, wmap, spec, vertical, "vertical")
    t2 = time.perf_counter()
    timings = {
        "tracking": round(t1 - t0, 2),
        "planar": round(planar.wall, 2),
        "vertical": round(vertical.wall, 2),
        "total_solve": round(t2 - t0, 2),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    _say(progress, f"solved in {t2 - t0:.1f} s; timings {json.dumps(timings)}")
    art = to_artifact(
        cfg, wmap, track, planar, vertical, command=command, audited=audited, certified=certified
    )
    refuse_refuted(art, progress)
    return art


def refuse_refuted(art, progress: bool = False) -> None:
    """Run the audit (closed forms re-derived, counterexample search on every DM table, TEBs with
    the shipped tracker) and raise ConfigError naming the first refuted table instead of shipping."""
    from hjreach.errors import ConfigError
    from synth.quad10d.checks import audit, consistency_checks, teb_checks

    for r in consistency_checks(art) + teb_checks(art):
        _say(progress, r.line())
        if not r.passed:
            raise ConfigError(r.name, f"refused by the audit: {r.detail}")
    for a in audit(art):
        _say(progress, a.result().line())
        if a.counterexamples:  # a table that calls nothing safe is useless, not refuted: the
            raise a.refusal()  # region-share rule (`hjreach.cli.assess`) judges it
