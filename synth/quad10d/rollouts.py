"""Independent numpy checks for the quadrotor pipeline: interpolation, worst-case rollouts, cell bounds.

Nothing here reads the reach tables' set definitions to decide safety: phi_safe comes from the closed
form in `synth.workspace`, trajectories from exact integration of piecewise-constant inputs
(workspace model) or RK4 with small steps (tracking models), so a wrong table makes these checks fail.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from hjreach.grid import Grid
from hjreach.interp import Interpolator
from synth.workspace import (
    SafeSetSpec,
    WorkspaceMap,
    planar_margin,
    stop_offset_planar,
    vertical_margin,
)

# ---------------------------------------------------------------------------------------------
# tracking rollouts (10D per-axis model, double-integrator reference)


@dataclass(frozen=True)
class TrackerParams:
    n0: float
    d1: float
    d0: float
    g: float
    u_max: float
    a_ref_max: float
    d_x_max: float
    d_v_max: float


def track_x_rhs(x: np.ndarray, u: np.ndarray, dist: np.ndarray, p: TrackerParams) -> np.ndarray:
    """(x_r, v_r, theta, omega) rates; dist = (a_ref, d_x, d_v)."""
    return np.stack(
        [
            x[:, 1] + dist[:, 1],
            p.g * np.tan(x[:, 2]) - dist[:, 0] + dist[:, 2],
            -p.d1 * x[:, 2] + x[:, 3],
            -p.d0 * x[:, 2] + p.n0 * u,
        ],
        axis=-1,
    )


def tracker_rollouts_x(
    grid: Grid,
    values: np.ndarray,
    x0: np.ndarray,
    p: TrackerParams,
    *,
    horizon: float,
    sc_period: float,
    dt: float = 1e-3,
    disturbance: str = "worst",
) -> dict:
    """Roll out the bang-bang tracker (sign of dV/d omega, held for sc_period) against the worst-case
    reference acceleration and disturbance from the value gradient (re-chosen every dt).

    Returns max |x_r| per rollout, whether any left the grid, and the final states.
    """
    grad = Interpolator(grid, grid.gradient(values))  # built once: the loops below only read it
    x = np.array(x0, dtype=float)
    n = x.shape[0]
    hold = max(1, round(sc_period / dt))
    steps = math.ceil(horizon / dt)
    max_err = np.abs(x[:, 0]).copy()
    left = np.zeros(n, bool)
    u = np.zeros(n)
    for k in range(steps):
        gk = grad(np.clip(x, grid.lo, grid.hi))
        if k % hold == 0:
            u = np.where(gk[:, 3] > 0, -p.u_max, p.u_max)
        if disturbance == "worst":
            dist = np.stack(
                [
                    np.where(-gk[:, 1] > 0, p.a_ref_max, -p.a_ref_max),
                    np.where(gk[:, 0] > 0, p.d_x_max, -p.d_x_max),
                    np.where(gk[:, 1] > 0, p.d_v_max, -p.d_v_max),
                ],
                axis=-1,
            )
        else:  # "push": the reference and disturbance push x_r away from zero regardless of V
            s = np.where(x[:, 0] >= 0, 1.0, -1.0)
            dist = np.stack([-s * p.a_ref_max, s * p.d_x_max, s * p.d_v_max], axis=-1)
        k1 = track_x_rhs(x, u, dist, p)
        k2 = track_x_rhs(x + dt / 2 * k1, u, dist, p)
        k3 = track_x_rhs(x + dt / 2 * k2, u, dist, p)
        k4 = track_x_rhs(x + dt * k3, u, dist, p)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        max_err = np.maximum(max_err, np.abs(x[:, 0]))
        left |= ~grid.inside(x)
    return {"max_err": max_err, "left_grid": left, "final": x}


@dataclass(frozen=True)
class TrackerZParams:
    kT: float
    g: float
    u_T_min: float
    u_T_max: float
    a_ref_max: float
    d_z_max: float
    d_v_max: float


def tracker_rollouts_z(
    grid: Grid,
    values: np.ndarray,
    x0: np.ndarray,
    p: TrackerZParams,
    *,
    horizon: float,
    sc_period: float,
    dt: float = 1e-3,
) -> dict:
    """z tracker (thrust bang-bang on dV/dv_zr, held for sc_period) against the worst case."""
    grad = Interpolator(grid, grid.gradient(values))  # built once: the loops below only read it
    x = np.array(x0, dtype=float)
    hold = max(1, round(sc_period / dt))
    max_err = np.abs(x[:, 0]).copy()
    left = np.zeros(x.shape[0], bool)
    u = np.zeros(x.shape[0])
    for k in range(math.ceil(horizon / dt)):
        gk = grad(np.clip(x, grid.lo, grid.hi))
        if k % hold == 0:
            u = np.where(gk[:, 1] > 0, p.u_T_min, p.u_T_max)
        a_ref = np.where(-gk[:, 1] > 0, p.a_ref_max, -p.a_ref_max)
        dz = np.where(gk[:, 0] > 0, p.d_z_max, -p.d_z_max)
        dv = np.where(gk[:, 1] > 0, p.d_v_max, -p.d_v_max)
        # exact for constant inputs over dt (double integrator)
        acc = p.kT * u - p.g - a_ref + dv
        x = np.stack(
            [x[:, 0] + (x[:, 1] + dz) * dt + 0.5 * acc * dt**2, x[:, 1] + acc * dt], axis=-1
        )
        max_err = np.maximum(max_err, np.abs(x[:, 0]))
        left |= ~grid.inside(x)
    return {"max_err": max_err, "left_grid": left, "final": x}


# ---------------------------------------------------------------------------------------------
# P3 for the workspace: worst-case bang-bang rollouts and a per-cell reach bound


@dataclass(frozen=True)
class PlanarInputs:
    a_max: float  # |a_i| <= a_max (AC acceleration per axis)
    d_p_max: float
    d_v_max: float


def _planar_path(
    x0: np.ndarray, accs: np.ndarray, dps: np.ndarray, seg: float, samples: int
) -> np.ndarray:
    """States along piecewise-constant (a, d_v, d_p) segments of length seg, exact integration.

    x0 (N, 4); accs, dps (N, S, 2) total acceleration and position disturbance per segment.
    Returns (N, S * samples + 1, 4)."""
    out = [x0]
    x = x0.copy()
    for s in range(accs.shape[1]):
        a, dp = accs[:, s], dps[:, s]
        p0, v0 = x[:, :2], x[:, 2:]
        for j in range(1, samples + 1):
            t = seg * j / samples
            out.append(np.concatenate([p0 + (v0 + dp) * t + 0.5 * a * t**2, v0 + a * t], axis=-1))
        x = out[-1]
    return np.stack(out, axis=1)


def planar_worst_case_rollouts(
    x0: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    inputs: PlanarInputs,
    *,
    horizon: float,
    ac_period: float,
    samples_per_period: int = 2,
) -> dict:
    """Min closed-form phi_safe margin along bang-bang input signals over [0, horizon].

    Signals: every constant corner of the acceleration box (a_i in {-a, 0, a}) with the
    disturbance aligned to it; every one-switch pair of distinct nonzero corners at 1/2 of the
    horizon and the four reversals (c then -c) at 1/4 and 3/4; and a greedy adversary that, at each AC period, picks the corner whose constant
    continuation to the horizon ends with the smallest margin. Returns per-state min margin.
    """
    x0 = np.asarray(x0, float)
    n = x0.shape[0]
    periods = max(1, round(horizon / ac_period))
    seg = horizon / periods
    A, dpm, dvm = inputs.a_max, inputs.d_p_max, inputs.d_v_max
    corners = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=2)))
    nonzero = np.array(list(itertools.product((-1.0, 1.0), repeat=2)))
    worst = np.full(n, np.inf)

    def signal_margin(sig: np.ndarray) -> np.ndarray:  # sig (periods, 2) corner signs, same for all
        accs = np.broadcast_to(sig * (A + dvm), (n, periods, 2))
        dps = np.broadcast_to(sig * dpm, (n, periods, 2))
        path = _planar_path(x0, accs, dps, seg, samples_per_period)
        return planar_margin(path, wmap, spec).min(axis=1)

    for c in corners:
        worst = np.minimum(worst, signal_margin(np.repeat(c[None], periods, axis=0)))
    for frac in (0.25, 0.5, 0.75):
        k = max(1, min(periods - 1, round(frac * periods))) if periods > 1 else 1
        for c1 in nonzero:
            for c2 in nonzero:
                if np.array_equal(c1, c2) or (frac != 0.5 and not np.array_equal(c1, -c2)):
                    continue
                sig = np.concatenate(
                    [np.repeat(c1[None], k, 0), np.repeat(c2[None], periods - k, 0)]
                )[:periods]
                worst = np.minimum(worst, signal_margin(sig))
    # greedy adversary (state feedback, closed-form lookahead)
    x = x0.copy()
    greedy = planar_margin(x, wmap, spec)
    for k in range(periods):
        remaining = horizon - k * seg
        best_val = np.full(n, np.inf)
        best = np.zeros((n, 2))
        for c in corners:
            a = c * (A + dvm)
            ends = np.stack(
                [
                    _planar_path(
                        x,
                        np.broadcast_to(a, (n, 1, 2)),
                        np.broadcast_to(c * dpm, (n, 1, 2)),
                        remaining,
                        samples_per_period,
                    )[:, -1]
                ],
                axis=1,
            )
            val = planar_margin(ends, wmap, spec)[:, 0]
            better = val < best_val
            best_val = np.where(better, val, best_val)
            best = np.where(better[:, None], c, best)
        path = _planar_path(
            x, (best * (A + dvm))[:, None], (best * dpm)[:, None], seg, samples_per_period
        )
        greedy = np.minimum(greedy, planar_margin(path, wmap, spec).min(axis=1))
        x = path[:, -1]
    worst = np.minimum(worst, greedy)
    return {"min_margin": worst, "signals": len(corners) + 12 + 8 + 1}


def vertical_worst_case_rollouts(
    x0: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    a_range: tuple[float, float],
    d_p_max: float,
    d_v_max: float,
    *,
    horizon: float,
    ac_period: float,
    samples: int = 40,
) -> dict:
    """Min vertical phi_safe margin along constant and one-switch bang-bang thrust signals."""
    x0 = np.asarray(x0, float)
    lo, hi = a_range
    ts = np.linspace(0.0, horizon, samples + 1)
    worst = np.full(x0.shape[0], np.inf)
    options = [(lo - d_v_max, -d_p_max), (hi + d_v_max, d_p_max), (0.0, 0.0)]
    for (a1, dp1), (a2, dp2) in itertools.product(options, repeat=2):
        for frac in (0.0, 0.5, 1.0):
            ts_sw = frac * horizon
            z, v = x0[:, :1], x0[:, 1:]
            t1 = np.minimum(ts, ts_sw)[None]
            t2 = np.maximum(ts - ts_sw, 0.0)[None]
            z1 = z + (v + dp1) * t1 + 0.5 * a1 * t1**2
            v1 = v + a1 * t1
            zz = z1 + (v1 + dp2) * t2 + 0.5 * a2 * t2**2
            vv = v1 + a2 * t2
            worst = np.minimum(
                worst, vertical_margin(np.stack([zz, vv], -1), wmap, spec).min(axis=1)
            )
    return {"min_margin": worst}


def _planar_box_in_phi_safe(
    plo: np.ndarray,
    phi: np.ndarray,
    vlo: np.ndarray,
    vhi: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
) -> np.ndarray:
    """Sound test that every (p, v) in the box [plo, phi] x [vlo, vhi] is in phi_safe (planar).

    Every braking segment [p, p + s(v)] lies in P + conv({0} u S) with S the box hull of the stop
    offsets s(v) over the velocity box (s_i is monotone in v_i and in |v_j| for fixed sign of
    v_i, so the hull is attained at the corners of (v_i, |v_j|)). It misses an obstacle inflated by
    the TEB iff no t in [0, 1] has t S meeting [o_lo - p_hi - TEB, o_hi - p_lo + TEB].
    """
    a = spec.a_brake_xy
    teb = spec.teb_xy
    absmin = np.where((vlo <= 0) & (vhi >= 0), 0.0, np.minimum(np.abs(vlo), np.abs(vhi)))
    absmax = np.maximum(np.abs(vlo), np.abs(vhi))
    s_lo = np.empty_like(vlo)
    s_hi = np.empty_like(vlo)
    for i in range(2):
        j = 1 - i
        cands = []
        for vi in (vlo[:, i], vhi[:, i]):
            for vj in (absmin[:, j], absmax[:, j]):
                cands.append(vi * np.maximum(np.abs(vi), vj) / (2 * a))
        c = np.stack(cands, -1)
        s_lo[:, i], s_hi[:, i] = c.min(-1), c.max(-1)
    ok = np.max(absmax, axis=-1) <= spec.v_max_xy
    mlo, mhi = np.asarray(wmap.lo[:2]) + teb, np.asarray(wmap.hi[:2]) - teb
    ok &= np.all(plo + np.minimum(s_lo, 0.0) >= mlo, axis=-1)
    ok &= np.all(phi + np.maximum(s_hi, 0.0) <= mhi, axis=-1)
    for box in wmap.boxes_xy:
        olo = box[0] - phi - teb
        ohi = box[1] - plo + teb
        # conditions per axis: t s_lo_i <= ohi_i and t s_hi_i >= olo_i, t in [0, 1]
        tmin = np.zeros(plo.shape[0])
        tmax = np.ones(plo.shape[0])
        for i in range(2):
            for coef, rhs, le in ((s_lo[:, i], ohi[:, i], True), (s_hi[:, i], olo[:, i], False)):
                # le: coef t <= rhs ; else coef t >= rhs
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = rhs / coef
                pos, neg = coef > 0, coef < 0
                if le:
                    tmax = np.where(pos, np.minimum(tmax, r), tmax)
                    tmin = np.where(neg, np.maximum(tmin, r), tmin)
                    tmax = np.where((coef == 0) & (rhs < 0), -1.0, tmax)
                else:
                    tmin = np.where(pos, np.maximum(tmin, r), tmin)
                    tmax = np.where(neg, np.minimum(tmax, r), tmax)
                    tmax = np.where((coef == 0) & (rhs > 0), -1.0, tmax)
        hits = tmin <= tmax
        ok &= ~hits
    return ok


def planar_reach_box(plo, phi, vlo, vhi, t0: float, t1: float, inputs: PlanarInputs):
    """Box hull of the states reachable at times in [t0, t1] from the box, any admissible input."""
    A = inputs.a_max + inputs.d_v_max
    dp = inputs.d_p_max

    def lower(t):
        return plo + vlo * t - 0.5 * A * t**2 - dp * t

    def upper(t):
        return phi + vhi * t + 0.5 * A * t**2 + dp * t

    # lower(t) is concave in t: its min over [t0, t1] is at an endpoint; upper(t) convex: max at one.
    rp_lo = np.minimum(lower(t0), lower(t1))
    rp_hi = np.maximum(upper(t0), upper(t1))
    return rp_lo, rp_hi, vlo - A * t1, vhi + A * t1


def planar_cell_bound(
    cells_lo: np.ndarray,
    cells_hi: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    inputs: PlanarInputs,
    *,
    horizon: float,
    windows: int = 20,
) -> np.ndarray:
    """True where every state of the cell provably stays in phi_safe for [0, horizon] (any input)."""
    ok = np.ones(cells_lo.shape[0], bool)
    edges = np.linspace(0.0, horizon, windows + 1)
    plo, phi, vlo, vhi = cells_lo[:, :2], cells_hi[:, :2], cells_lo[:, 2:], cells_hi[:, 2:]
    for t0, t1 in itertools.pairwise(edges):
        rp_lo, rp_hi, rv_lo, rv_hi = planar_reach_box(plo, phi, vlo, vhi, t0, t1, inputs)
        ok &= _planar_box_in_phi_safe(rp_lo, rp_hi, rv_lo, rv_hi, wmap, spec)
    return ok


def _quad_extreme(z, v, a, t0, t1, pick):
    """min (pick=np.minimum) or max of z + v t + a t^2/2 over t in [t0, t1] (endpoints and vertex)."""
    vals = [z + v * t0 + 0.5 * a * t0**2, z + v * t1 + 0.5 * a * t1**2]
    if a != 0:
        tv = np.clip(-v / a, t0, t1)
        vals.append(z + v * tv + 0.5 * a * tv**2)
    return pick.reduce(vals)


def vertical_cell_bound(
    cells_lo: np.ndarray,
    cells_hi: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    a_range: tuple[float, float],
    d_p_max: float,
    d_v_max: float,
    *,
    horizon: float,
    windows: int = 20,
) -> np.ndarray:
    """Vertical analogue of `planar_cell_bound` (stop point z + v|v|/(2a) is monotone in z and v)."""
    lo_a, hi_a = a_range[0] - d_v_max, a_range[1] + d_v_max
    ok = np.ones(cells_lo.shape[0], bool)
    edges = np.linspace(0.0, horizon, windows + 1)
    z0, z1, v0, v1 = cells_lo[:, 0], cells_hi[:, 0], cells_lo[:, 1], cells_hi[:, 1]
    ground, ceiling = wmap.lo[2] + spec.teb_z, wmap.hi[2] - spec.teb_z
    for t0, t1 in itertools.pairwise(edges):
        zl = _quad_extreme(z0, v0 - d_p_max, lo_a, t0, t1, np.minimum)
        zh = _quad_extreme(z1, v1 + d_p_max, hi_a, t0, t1, np.maximum)
        vl = np.minimum(v0 + lo_a * t0, v0 + lo_a * t1)
        vh = np.maximum(v1 + hi_a * t0, v1 + hi_a * t1)
        # the stop point z + v|v|/(2a) is increasing in z and v
        sl = zl + vl * np.abs(vl) / (2 * spec.a_brake_z)
        sh = zh + vh * np.abs(vh) / (2 * spec.a_brake_z)
        ok &= (np.minimum(zl, sl) >= ground) & (np.maximum(zh, sh) <= ceiling)
        ok &= np.maximum(np.abs(vl), np.abs(vh)) <= spec.v_max_z
    return ok


__all__ = [
    "PlanarInputs",
    "TrackerParams",
    "TrackerZParams",
    "planar_cell_bound",
    "planar_worst_case_rollouts",
    "stop_offset_planar",
    "tracker_rollouts_x",
    "tracker_rollouts_z",
    "vertical_cell_bound",
    "vertical_worst_case_rollouts",
]


# ---------------------------------------------------------------------------------------------
# adversaries for the audit (`synth.audit`): value-gradient feedback and switch-time search


def planar_gradient_adversary(
    x0: np.ndarray,
    grid: Grid,
    values: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    inputs: PlanarInputs,
    *,
    horizon: float,
    ac_period: float,
    samples_per_period: int = 2,
) -> np.ndarray:
    """Min phi_safe margin under the value-gradient adversary: at each command hold the AC input
    a_i = -a_max sign(dV/dv_i) (held for `ac_period`), the disturbance d_v aligned with it and
    d_p_i = -d_p sign(dV/dp_i) (the inputs that decrease the table's V fastest)."""
    grad = Interpolator(grid, grid.gradient(values))  # built once: the loops below only read it
    x = np.asarray(x0, float).copy()
    periods = max(1, round(horizon / ac_period))
    seg = horizon / periods
    worst = planar_margin(x, wmap, spec)
    for _ in range(periods):
        gk = grad(np.clip(x, grid.lo, grid.hi))
        sa = np.where(gk[:, 2:] > 0, -1.0, 1.0)
        sp = np.where(gk[:, :2] > 0, -1.0, 1.0)
        path = _planar_path(
            x,
            (sa * (inputs.a_max + inputs.d_v_max))[:, None],
            (sp * inputs.d_p_max)[:, None],
            seg,
            samples_per_period,
        )
        worst = np.minimum(worst, planar_margin(path, wmap, spec).min(axis=1))
        x = path[:, -1]
    return worst


def planar_signals_margin(
    x0: np.ndarray,
    sigs: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    inputs: PlanarInputs,
    seg: float,
    chunk: int = 1 << 19,
) -> np.ndarray:
    """Min phi_safe margin at the hold boundaries along bang-bang signals, all at once.

    x0 (N, 4); sigs (S, P, 2) corner signs per command hold of length `seg` (acceleration
    sig * (a_max + d_v), position disturbance sig * d_p). Exact integration; the margin is read at
    the P + 1 hold boundaries (between them the state moves at most |v| seg). Returns (N, S)."""
    x0 = np.asarray(x0, float)
    A, dpm = inputs.a_max + inputs.d_v_max, inputs.d_p_max
    a = sigs * A  # (S, P, 2)
    dv = np.concatenate(
        [np.zeros((sigs.shape[0], 1, 2)), np.cumsum(a * seg, axis=1)], axis=1
    )  # (S, P+1, 2)
    # position increment over hold j: (v_j + dp_j) seg + a_j seg^2 / 2, with v_j = v0 + dv_j
    inc = (dv[:, :-1] + sigs * dpm) * seg + 0.5 * a * seg**2
    dpos = np.concatenate([np.zeros((sigs.shape[0], 1, 2)), np.cumsum(inc, axis=1)], axis=1)
    tk = np.arange(sigs.shape[1] + 1) * seg  # (P+1,)
    out = np.empty((x0.shape[0], sigs.shape[0]))
    per = max(1, chunk // (sigs.shape[0] * tk.size))
    for i in range(0, x0.shape[0], per):
        x = x0[i : i + per]
        pos = x[:, None, None, :2] + x[:, None, None, 2:] * tk[None, None, :, None] + dpos[None]
        vel = x[:, None, None, 2:] + dv[None]
        out[i : i + per] = planar_margin(np.concatenate([pos, vel], -1), wmap, spec).min(axis=-1)
    return out


#: the acceleration box's corners (sign per axis, 0 = no acceleration on that axis)
CORNERS = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=2)))


def planar_constant_signals(periods: int) -> np.ndarray:
    """The 9 constant corners and the 8 reversals (c, then -c, at half the horizon)."""
    sigs = [np.repeat(c[None], periods, 0) for c in CORNERS]
    k = max(1, periods // 2)
    for c in CORNERS:
        if c.any():
            sigs.append(
                np.concatenate([np.repeat(c[None], k, 0), np.repeat(-c[None], periods - k, 0)])
            )
    return np.stack(sigs)


def planar_switch_signals(
    periods: int, *, stride: int = 1, two_switches: bool = False
) -> np.ndarray:
    """One switch between any two distinct corners at every `stride`-th hold boundary (two switches
    with `two_switches`, on a stride of 3 holds): bang-bang with the switch times searched."""
    sigs = []
    for c1, c2 in itertools.permutations(range(len(CORNERS)), 2):
        for k in range(1, periods, stride):
            sigs.append(
                np.concatenate(
                    [
                        np.repeat(CORNERS[c1][None], k, 0),
                        np.repeat(CORNERS[c2][None], periods - k, 0),
                    ]
                )
            )
    if two_switches:
        for c1, c2, c3 in itertools.product(range(len(CORNERS)), repeat=3):
            if c1 == c2 or c2 == c3:
                continue
            for k1 in range(1, periods - 1, 3):
                for k2 in range(k1 + 1, periods, 3):
                    sigs.append(
                        np.concatenate(
                            [
                                np.repeat(CORNERS[c1][None], k1, 0),
                                np.repeat(CORNERS[c2][None], k2 - k1, 0),
                                np.repeat(CORNERS[c3][None], periods - k2, 0),
                            ]
                        )
                    )
    return np.stack(sigs)


def vertical_exact_slack(
    x0: np.ndarray,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    a_range: tuple[float, float],
    d_p_max: float,
    d_v_max: float,
    *,
    horizon: float,
    samples: int = 50,
) -> np.ndarray:
    """The exact min over admissible inputs of the vertical phi_safe margin over [0, horizon].

    Every term of `vertical_margin` is monotone in (z, v_z) along the flow: z - ground and the stop
    point z + v|v|/(2a) - ground are increasing in z and in v, so full downward thrust with the
    disturbance aligned (z' = v - d_p, v' = a_lo - d_v) minimises both at every t at once (the
    comparison principle for x' = v + d_p, v' = a); ceiling terms are minimised by the mirror
    signal, and v_max - |v| by one of the two. Hence the min over all measurable inputs is the min
    over these two constant signals, held over any command period. In time, along a constant
    signal each term is minimised at an endpoint or a critical time, all evaluated: the vertex of
    z(t) (v = -d_p), v = 0 (the kink of v|v|), and the zeros of the stop point's rate
    v + d_p + a |v| / a_brake on either side of v = 0 (plus `samples` uniform times).
    """
    x0 = np.asarray(x0, float)
    lo, hi = a_range
    ab = spec.a_brake_z
    ts = np.linspace(0.0, horizon, samples + 1)
    worst = np.full(x0.shape[0], np.inf)
    z, v0 = x0[:, :1], x0[:, 1:]
    for a, dp in ((lo - d_v_max, -d_p_max), (hi + d_v_max, d_p_max)):
        crit = [-dp]  # velocities at which some term turns: z vertex, v = 0, stop-point rate zeros
        crit.append(0.0)
        for side, coef in ((1.0, 1.0 + a / ab), (-1.0, 1.0 - a / ab)):
            if coef != 0 and side * (-dp / coef) >= 0:
                crit.append(-dp / coef)
        with np.errstate(divide="ignore", invalid="ignore"):
            tc = [
                np.clip((c - v0) / a, 0.0, horizon) if a != 0 else np.zeros_like(v0) for c in crit
            ]
        tt = np.concatenate([np.broadcast_to(ts, (x0.shape[0], ts.size)), *tc], axis=1)
        zz = z + (v0 + dp) * tt + 0.5 * a * tt**2
        vv = v0 + a * tt
        worst = np.minimum(worst, vertical_margin(np.stack([zz, vv], -1), wmap, spec).min(axis=1))
    return worst


# ---------------------------------------------------------------------------------------------
# the shipped tracker (nearest-node control tables) against searched disturbances


def nearest_lookup(grid: Grid, table: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The node value nearest to each state (states clipped to the grid), as the SC's lookup."""
    idx = np.rint(
        (np.clip(x, grid.lo, grid.hi) - np.asarray(grid.lo)) / np.asarray(grid.spacing)
    ).astype(int)
    idx = np.clip(idx, 0, np.asarray(grid.shape) - 1)
    return table[tuple(idx.T)]


def push_schedules(horizon: float, dt: float) -> tuple[np.ndarray, list[str]]:
    """Open-loop disturbance directions sigma(t) in {-1, +1} per step: constant, one switch at
    t1 in {0.1 .. 3} s, and square waves of half-period 0.05 .. 2 s, each in both phases."""
    t = np.arange(math.ceil(horizon / dt)) * dt
    rows, names = [], []
    for s in (1.0, -1.0):
        rows.append(np.full(t.size, s))
        names.append(f"constant {s:+g}")
        for t1 in (0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0):
            rows.append(np.where(t < t1, s, -s))
            names.append(f"{s:+g} then switch at {t1:g} s")
        for tau in (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 0.8, 1.2, 2.0):
            rows.append(s * np.where(np.floor(t / tau) % 2 == 0, 1.0, -1.0))
            names.append(f"{s:+g} square wave half-period {tau:g} s")
    return np.stack(rows), names


def tracked_error_z(
    grid_c: Grid,
    control: np.ndarray,
    grid_v: Grid,
    values: np.ndarray,
    x0: np.ndarray,
    p: TrackerZParams,
    *,
    horizon: float,
    sc_period: float,
    dt: float = 1e-3,
) -> dict:
    """Max |z_r| with the shipped nearest-node thrust table (held `sc_period`) against every
    disturbance of `push_schedules`, the feedback pushes sigma = sign(z_r), sign(v_r), and the
    value-gradient disturbance (a_ref, d_z, d_v maximising dV/dt). Exact per step (double
    integrator with constant inputs over dt). Returns the worst error, per-strategy maxima, names."""
    sched, names = push_schedules(horizon, dt)
    names = names + ["feedback sign(z_r)", "feedback sign(v_r)", "value gradient"]
    S = len(names)
    x = np.repeat(np.asarray(x0, float), S, axis=0)  # (N*S, 2)
    n = x.shape[0]
    strat = np.tile(np.arange(S), np.asarray(x0).shape[0])
    grad = Interpolator(grid_v, grid_v.gradient(values))  # built once, read every step
    hold = max(1, round(sc_period / dt))
    u = np.zeros(n)
    err = np.abs(x[:, 0]).copy()
    ctl = np.asarray(control, float).reshape(grid_c.shape)
    for k in range(sched.shape[1]):
        if k % hold == 0:
            u = nearest_lookup(grid_c, ctl, x)
        sig = np.empty(n)
        sz = np.empty(n)
        open_loop = strat < sched.shape[0]
        sig[open_loop] = sched[strat[open_loop], k]
        sz[open_loop] = sig[open_loop]
        fb = strat == S - 3
        sig[fb] = np.where(x[fb, 0] >= 0, 1.0, -1.0)
        sz[fb] = sig[fb]
        fb = strat == S - 2
        sig[fb] = np.where(x[fb, 1] >= 0, 1.0, -1.0)
        sz[fb] = sig[fb]
        gr = strat == S - 1
        if gr.any():
            gk = grad(np.clip(x[gr], grid_v.lo, grid_v.hi))
            sig[gr] = np.where(gk[:, 1] > 0, 1.0, -1.0)
            sz[gr] = np.where(gk[:, 0] > 0, 1.0, -1.0)
        acc = p.kT * u - p.g + sig * (p.a_ref_max + p.d_v_max)
        vz = x[:, 1] + sz * p.d_z_max
        x = np.stack([x[:, 0] + vz * dt + 0.5 * acc * dt**2, x[:, 1] + acc * dt], axis=-1)
        err = np.maximum(err, np.abs(x[:, 0]))
    per = err.reshape(-1, S).max(axis=0)
    return {
        "max_err": float(err.max()),
        "per_strategy": per,
        "names": names,
        "worst": names[int(np.argmax(per))],
    }


def tracked_error_x(
    grid_c: Grid,
    control: np.ndarray,
    grid_v: Grid,
    values: np.ndarray,
    x0: np.ndarray,
    p: TrackerParams,
    *,
    horizon: float,
    sc_period: float,
    dt: float = 2e-3,
) -> dict:
    """Max |x_r| with the shipped nearest-node tilt table (held `sc_period`) from the states `x0`
    (x_r, v_r, theta, omega) against the disturbances of `tracked_error_z` (reference acceleration
    -sigma a_ref_max, d_v = sigma d_v, d_x = sigma d_x), RK4 with step dt."""
    sched, names = push_schedules(horizon, dt)
    names = names + ["feedback sign(x_r)", "feedback sign(v_r)", "value gradient"]
    S = len(names)
    x0 = np.asarray(x0, float)
    x = np.repeat(x0, S, axis=0)
    n = x.shape[0]
    strat = np.tile(np.arange(S), x0.shape[0])
    grad = Interpolator(grid_v, grid_v.gradient(values))  # built once, read every step
    hold = max(1, round(sc_period / dt))
    ctl = np.asarray(control, float).reshape(grid_c.shape)
    u = np.zeros(n)
    err = np.abs(x[:, 0]).copy()
    open_loop = strat < sched.shape[0]
    for k in range(sched.shape[1]):
        if k % hold == 0:
            u = nearest_lookup(grid_c, ctl, x)
        sig = np.empty(n)
        sx = np.empty(n)
        sig[open_loop] = sched[strat[open_loop], k]
        sx[open_loop] = sig[open_loop]
        for j, col in ((S - 3, 0), (S - 2, 1)):
            fb = strat == j
            sig[fb] = np.where(x[fb, col] >= 0, 1.0, -1.0)
            sx[fb] = sig[fb]
        gr = strat == S - 1
        gk = grad(np.clip(x[gr], grid_v.lo, grid_v.hi))
        sig[gr] = np.where(gk[:, 1] > 0, 1.0, -1.0)
        sx[gr] = np.where(gk[:, 0] > 0, 1.0, -1.0)
        dist = np.stack([-sig * p.a_ref_max, sx * p.d_x_max, sig * p.d_v_max], axis=-1)
        k1 = track_x_rhs(x, u, dist, p)
        k2 = track_x_rhs(x + dt / 2 * k1, u, dist, p)
        k3 = track_x_rhs(x + dt / 2 * k2, u, dist, p)
        k4 = track_x_rhs(x + dt * k3, u, dist, p)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err = np.maximum(err, np.abs(x[:, 0]))
    per = err.reshape(-1, S).max(axis=0)
    return {
        "max_err": float(err.max()),
        "per_strategy": per,
        "names": names,
        "worst": names[int(np.argmax(per))],
    }


def restoring_thrust(grid: Grid, p: TrackerZParams) -> np.ndarray:
    """Per node of the z tracking grid: the time-optimal law toward zero error for the worst
    authority left after the disturbance (u_T_min if the error's stop point z_r + v_r|v_r|/(2a) is
    above zero, else u_T_max; a the braking authority on the side the error moves)."""
    X = grid.states
    a_up = p.kT * p.u_T_max - p.g - p.a_ref_max - p.d_v_max
    a_dn = p.g - p.kT * p.u_T_min - p.a_ref_max - p.d_v_max
    zr, vr = X[..., 0], X[..., 1]
    stop = np.where(vr > 0, zr + vr**2 / (2 * max(a_dn, 1e-9)), zr - vr**2 / (2 * max(a_up, 1e-9)))
    return np.where(stop > 0, p.u_T_min, p.u_T_max)


def _rollout_z(
    grid_c: Grid,
    ctl: np.ndarray,
    x0: np.ndarray,
    sig: np.ndarray,
    sz: np.ndarray,
    p: TrackerZParams,
    *,
    sc_period: float,
    dt: float,
) -> np.ndarray:
    """Max |z_r| per rollout: x0 (B, 2), per-step disturbance directions sig, sz (B, steps)."""
    x = np.array(x0, float)
    hold = max(1, round(sc_period / dt))
    err = np.abs(x[:, 0]).copy()
    u = np.zeros(x.shape[0])
    for k in range(sig.shape[1]):
        if k % hold == 0:
            u = nearest_lookup(grid_c, ctl, x)
        acc = p.kT * u - p.g + sig[:, k] * (p.a_ref_max + p.d_v_max)
        vz = x[:, 1] + sz[:, k] * p.d_z_max
        x = np.stack([x[:, 0] + vz * dt + 0.5 * acc * dt**2, x[:, 1] + acc * dt], axis=-1)
        err = np.maximum(err, np.abs(x[:, 0]))
    return err


def search_disturbance_z(
    grid_c: Grid,
    control: np.ndarray,
    x0: np.ndarray,
    p: TrackerZParams,
    *,
    horizon: float = 2.0,
    sc_period: float,
    dt: float = 1e-3,
    block: float = 0.02,
    population: int = 48,
    generations: int = 25,
    seed: int = 0,
) -> dict:
    """Search the bang-bang disturbance (a_ref, d_v direction and d_z direction switched every
    `block` s, independently) that maximises max |z_r| with the shipped table from `x0` (2,):
    seeded with every `push_schedules` pattern, then a (mu + lambda) search flipping random runs of
    blocks. Returns the largest error reached and its schedule."""
    rng = np.random.default_rng(seed)
    steps = math.ceil(horizon / dt)
    per_block = max(1, round(block / dt))
    nb = math.ceil(steps / per_block)
    ctl = np.asarray(control, float).reshape(grid_c.shape)
    sched, _ = push_schedules(horizon, dt)
    seeds = sched[:, ::per_block][:, :nb]
    pop_s = np.concatenate([seeds, seeds])
    pop_z = np.concatenate([seeds, np.sign(seeds[:, :1]) * np.ones_like(seeds)])  # d_z constant too

    def score(bs, bz):
        sig = np.repeat(bs, per_block, axis=1)[:, :steps]
        sz = np.repeat(bz, per_block, axis=1)[:, :steps]
        return _rollout_z(
            grid_c,
            ctl,
            np.repeat(np.asarray(x0, float)[None], bs.shape[0], 0),
            sig,
            sz,
            p,
            sc_period=sc_period,
            dt=dt,
        )

    fit = score(pop_s, pop_z)
    keep = np.argsort(-fit)[:population]
    pop_s, pop_z, fit = pop_s[keep], pop_z[keep], fit[keep]
    for _ in range(generations):
        kids_s, kids_z = pop_s.copy(), pop_z.copy()
        for i in range(kids_s.shape[0]):
            a = rng.integers(0, nb)
            b = min(nb, a + rng.integers(1, max(2, nb // 4)))
            target = kids_s if rng.random() < 0.7 else kids_z
            target[i, a:b] *= -1
        kf = score(kids_s, kids_z)
        all_s, all_z, all_f = (
            np.concatenate([pop_s, kids_s]),
            np.concatenate([pop_z, kids_z]),
            np.concatenate([fit, kf]),
        )
        keep = np.argsort(-all_f)[:population]
        pop_s, pop_z, fit = all_s[keep], all_z[keep], all_f[keep]
    return {"max_err": float(fit[0]), "sigma": pop_s[0], "sigma_z": pop_z[0], "block_s": block}


def certified_nodes(grid: Grid, cell_ok: np.ndarray) -> np.ndarray:
    """Nodes all of whose grid cells are certified (`cell_ok`, the cell array shape n_i - 1)."""
    out = np.pad(cell_ok, 1, constant_values=True)
    for j in range(cell_ok.ndim):
        n = out.shape[j]
        out = np.logical_and(out.take(range(n - 1), axis=j), out.take(range(1, n), axis=j))
    return out


def certify_cells(
    grid: Grid, bound, *, within: np.ndarray | None = None, chunk: int = 1 << 16
) -> np.ndarray:
    """`bound(lo, hi) -> bool` on every cell of the grid (cell array of shape n_i - 1); with
    `within` (bool, cell shape), only those cells are tried and the others are False (a longer
    horizon's bound within a shorter one's certified cells, so that the certified sets nest)."""
    shape = tuple(n - 1 for n in grid.shape)
    idx = np.indices(shape).reshape(grid.ndim, -1).T
    if within is not None:
        idx = idx[np.asarray(within).reshape(-1)]
    dx = np.asarray(grid.spacing)
    lo = np.asarray(grid.lo) + idx * dx
    ok = np.empty(idx.shape[0], bool)
    for i in range(0, idx.shape[0], chunk):
        ok[i : i + chunk] = bound(lo[i : i + chunk], lo[i : i + chunk] + dx)
    out = np.zeros(shape, bool)
    out[tuple(idx.T)] = ok
    return out


def inflated(bound, rel: float):
    """`bound` on each box grown by `rel` x its width on every side."""

    def grown(lo, hi):
        w = (hi - lo) * rel
        return bound(lo - w, hi + w)

    return grown


#: boxes given to the reach-box bound for cell tables are grown by this share of their width, so a
#: lookup whose float rounding at a face picks the neighbour cell still reads a box that holds it
CELL_INFLATION = 1e-9


def certify_fine(
    grid: Grid,
    bound,
    factors: tuple[int, ...],
    *,
    coarse: np.ndarray | None = None,
    within: np.ndarray | None = None,
    chunk: int = 1 << 16,
) -> np.ndarray:
    """Certified cells of `grid` refined by `factors` (1 or 2 per axis): the cell array of shape
    (n_i - 1) f_i, each cell's box grown by `CELL_INFLATION`.

    `bound(lo, hi) -> bool` must be monotone in the box (a sub-box of a certified box is certified:
    true of `planar_cell_bound` and `vertical_cell_bound`, whose reach boxes and stop-offset hulls
    grow with the box). A fine cell is certified if its grid cell is, else if it passes the bound
    itself; it is tried only where its corner on a grid node (the node it touches for f = 2, the
    lower one for f = 1) is certified as a point, a necessary condition that skips most cells.
    `coarse`: the grid's cells already certified with the same inflated bound (saves that pass);
    `within` (fine cell shape): try only those fine cells (a shorter horizon's certified ones)."""
    f = np.asarray(factors, int)
    if f.shape != (grid.ndim,) or np.any((f < 1) | (f > 2)):
        raise ValueError(f"certify_fine: factors must be 1 or 2 per axis, got {list(factors)}")
    b = inflated(bound, CELL_INFLATION)
    if coarse is None:
        coarse = certify_cells(grid, b, chunk=chunk)
    shape = tuple(int(n) for n in np.asarray(coarse.shape) * f)
    fine = coarse
    for j, fj in enumerate(f):
        fine = np.repeat(fine, fj, axis=j)
    out = fine.reshape(-1).copy()
    if within is not None:
        out &= np.asarray(within).reshape(-1)
    J = np.indices(shape).reshape(grid.ndim, -1).T
    maybe = np.flatnonzero(~out if within is None else ~out & np.asarray(within).reshape(-1))
    corner = J[maybe] // f + (J[maybe] % f)
    # the point test once per node some candidate touches
    nodes, inverse = np.unique(
        np.ravel_multi_index(tuple(corner.T), grid.shape), return_inverse=True
    )
    X = np.stack(np.unravel_index(nodes, grid.shape), -1) * np.asarray(grid.spacing) + grid.lo
    point = np.zeros(nodes.size, bool)
    for i in range(0, nodes.size, chunk):
        point[i : i + chunk] = bound(X[i : i + chunk], X[i : i + chunk])
    todo = maybe[point[inverse.reshape(-1)]]
    dx = np.asarray(grid.spacing) / f
    for i in range(0, todo.size, chunk):
        k = todo[i : i + chunk]
        lo = np.asarray(grid.lo) + J[k] * dx
        out[k] = b(lo, lo + dx)
    return out.reshape(shape)


def refine_multilinear(values: np.ndarray, factors: tuple[int, ...]) -> np.ndarray:
    """A node table's multilinear interpolant at the nodes of the grid refined by `factors`
    (axis by axis linear interpolation: exact for a multilinear interpolant)."""
    v = np.asarray(values, float)
    for j, fj in enumerate(factors):
        if fj == 1:
            continue
        n = v.shape[j]
        pos = np.arange((n - 1) * fj + 1) / fj
        i0 = np.minimum(np.floor(pos).astype(int), n - 2)
        w = (pos - i0).reshape([-1 if a == j else 1 for a in range(v.ndim)])
        v = v.take(i0, axis=j) * (1 - w) + v.take(i0 + 1, axis=j) * w
    return v


def cell_min(nodes: np.ndarray) -> np.ndarray:
    """Min over each cell's 2^d corners of a node array (cell array of shape n_i - 1)."""
    out = np.asarray(nodes)
    for j in range(out.ndim):
        n = out.shape[j]
        out = np.minimum(out.take(range(n - 1), axis=j), out.take(range(1, n), axis=j))
    return out
