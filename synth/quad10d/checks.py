"""Independent checks of a quad10d artifact (P3 rollouts, cell bounds, TEB, margins) and its summary."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from synth.checks import CheckResult
from synth.quad10d import rollouts as ro
from synth.quad10d.config import (
    ac_acceleration,
    handover_set,
    models,
    smooth_level,
    teb_from_level,
    tracked_attitudes,
)
from synth.quad10d.reach import reach_f_bounds, safe_set_spec
from synth.workspace import SafeSetSpec, WorkspaceMap, map_from_dict, planar_margin, vertical_margin

# ---------------------------------------------------------------------------------------------
# check and summary


def _load(artifact):
    from hjreach.artifact import Artifact, read_artifact

    return artifact if isinstance(artifact, Artifact) else read_artifact(artifact)


_DONE: list[tuple[Any, tuple, list]] = []  # (artifact object, arguments, results) of one artifact


def _once(art, key: tuple, run: Callable[[], list]) -> list:
    """`run()`'s results for this artifact object and `key`, computed once: `hjreach synth` refuses
    a refuted artifact (`refuse_refuted`) and then reports `check`, and both read the same slow
    searches. Keyed by identity, which is sound because an `Artifact` is frozen and its arrays are
    read-only; only the latest artifact's results are kept."""
    for a, k, r in _DONE:
        if a is art and k == key:
            return list(r)
    r = run()
    if _DONE and _DONE[0][0] is not art:
        _DONE.clear()
    _DONE.append((art, key, list(r)))
    return r


def spec_from_artifact(art) -> tuple[WorkspaceMap, SafeSetSpec]:
    wmap = map_from_dict(art.meta["map"], source=str(art.meta.get("map_source", "artifact meta")))
    return wmap, safe_set_spec(art.params, art.scalars["teb_xy"], art.scalars["teb_z"])


def sample_phi_safer(
    art, n: int, rng: np.random.Generator, part: str = "planar", band: float | None = None
):
    """Sample states where the table says PhiSafer (V_kDelta > eps), optionally within `band` of it."""
    from synth.audit import lookup

    t = art.tables[f"v_kdelta_{part}"]
    npg = t.grid
    lo, hi = np.asarray(npg.lo), np.asarray(npg.hi)
    got = []
    total = 0
    for _ in range(200):
        xs = rng.uniform(lo, hi, size=(20000, len(lo)))
        v = lookup(t, xs)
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
    return ro.PlanarInputs(
        a_max=ac_acceleration(p),
        d_p_max=p["d_x_max"],
        d_v_max=p["d_v_max"],
    )


def tracker_params(p: dict) -> ro.TrackerParams:
    return ro.TrackerParams(
        n0=p["n0"],
        d1=p["d1"],
        d0=p["d0"],
        g=p["g"],
        u_max=math.radians(p["u_max_deg"]),
        a_ref_max=p["a_ref_max"],
        d_x_max=p["d_x_max"],
        d_v_max=p["d_v_max"],
    )


def tracker_z_params(p: dict) -> ro.TrackerZParams:
    return ro.TrackerZParams(
        kT=p["kT"],
        g=p["g"],
        u_T_min=p["u_T_min"],
        u_T_max=p["u_T_max"],
        a_ref_max=p["a_ref_max_z"],
        d_z_max=p["d_x_max"],
        d_v_max=p["d_v_max"],
    )


def handover_states(p: dict, n_side: int = 7) -> np.ndarray:
    """(0, 0, theta, omega) at the hand-over set's vertices and on an n_side x n_side lattice of its
    bounding box kept inside it (the attitudes the AC's contract can produce, `handover_set`)."""
    hs = handover_set(p)
    th = np.linspace(-hs.theta_max, hs.theta_max, n_side)
    om = np.linspace(-hs.omega_max, hs.omega_max, n_side)
    TH, OM = np.meshgrid(th, om, indexing="ij")
    Z = np.stack([TH.ravel(), OM.ravel()], axis=-1)
    Z = np.concatenate([Z[hs.contains(Z)], hs.vertices[:: max(1, len(hs.vertices) // 24)]])
    return np.concatenate([np.zeros((len(Z), 2)), Z], axis=-1)


def check(
    artifact,
    *,
    ac_period: float | None = None,
    sc_period: float | None = None,
    samples: int = 600,
    seed: int = 0,
    full: bool = False,
    audit_tables: bool = True,
) -> list[CheckResult]:
    """P3 and the TEB level, checked independently of the tables' own set logic, then the audit
    (`consistency_checks`, `audit`: `full` runs the fuller counterexample search; `audit_tables`
    False skips the table audit and the PhiSafer share, the two slow parts)."""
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
    xs = np.concatenate(
        [
            sample_phi_safer(art, samples // 2, rng),
            sample_phi_safer(art, samples - samples // 2, rng, band=0.3),
        ]
    )
    if xs.shape[0] == 0:
        results.append(
            CheckResult("P3 planar rollouts", False, "no PhiSafer state found to sample")
        )
    else:
        r = ro.planar_worst_case_rollouts(xs, wmap, spec, inputs, horizon=horizon, ac_period=ac)
        worst = float(np.min(r["min_margin"]))
        results.append(
            CheckResult(
                "P3 planar rollouts",
                worst > 0,
                f"{xs.shape[0]} PhiSafer states x {r['signals']} bang-bang signals over 2 Delta = {horizon:g} s (AC period "
                f"{ac:g} s): min closed-form phi_safe margin {worst:.4f} m",
            )
        )
    # P3 planar per-cell bound
    results.append(_cell_check(art, "planar", wmap, spec, horizon))
    # P3 vertical
    zs = sample_phi_safer(art, samples, rng, part="vertical")
    if zs.shape[0]:
        a_lo, a_hi = -p["ac_az_max"], p["ac_az_max"]
        rz = ro.vertical_worst_case_rollouts(
            zs, wmap, spec, (a_lo, a_hi), p["d_x_max"], p["d_v_max"], horizon=horizon, ac_period=ac
        )
        worst = float(np.min(rz["min_margin"]))
        results.append(
            CheckResult(
                "P3 vertical rollouts",
                worst > 0,
                f"{zs.shape[0]} PhiSafer states x 27 thrust signals: min margin {worst:.4f} m",
            )
        )
    else:
        results.append(
            CheckResult("P3 vertical rollouts", False, "no PhiSafer state found to sample")
        )
    results.append(_cell_check(art, "vertical", wmap, spec, horizon))
    results += _margin_checks(art, wmap, spec, period=max(ac, sc))
    # TEB level: tracker rollouts from hand-over states, worst case from the value gradient
    tv = art.tables["tracking_value_xy"]
    x0 = handover_states(p)
    r = ro.tracker_rollouts_x(
        tv.grid, np.asarray(tv.values, float), x0, tracker_params(p), horizon=5.0, sc_period=sc
    )
    worst = float(r["max_err"].max())
    teb = art.scalars["teb_xy"]
    results.append(
        CheckResult(
            "TEB x/y level",
            worst <= teb and not r["left_grid"].any(),
            f"{x0.shape[0]} hand-over states (0,0,theta,omega) on the contract box, 5 s, tracker held "
            f"{sc:g} s, worst-case reference/disturbance from the value gradient: max |x_r| {worst:.4f} m "
            f"<= TEB {teb:.4f} m",
        )
    )
    tz = art.tables["tracking_value_z"]
    rz = ro.tracker_rollouts_z(
        tz.grid,
        np.asarray(tz.values, float),
        np.zeros((1, 2)),
        tracker_z_params(p),
        horizon=5.0,
        sc_period=sc,
    )
    worst_z = float(rz["max_err"].max())
    results.append(
        CheckResult(
            "TEB z level",
            worst_z <= art.scalars["teb_z"] + 1e-9,
            f"from (0, 0): max |z_r| {worst_z:.4f} m <= TEB_z {art.scalars['teb_z']:.4f} m",
        )
    )
    results += teb_checks(art, sc_period=sc, full=full)
    # the audit: closed forms re-derived, counterexample search on every DM table
    results += consistency_checks(art)
    if audit_tables:
        results += [a.result() for a in audit(art, ac_period=ac, full=full, seed=seed)]
        results.append(share_result(art, ac_period=ac))
    return results


def _margin_checks(
    art,
    wmap: WorkspaceMap,
    spec: SafeSetSpec,
    *,
    period: float,
    parts: tuple[str, ...] = ("planar", "vertical"),
) -> list[CheckResult]:
    """The set tables' error bounds, recomputed with `synth.margins` from what the file holds.

    V tables (shipped as V - e with the per-node bound e in `<table>_error_bound`): with V = table + e,
    e must be at least the interpolation + command-hold bound recomputed from V for the controller
    period `period` (the discretization part needs the half-resolution solve and is not recomputed;
    it only adds). phi_safe tables: the closed form l at the nodes, recomputed from the map and the
    TEBs, minus its interpolation bound, must be at least the table. Every set table's scalar margin
    must cover float32 storage.
    """
    from hjreach.errors import ConfigError as _CE
    from synth.margins import float32_term, node_error_bound

    out = []
    for part in parts:
        detail = []
        ok = True
        for name in (f"v_2delta_{part}", f"v_kdelta_{part}"):
            if f"{name}_nodes" in art.tables:  # the DM reads a cell table: `_cell_table_check`
                detail.append(_cell_table_check(art, name, wmap, spec))
                ok &= detail[-1].startswith("ok")
            t = art.tables.get(f"{name}_nodes", art.tables[name])
            eb = art.tables.get(f"{name}_error_bound")
            if eb is None:
                ok = False
                detail.append(f"{name}: no table {name}_error_bound to check its shift against")
                continue
            e = np.asarray(eb.values, float)
            raw = np.asarray(t.values, float) + e
            try:
                need = node_error_bound(
                    t.grid, raw, f_bound=reach_f_bounds(art.params, part), period=period
                ).total
            except _CE as exc:
                ok = False
                detail.append(f"{name}: {exc}")
                continue
            tol = 2.0**-20 * (np.abs(raw).max() + np.abs(e).max())
            away = np.ones(raw.shape, bool)
            cert = art.tables.get(f"{name}_certified")
            if cert is not None:
                mask = np.asarray(cert.values) > 0.5
                H = (
                    2 * art.delta
                    if name.startswith("v_2delta")
                    else int(art.params["k"]) * art.delta
                )
                redo = ro.certified_nodes(
                    t.grid, ro.certify_cells(t.grid, _cell_bound_fn(art, part, wmap, spec, H))
                )
                n_bad = int(np.sum(mask & ~redo))
                ok &= n_bad == 0
                detail.append(
                    f"{name}: {int(mask.sum())} certified nodes, {n_bad} not re-certified"
                )
                # the recomputed bound reads slopes from table + e, which is V only off the certified
                # nodes: compare where no certified node is within 2 nodes (the audit covers the rest)
                from scipy.ndimage import binary_dilation

                away = ~binary_dilation(mask, np.ones((3,) * mask.ndim, bool), iterations=2)
            if "certified_only" in t.attrs:
                # the HJ values are not evidence here: only certified nodes may be positive
                n_pos = int(np.sum((np.asarray(t.values) > 0) & ~mask)) if cert is not None else -1
                ok &= n_pos == 0
                detail.append(
                    f"{name}: certified-only ({t.attrs['certified_only'][:80]}...): "
                    + (
                        f"{n_pos} positive nodes without a certificate"
                        if n_pos >= 0
                        else "no certificate table"
                    )
                )
                away = np.zeros(raw.shape, bool)
            slack = float(np.min((e - need)[away])) if away.any() else 0.0
            ok &= slack >= -tol
            f32 = float32_term(t.values).value
            ok &= t.margin >= f32 * (1 - 1e-6)
            detail.append(
                f"{t.name}: min(e - recomputed) {slack:.3g} m, margin {t.margin:.3g} >= float32 {f32:.3g}"
            )
        if f"phi_safe_{part}_nodes" in art.tables:
            detail.append(_cell_table_check(art, f"phi_safe_{part}", wmap, spec))
            ok &= detail[-1].startswith("ok")
        t = art.tables.get(f"phi_safe_{part}_nodes", art.tables[f"phi_safe_{part}"])
        X = t.grid.states
        l = planar_margin(X, wmap, spec) if part == "planar" else vertical_margin(X, wmap, spec)
        need = l - node_error_bound(t.grid, l).total
        tol = 2.0**-20 * np.abs(l).max()
        slack = float(np.min(need - np.asarray(t.values, float)))
        ok &= slack >= -tol and t.margin >= float32_term(t.values).value * (1 - 1e-6)
        detail.append(f"{t.name}: min(closed form - interpolation bound - table) {slack:.3g} m")
        out.append(
            CheckResult(
                f"margins {part}",
                bool(ok),
                f"recomputed with synth.margins for a controller period {period:g} s: "
                + "; ".join(detail),
            )
        )
    return out


def _cell_table_check(art, name: str, wmap: WorkspaceMap, spec: SafeSetSpec) -> str:
    """A cell table re-derived from what the file holds: every cell it calls safe is either proven
    by the reach-box bound over the set's horizon (its node-grid cell first: the bound is monotone
    in the box) or has value <= the min over the cell of the node table's interpolant minus that
    table's margin. Returns "ok: ..." or "FAILED: ..." for the margins line."""
    from synth.quad10d.artifact import cell_grid

    t, node = art.tables[name], art.tables[f"{name}_nodes"]
    f = tuple(int(x) for x in t.attrs.get("cell_factors", ()))
    if len(f) != node.grid.ndim or cell_grid(node.grid, f) != t.grid:
        return f"FAILED: {name}: its grid is not the cells of {node.name}'s grid split {f}"
    # horizons from the DM's semantics (phi_safe 0, TTF2D 2 Delta, PhiSafer k Delta), not attrs
    H = {"phi": 0.0, "v_2": 2 * art.delta, "v_k": int(art.params["k"]) * art.delta}[name[:3]]
    part = "planar" if name.endswith("planar") else "vertical"
    bound = ro.inflated(_cell_bound_fn(art, part, wmap, spec, H), ro.CELL_INFLATION)
    v = np.asarray(t.values, float)
    hj = ro.cell_min(ro.refine_multilinear(node.values, f)) - node.margin
    pos = v > t.margin
    by_nodes = pos & (v <= hj + 2.0**-20 * max(1.0, float(np.abs(hj).max())))
    todo = np.argwhere(pos & ~by_nodes)
    fa = np.asarray(f)
    parent_ok = ro.certify_cells(node.grid, bound)[tuple((todo // fa).T)]
    rest = todo[~parent_ok]
    dx = np.asarray(node.grid.spacing) / fa
    proven, bad = _proven_boxes(bound, np.asarray(node.grid.lo) + rest * dx, dx)
    # the DM's phi_safer (and the safe side of TTF2D) inside its phi_safe, cell by cell
    ps = art.tables.get(f"phi_safe_{part}")
    outside = 0
    if name.startswith("v_") and ps is not None and ps.grid == t.grid:
        outside = int(np.sum(pos & ~(np.asarray(ps.values, float) > ps.margin)))
    word = "ok" if bad == 0 and outside == 0 else "FAILED"
    return (
        f"{word}: {name}: {int(pos.sum())} of {v.size} cells called safe, {int(by_nodes.sum())} by "
        f"{node.name}'s bound, {int(todo.shape[0] - rest.shape[0])} in proven {node.name} cells, "
        f"{proven} proven alone, {bad} not proven"
        + (f", {outside} outside phi_safe_{part}" if name.startswith("v_") else "")
    )


def _proven_boxes(
    bound, lo: np.ndarray, dx: np.ndarray, chunk: int = 1 << 15
) -> tuple[int, str | int]:
    """(boxes proven, boxes not proven) of the boxes [lo, lo + dx], in chunks; stops after the
    first chunk with a failure, so that a forged table is reported fast ("at least N")."""
    done = 0
    for i in range(0, lo.shape[0], chunk):
        ok = bound(lo[i : i + chunk], lo[i : i + chunk] + dx)
        done += int(ok.sum())
        if not ok.all():
            n_bad = int((~ok).sum())
            return done, (n_bad if i + chunk >= lo.shape[0] else f"at least {n_bad}")
    return done, 0


def _cell_bound_fn(art, part: str, wmap: WorkspaceMap, spec: SafeSetSpec, horizon: float):
    from synth.quad10d.artifact import _cell_bound_fn_cfg

    return _cell_bound_fn_cfg(art.params, part, wmap, spec, horizon)


def _cell_check(
    art, part: str, wmap: WorkspaceMap, spec: SafeSetSpec, horizon: float
) -> CheckResult:
    """Every grid cell containing a PhiSafer point: its worst-case 2 Delta reach box stays in phi_safe.

    A cell contains PhiSafer points iff its largest corner value exceeds eps (the interpolant is
    multilinear). Cells the one-level bound cannot certify are split in 2 per axis once (subcell
    corner values by interpolation, exact for a multilinear interpolant) and re-tested.
    """
    t = art.tables[f"v_kdelta_{part}"]
    npg = t.grid
    v = np.asarray(t.values, float)
    d = v.ndim
    dx = np.asarray(npg.spacing)
    p = art.params
    if t.interpolation == "nearest":  # a cell table: the box around each node it calls safe
        idx = np.argwhere(v > t.margin)
        lo = np.asarray(npg.lo) + idx * dx - dx / 2
        b = ro.inflated(_cell_bound_fn(art, part, wmap, spec, horizon), ro.CELL_INFLATION)
        proven, bad = _proven_boxes(b, lo, dx)
        return CheckResult(
            f"P3 {part} per-cell bound",
            bad == 0,
            f"{idx.shape[0]} cells of the cell table contain PhiSafer points; {proven} certified, "
            f"{bad} not (worst-case reach box over {horizon:g} s in 20 windows vs the closed-form "
            "phi_safe)",
        )
    cmax = v
    for j in range(d):
        cmax = np.maximum(
            cmax.take(range(cmax.shape[j] - 1), axis=j), cmax.take(range(1, cmax.shape[j]), axis=j)
        )
    idx = np.argwhere(cmax > t.margin)
    lo = np.asarray(npg.lo) + idx * dx
    hi = lo + dx

    def bound(clo, chi):
        if part == "planar":
            return ro.planar_cell_bound(clo, chi, wmap, spec, planar_inputs(p), horizon=horizon)
        a_lo, a_hi = -p["ac_az_max"], p["ac_az_max"]
        return ro.vertical_cell_bound(
            clo, chi, wmap, spec, (a_lo, a_hi), p["d_x_max"], p["d_v_max"], horizon=horizon
        )

    ok = bound(lo, hi) if idx.size else np.zeros(0, bool)
    failed = np.flatnonzero(~ok)
    refined_fail = 0
    if failed.size:
        import itertools

        for offs in itertools.product((0.0, 0.5), repeat=d):
            slo = lo[failed] + np.asarray(offs) * dx
            shi = slo + dx / 2
            corners = np.stack(
                [slo + np.asarray(c) * dx / 2 for c in itertools.product((0, 1), repeat=d)], 1
            )
            vals = npg.interpolate(v, corners.reshape(-1, d)).reshape(len(failed), -1)
            need = vals.max(axis=1) > t.margin
            sub_ok = bound(slo, shi)
            refined_fail += int(np.sum(need & ~sub_ok))
    passed = refined_fail == 0
    return CheckResult(
        f"P3 {part} per-cell bound",
        passed,
        f"{idx.shape[0]} cells contain PhiSafer points; {idx.shape[0] - failed.size} certified "
        f"directly, {failed.size} split in 2^{d} subcells, {refined_fail} subcells not certified "
        f"(worst-case reach box over 2 Delta in 20 windows vs the closed-form phi_safe)",
    )


def summary(artifact) -> str:
    """Extra lines for `hjreach info`: the TEB figures (planner padding, hand-over level, TEB used)."""
    art = _load(artifact)
    s, p = art.scalars, art.params
    m = art.meta.get("map", {})
    lines = [
        "  quad10d tracking error bounds:",
        (
            f"    FaSTrack planner padding (kinematic planner |b| <= {p['b_max']:g} m/s): "
            f"x/y {s['planner_padding_xy']:.3f} m, z {s['planner_padding_z']:.3f} m"
        ),
        (
            f"    hand-over level c = max V(0, 0, theta, omega) over the attitudes the AC contract "
            f"|u| <= {p['ac_theta_max_deg']:g} deg can produce (|theta| <= "
            f"{math.degrees(handover_set(p).theta_max):.2f} deg, |omega| <= "
            f"{handover_set(p).omega_max:.2f} rad/s; a_ref_max {p['a_ref_max']:g} m/s^2): "
            f"{s['handover_level_xy']:.4f} m^2 (sqrt c = {s['teb_xy_without_hold']:.3f} m; "
            f"{s['teb_origin_xy']:.3f} m from rest); z: c_z = {s['handover_level_z']:.4f} m^2"
        ),
        (
            f"    TEB used (phi_safe inflation, grid spacing) = sqrt(c + ({p['teb_hold_factor']:g} + 1) x hold "
            f"allowance): x/y {s['teb_xy']:.3f} m (hold {s['hold_allowance_xy']:.4f} m^2), "
            f"z {s['teb_z']:.3f} m (hold {s['hold_allowance_z']:.4f} m^2)"
        ),
        (
            f"    map {m.get('name', '?')}: {len(m.get('obstacles', []))} obstacles; planar dx "
            f"{s['planar_dx']:.3f} m (TEB / {s['teb_xy'] / s['planar_dx']:.2f}); PhiSafer = T > {int(s['k'])} Delta"
        ),
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# the audit: counterexample search on every DM table, closed forms re-derived


#: (table, set, direction the semantics needs): PhiSafer/phi_safe claim safety inside, TTF2D outside
DM_SETS = (
    ("v_2delta_planar", "ttf2d", "le"),
    ("v_kdelta_planar", "phi_safer", "gt"),
    ("phi_safe_planar", "phi_safe", "gt"),
    ("v_2delta_vertical", "ttf2d", "le"),
    ("v_kdelta_vertical", "phi_safer", "gt"),
    ("phi_safe_vertical", "phi_safe", "gt"),
)


def expected_input_set(p: dict) -> dict:
    """The reach problems' input box, re-derived from the parameters (pitch, roll, thrust)."""
    th = math.radians(p["ac_theta_max_deg"])
    return {
        "lo": [-th, -th, (p["g"] - p["ac_az_max"]) / p["kT"]],
        "hi": [th, th, (p["g"] + p["ac_az_max"]) / p["kT"]],
    }


def consistency_checks(art) -> list[CheckResult]:
    """What is a closed form or a table function of the stored data, re-derived: the input set from
    the parameters, the AC acceleration, the TEB levels from the tracking tables, the TEBs from the
    levels, the inflated obstacles from the TEBs, and the sets' directions."""
    from synth.audit import consistency
    from synth.quad10d.tracking import handover_level

    p, s = art.params, art.scalars
    out = []
    want = expected_input_set(p)
    got = art.input_set or {}
    pairs = [
        (
            f"input_set.{k}[{i}]",
            float(np.asarray(got.get(k, [np.nan] * 3), float)[i]),
            float(want[k][i]),
        )
        for k in ("lo", "hi")
        for i in range(3)
    ]
    pairs.append(
        (
            "a_ac_xy = g tan(theta_max of the hand-over set)",
            s["a_ac_xy"],
            ac_acceleration(p),
        )
    )
    out.append(consistency("input set from the parameters", pairs, rtol=1e-9))
    tv, tz = art.tables["tracking_value_xy"], art.tables["tracking_value_z"]
    c_xy, _ = handover_level(tv.grid, np.asarray(tv.values, float), handover_set(p))
    c_z = max(float(tz.grid.interpolate(np.asarray(tz.values, float), np.zeros((1, 2)))[0]), 0.0)
    f = p["teb_hold_factor"]
    # one hold more where the SC's smooth law may run (V <= smooth_level_xy = c), FORMAT.md
    if "smooth_level_xy" in s:
        lxy = smooth_level(c_xy, p["smooth_teb_xy"], s["hold_allowance_xy"], f)
        teb_xy = teb_from_level(lxy, s["hold_allowance_xy"], f)
    else:
        teb_xy = math.sqrt(c_xy + f * s["hold_allowance_xy"])
    if "smooth_level_z" in s:
        lz = smooth_level(c_z, p["smooth_teb_z"], s["hold_allowance_z"], f)
        teb_z_formula = teb_from_level(lz, s["hold_allowance_z"], f)
    else:
        teb_z_formula = math.sqrt(c_z + f * s["hold_allowance_z"])
    # a TEB may exceed its formula: synthesis raises it to TEB_AUDIT_FACTOR x the largest error the
    # tracker audit reached (scalars teb_*_audited)
    pairs = [
        (
            "handover_level_xy (max of the tracking table over the hand-over set)",
            s["handover_level_xy"],
            c_xy,
        ),
        ("handover_level_z (tracking table at 0)", s["handover_level_z"], c_z),
        (
            "teb_xy = max(sqrt(smooth level + (f + 1) hold), factor x audited)",
            s["teb_xy"],
            max(teb_xy, TEB_AUDIT_FACTOR * s.get("teb_xy_audited", 0.0)),
        ),
        (
            "teb_z = max(sqrt(smooth level + (f + 1) hold_z), factor x audited)",
            s["teb_z"],
            max(teb_z_formula, TEB_AUDIT_FACTOR * s.get("teb_z_audited", 0.0)),
        ),
    ]
    if "smooth_level_z" in s:
        pairs.append(
            ("smooth_level_z = max(c_z, smooth_teb_z^2 - (f + 1) hold_z)", s["smooth_level_z"], lz)
        )
    if "smooth_level_xy" in s:
        pairs.append(
            ("smooth_level_xy = max(c, smooth_teb_xy^2 - (f + 1) hold)", s["smooth_level_xy"], lxy)
        )
    out.append(consistency("TEB levels from the tracking tables", pairs, rtol=1e-6))
    wmap = map_from_dict(art.meta["map"])
    pairs = []
    for key, pad in (
        ("phi_safe_inflated_obstacles", s["teb_xy"]),
        ("planner_obstacles", max(s["planner_padding_xy"], s["planner_padding_z"])),
    ):
        stored = art.meta.get(key, [])
        for o_s, o_w in itertools.zip_longest(stored, wmap.inflated(pad), fillvalue=None):
            if o_s is None or o_w is None:
                pairs.append(
                    (f"{key}: obstacle count", float(len(stored)), float(len(wmap.obstacles)))
                )
                break
            for k in ("min", "max"):
                for i in range(3):
                    pairs.append(
                        (f"{key} {o_w['name']}.{k}[{i}]", float(o_s[k][i]), float(o_w[k][i]))
                    )
    out.append(consistency("map inflation from the TEBs", pairs, rtol=1e-9))
    bad = []
    for name, set_name, holds in DM_SETS:
        t = art.tables.get(name)
        if t is None or set_name not in t.sets:
            bad.append(f"{name}: no set {set_name}")
        elif t.sets[set_name].holds != holds:
            bad.append(
                f"{name}.{set_name}: holds {t.sets[set_name].holds!r}, its meaning needs {holds!r}"
            )
    out.append(
        CheckResult(
            "set directions",
            not bad,
            "; ".join(bad)
            if bad
            else f"{len(DM_SETS)} DM sets in the direction their meaning needs",
        )
    )
    return out


def audit(
    artifact,
    *,
    ac_period: float | None = None,
    full: bool = False,
    seed: int = 0,
    tables: tuple[str, ...] | None = None,
) -> list:
    """Counterexample search on every DM table (`synth.audit`), in the direction the file states,
    at the artifact's command hold. Returns `TableAudit`s (planar/vertical TTF2D, PhiSafer, phi_safe).

    Adversaries. Planar: the value gradient's inputs (held per AC period), every constant corner of
    the acceleration box, reversals, a greedy corner adversary, then on the 64 worst states every
    one-switch signal between any two corners at every hold boundary (`full`: two switches too and
    4x the states). Vertical: exact (two constant bang signals, `ro.vertical_exact_slack`).
    phi_safe tables: the closed form at the state (horizon 0). `tables`: audit only these.
    Run once per artifact object and arguments (`_once`).
    """
    art = _load(artifact)
    ac = ac_period if ac_period is not None else art.ac_period
    key = ("audit", ac, full, seed, None if tables is None else tuple(tables))
    return _once(art, key, lambda: _audit(art, ac, full, seed, tables))


def _audit(art, ac: float, full: bool, seed: int, tables: tuple[str, ...] | None) -> list:
    """`audit`'s search, with the artifact loaded and the AC period resolved."""
    from synth.audit import audit_table

    p = art.params
    wmap, spec = spec_from_artifact(art)
    rng = np.random.default_rng(seed)
    inputs = planar_inputs(p)
    a_rng = (-p["ac_az_max"], p["ac_az_max"])
    n_worst = 256 if full else 32
    out = []
    for part in ("planar", "vertical"):
        for name, set_name in (
            (f"v_2delta_{part}", "ttf2d"),
            (f"v_kdelta_{part}", "phi_safer"),
            (f"phi_safe_{part}", "phi_safe"),
        ):
            if tables is not None and name not in tables:
                continue
            t = art.tables[name]
            # horizons from the DM's semantics (2 Delta, k Delta), not from the tables' attributes
            H = {"ttf2d": 2 * art.delta, "phi_safer": int(p["k"]) * art.delta, "phi_safe": 0.0}[
                set_name
            ]
            if set_name == "phi_safe":
                fn = (
                    (lambda X: planar_margin(X, wmap, spec))
                    if part == "planar"
                    else (lambda X: vertical_margin(X, wmap, spec))
                )
                adv = "none needed (the closed form at the state)"
            elif part == "vertical":
                fn = lambda X, H=H: ro.vertical_exact_slack(
                    X, wmap, spec, a_rng, p["d_x_max"], p["d_v_max"], horizon=H
                )
                adv = "exact (constant full thrust up or down, disturbance aligned)"
            else:
                # the gradient adversary steers by the node table a cell table derives from
                steer = art.tables.get(f"{name}_nodes", t)
                fn = lambda X, H=H, t=steer: _planar_slack(
                    X, t, wmap, spec, inputs, H, ac, n_worst, full
                )
                adv = (
                    f"value gradient, 9 constant corners, 8 reversals, then one switch between any "
                    f"two corners at {'every' if full else 'every other'} of the "
                    f"{max(1, round(H / ac)) - 1} hold boundaries on the {n_worst} worst"
                    + (", two switches" if full else "")
                    + f"; AC hold {ac:g} s"
                )
            band = 0.5 if part == "planar" else 0.25
            res = audit_table(
                t,
                set_name,
                fn,
                horizon=H,
                band=band,
                adversaries=adv,
                refine=1 if part == "planar" else 4,
                n_random=4000 if part == "planar" else 2000,
                max_lattice=(4000 if full else 1000) if part == "planar" else 20000,
                max_states=(12000 if full else 3000) if part == "planar" else None,
                rng=rng,
                slopes=art.tables.get(f"{name}_nodes"),
            )
            out.append(res)
    return out


def _planar_slack(X, table, wmap, spec, inputs, horizon, ac, n_worst, full):
    """Stage 1 on every state: value-gradient feedback, constant corners and reversals. Stage 2 on
    the `n_worst` states: one switch between any two corners at every hold boundary (every other
    boundary unless `full`; `full` adds two-switch signals)."""
    periods = max(1, round(horizon / ac))
    seg = horizon / periods
    m = ro.planar_signals_margin(
        X, ro.planar_constant_signals(periods), wmap, spec, inputs, seg
    ).min(axis=1)
    m = np.minimum(
        m,
        ro.planar_gradient_adversary(
            X,
            table.grid,
            np.asarray(table.values, float),
            wmap,
            spec,
            inputs,
            horizon=horizon,
            ac_period=ac,
        ),
    )
    worst = np.argsort(m)[:n_worst]
    sw = ro.planar_switch_signals(periods, stride=1 if full else 2, two_switches=full)
    m[worst] = np.minimum(
        m[worst], ro.planar_signals_margin(X[worst], sw, wmap, spec, inputs, seg).min(axis=1)
    )
    return m


# ---------------------------------------------------------------------------------------------
# TEBs that hold: the shipped tracker tables against searched disturbances

#: horizons of the tracker audit (s): the nearest-node z loop creeps to its worst error over ~20 s
TEB_AUDIT_HORIZON_Z = 30.0
TEB_AUDIT_HORIZON_XY = 20.0
#: the TEB is at least this factor times the largest tracking error the audit reached
TEB_AUDIT_FACTOR = 1.05


def handover_corners(p: dict) -> np.ndarray:
    """The 3 x 3 lattice of the AC contract box (corners, edge midpoints, centre)."""
    return handover_states(p, n_side=3)


def tracker_errors(
    control_xy, value_xy, control_z, value_z, p: dict, *, sc_period: float, full: bool = False
) -> dict:
    """The largest tracking errors the audit's adversaries reach with the shipped nearest-node tables
    (`ro.tracked_error_z`, `ro.tracked_error_x`; `full` adds the (mu + lambda) schedule search on z
    and all 49 hand-over states on x/y). Arguments are `hjreach.artifact.Table`s."""
    rz = ro.tracked_error_z(
        control_z.grid,
        np.asarray(control_z.values)[..., 0],
        value_z.grid,
        np.asarray(value_z.values, float),
        np.zeros((1, 2)),
        tracker_z_params(p),
        horizon=TEB_AUDIT_HORIZON_Z,
        sc_period=sc_period,
    )
    z, z_how = rz["max_err"], rz["worst"]
    if full:
        s = ro.search_disturbance_z(
            control_z.grid,
            np.asarray(control_z.values)[..., 0],
            np.zeros(2),
            tracker_z_params(p),
            horizon=3.0,
            sc_period=sc_period,
        )
        if s["max_err"] > z:
            z, z_how = s["max_err"], "searched schedule (3 s)"
    x0 = handover_states(p) if full else handover_corners(p)
    rx = ro.tracked_error_x(
        control_xy.grid,
        np.asarray(control_xy.values)[..., 0],
        value_xy.grid,
        np.asarray(value_xy.values, float),
        x0,
        tracker_params(p),
        horizon=TEB_AUDIT_HORIZON_XY,
        sc_period=sc_period,
    )
    return {
        "z": z,
        "z_how": z_how,
        "xy": rx["max_err"],
        "xy_how": rx["worst"],
        "xy_states": x0.shape[0],
        "strategies": len(rx["names"]),
    }


def teb_checks(art, *, sc_period: float | None = None, full: bool = False) -> list[CheckResult]:
    """Every stated TEB is at least the largest tracking error the audit reaches with the shipped
    tables, and no control node commands its box centre without a stated reason. Run once per
    artifact object and arguments (`_once`)."""
    art = _load(art)
    sc = sc_period if sc_period is not None else art.sc_period
    return _once(art, ("teb", sc, full), lambda: _teb_checks(art, sc, full))


def _teb_checks(art, sc: float, full: bool) -> list[CheckResult]:
    """`teb_checks`, with the artifact loaded and the SC period resolved."""
    p, s = art.params, art.scalars
    t = art.tables
    e = tracker_errors(
        t["tracking_control_xy"],
        t["tracking_value_xy"],
        t["tracking_control_z"],
        t["tracking_value_z"],
        p,
        sc_period=sc,
        full=full,
    )
    out = []
    for axis, key, H in (
        ("z", "teb_z", TEB_AUDIT_HORIZON_Z),
        ("xy", "teb_xy", TEB_AUDIT_HORIZON_XY),
    ):
        out.append(
            CheckResult(
                f"TEB {axis} holds with the shipped tracker",
                e[axis] <= s[key],
                f"nearest-node table held {sc:g} s, {e['strategies']} disturbance strategies (constant, one switch, "
                f"square waves, feedback, value gradient) over {H:g} s"
                + (f" from {e['xy_states']} hand-over states" if axis == "xy" else " from (0, 0)")
                + f": largest error {e[axis]:.4f} m ({e[axis + '_how']}) <= {key} {s[key]:.4f} m",
                tried=e["strategies"],
                worst_slack=float(s[key] - e[axis]),
            )
        )
    out += hold_cover_checks(art, sc)
    bad = []
    for name in ("tracking_control_xy", "tracking_control_z"):
        tab = t[name]
        cs = tab.attrs.get("control_set", {})
        centre = (
            np.asarray(cs.get("lo", [np.nan]), float) + np.asarray(cs.get("hi", [np.nan]), float)
        ) / 2
        n_c = int(np.sum(np.isclose(np.asarray(tab.values, float), centre)))
        if n_c and not tab.attrs.get("centre_reason"):
            bad.append(
                f"{name}: {n_c} nodes command the box centre {centre.tolist()} with no reason stated"
            )
    out.append(
        CheckResult(
            "tracking tables: no unexplained centre commands",
            not bad,
            "; ".join(bad) if bad else "every centre command has its reason in the table's attrs",
        )
    )
    return out


def hold_cover_checks(art, sc: float) -> list[CheckResult]:
    """Per axis group: the stated TEB is at least sqrt(l + (f + 1) h) with h the least hold
    allowance that covers its own level set (`tracking.least_hold`, re-derived from the tracking
    table at the stated smooth level l and the SC period `sc`, x/y over the attitudes the plant can
    have, `config.tracked_attitudes`, with the slope rule the table records, `tracking.hold_rule`).
    A TEB above it is sound (the tracker is held to the smaller
    set); one below it is not, whatever the stored hold says."""
    from hjreach.errors import HjreachError
    from synth.quad10d.tracking import attitude_nodes, hold_rule, least_hold

    p, s, t = art.params, art.scalars, art.tables
    f = p["teb_hold_factor"]
    ref_x, ref_z = models(p)[:2]
    out = []
    for axis, model, table, level_key, c_key in (
        ("xy", ref_x, "tracking_value_xy", "smooth_level_xy", "handover_level_xy"),
        ("z", ref_z, "tracking_value_z", "smooth_level_z", "handover_level_z"),
    ):
        tab = t[table]
        level = float(s.get(level_key, s[c_key]))
        try:
            within = attitude_nodes(tab.grid, tracked_attitudes(p)) if axis == "xy" else None
            _, h = least_hold(
                model,
                tab.grid,
                np.asarray(tab.values, float),
                lambda _h, lv=level: lv,
                f,
                sc,
                within,
                hold_rule(tab),
            )
        except HjreachError as exc:  # the level set reaches the table's top, or the grid is short
            out.append(
                CheckResult(f"TEB {axis} covers its hold allowance's level set", False, str(exc))
            )
            continue
        need = teb_from_level(level, h, f)
        stated = float(s[f"teb_{axis}"])
        out.append(
            CheckResult(
                f"TEB {axis} covers its hold allowance's level set",
                need <= stated * (1 + 1e-6),
                f"least hold allowance over its own level set {h:.4f} m^2 at the smooth level "
                f"{level:.4f} m^2 and a {sc:g} s hold: sqrt(l + ({f:g} + 1) h) = {need:.4f} m "
                f"<= teb_{axis} {stated:.4f} m (stored hold {s[f'hold_allowance_{axis}']:.4f} m^2)",
                worst_slack=stated - need,
            )
        )
    return out


# ---------------------------------------------------------------------------------------------
# how much of the exactly-safe set PhiSafer grants


def phi_safer_share(art, *, n: int = 4000, seed: int = 0, ac_period: float | None = None) -> dict:
    """The share of the truly safe states (no admissible input leaves phi_safe within k Delta) that
    the PhiSafer tables grant, per part.

    Vertical: exact (`ro.vertical_exact_slack` on a 201 x 201 lattice). Planar, on `n` uniform
    states: `lower` = granted / not refuted (the rollouts of `_planar_slack`'s first stage find no
    exit: a superset of the safe set, so this under-states the share) and `certified` = the share
    of the states the point reach bound (`ro.planar_cell_bound`, sound) proves safe that the table
    grants.
    """
    from synth.audit import called_safe

    p = art.params
    ac = ac_period if ac_period is not None else art.ac_period
    wmap, spec = spec_from_artifact(art)
    H = int(p["k"]) * art.delta
    out = {}
    tz = art.tables["v_kdelta_vertical"]
    g = tz.grid
    Z, V = np.meshgrid(
        np.linspace(g.lo[0], g.hi[0], 201), np.linspace(g.lo[1], g.hi[1], 201), indexing="ij"
    )
    X = np.stack([Z.ravel(), V.ravel()], -1)
    safe = (
        ro.vertical_exact_slack(
            X, wmap, spec, (-p["ac_az_max"], p["ac_az_max"]), p["d_x_max"], p["d_v_max"], horizon=H
        )
        > 0
    )
    granted = called_safe(tz, "phi_safer", X)
    out["vertical"] = {
        "share": float(np.sum(granted & safe) / max(1, safe.sum())),
        "safe": int(safe.sum()),
        "granted": int(granted.sum()),
        "false_safe": int(np.sum(granted & ~safe)),
        "states": X.shape[0],
    }
    tp = art.tables["v_kdelta_planar"]
    g = tp.grid
    rng = np.random.default_rng(seed)
    X = rng.uniform(g.lo, g.hi, (n, 4))
    granted = called_safe(tp, "phi_safer", X)
    periods = max(1, round(H / ac))
    m = ro.planar_signals_margin(
        X, ro.planar_constant_signals(periods), wmap, spec, planar_inputs(p), H / periods
    ).min(axis=1)
    m = np.minimum(
        m,
        ro.planar_gradient_adversary(
            X,
            g,
            np.asarray(tp.values, float),
            wmap,
            spec,
            planar_inputs(p),
            horizon=H,
            ac_period=ac,
        ),
    )
    open_ = m > 0
    cert = ro.planar_cell_bound(X, X, wmap, spec, planar_inputs(p), horizon=H)
    out["planar"] = {
        "lower": float(np.sum(granted & open_) / max(1, open_.sum())),
        "certified": float(np.sum(granted & cert) / max(1, cert.sum())),
        "not_refuted": int(open_.sum()),
        "certified_states": int(cert.sum()),
        "granted": int(granted.sum()),
        "refuted_granted": int(np.sum(granted & ~open_)),
        "states": n,
    }
    return out


def share_result(art, **kw) -> CheckResult:
    s = phi_safer_share(art, **kw)
    v, pl = s["vertical"], s["planar"]
    ok = (
        v["false_safe"] == 0
        and pl["refuted_granted"] == 0
        and v["granted"] > 0
        and pl["granted"] > 0
    )
    return CheckResult(
        "PhiSafer share of the safe set",
        ok,
        f"vertical (exact, {v['states']} lattice states): grants {v['share']:.1%} of the {v['safe']} safe states, "
        f"{v['false_safe']} false-safe; planar ({pl['states']} uniform states): {pl['granted']} granted, "
        f"{pl['lower']:.1%} of the {pl['not_refuted']} that no adversary drives out (a lower bound) and "
        f"{pl['certified']:.1%} of the {pl['certified_states']} the point reach bound certifies, "
        f"{pl['refuted_granted']} granted states refuted",
    )
