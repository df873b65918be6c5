"""The quadrotor pipeline end to end at coarse resolution, with optimal (value-gradient) adversaries."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hjreach.errors import ConfigError
from synth import quad10d as q
from synth.quad10d import checks as qcheck
from synth.quad10d import rollouts as ro
from synth.quad10d import tracking as qtrack
from synth.workspace import braking_state_planar, planar_margin

pytestmark = pytest.mark.slow  # pipeline-sized: kept out of the fast subset (-m "not slow")


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The coarse artifact as the pipeline makes it, and where it was written."""
    from hjreach.artifact import write_artifact
    from hjreach.solver import enable_compilation_cache

    enable_compilation_cache()
    out = tmp_path_factory.mktemp("quad") / "quad_coarse.h5"
    art = q.make_artifact(delta=0.1, resolution="coarse", progress=False, command="pytest")
    return art, write_artifact(out, art)


@pytest.fixture(scope="module")
def artifact_path(made):
    return made[1]


@pytest.fixture(scope="module")
def art(artifact_path):
    from hjreach.artifact import read_artifact

    return read_artifact(artifact_path)


def test_artifact_reads_back_identically(made, art):
    written, _ = made
    assert art.same_content(written)
    for name, t in written.tables.items():
        assert np.array_equal(art.tables[name].values, t.values), name
        assert art.tables[name].checksum == t.checksum


def test_artifact_contents(art, artifact_path):
    from hjreach.rta.lookup import load_artifact

    assert art.model == "quad10d" and art.delta == 0.1 and art.params["k"] == 3
    for part in ("planar", "vertical"):
        assert set(art.tables[f"v_2delta_{part}"].sets) == {"ttf2d"}
        assert set(art.tables[f"v_kdelta_{part}"].sets) == {"phi_safer"}
        assert set(art.tables[f"phi_safe_{part}"].sets) == {"phi_safe"}
    assert art.tables["tracking_control_xy"].channels == ("u",)
    s = art.scalars
    assert s["teb_xy"] >= s["teb_xy_without_hold"] > s["teb_origin_xy"] > 0
    # the design rule at this preset: planar spacing <= TEB / 1.5
    assert s["planar_dx"] <= s["teb_xy"] / 1.5 + 1e-12
    lo = load_artifact(artifact_path)
    rng = np.random.default_rng(0)
    X = np.concatenate(
        [
            rng.uniform([0, 0, 0], [20, 20, 6], (20000, 3)),
            rng.uniform(-1, 1, (20000, 3)),
            np.zeros((20000, 4)),  # level attitude: inside PhiSafer's attitude gate
        ],
        1,
    )
    safer, ttf, safe = lo.phi_safer(X), lo.ttf2d(X), lo.phi_safe(X)
    assert safer.sum() >= 5  # PhiSafer is not empty at this resolution (17 of 20000 measured)
    assert not np.any(safer & ttf)  # k = 3 > 2: PhiSafer lies outside TTF2D
    assert not np.any(safer & ~safe)  # PhiSafer inside (the table's) phi_safe
    # zero false-safe points against the closed form
    wmap, spec = qcheck.spec_from_artifact(art)
    exact = (planar_margin(X[:, [0, 1, 3, 4]], wmap, spec) > 0) & (
        qcheck.vertical_margin(X[:, [2, 5]], wmap, spec) > 0
    )
    assert not np.any(safe & ~exact)


def test_check_passes(art):
    results = q.check(art, samples=200)
    assert all(r.passed for r in results), "\n".join(r.line() for r in results)
    names = {r.name for r in results}
    assert {
        "P3 planar rollouts",
        "P3 planar per-cell bound",
        "TEB x/y level",
        "TEB z level",
        "TEB z holds with the shipped tracker",
        "TEB xy covers its hold allowance's level set",
        "TEB z covers its hold allowance's level set",
        "input set from the parameters",
        "set directions",
        "PhiSafer share of the safe set",
    } <= names
    audits = [r for r in results if r.name.startswith("audit ")]
    assert len(audits) == 6 and all(r.tried > 100 and r.worst_slack >= 0 for r in audits)


def test_check_fails_when_the_teb_is_understated(art):
    from hjreach.artifact import Artifact

    scalars = dict(art.scalars)
    scalars["teb_xy"] = 0.5 * scalars["teb_xy_without_hold"]
    bad = Artifact(
        art.model,
        art.delta,
        art.params,
        art.command,
        art.input_set,
        art.ac_period,
        art.sc_period,
        art.tables,
        scalars,
        art.meta,
        art.state_axes,
    )
    res = {r.name: r for r in q.check(bad, samples=50, audit_tables=False)}
    assert not res["TEB x/y level"].passed
    assert not res["TEB xy holds with the shipped tracker"].passed
    assert not res["TEB xy covers its hold allowance's level set"].passed
    assert not res["TEB levels from the tracking tables"].passed


def test_check_refuses_a_hold_that_does_not_cover_its_level_set(art):
    """A stored hold allowance and TEB that agree with each other (the TEB formula holds) but whose
    slopes were taken over too small a set: the re-derived least hold over the TEB's own level set
    refuses the TEB; the shipped values pass."""
    from synth.quad10d.config import teb_from_level

    good = {r.name: r for r in qcheck.hold_cover_checks(art, art.sc_period)}
    assert all(r.passed for r in good.values()), [r.line() for r in good.values()]
    s = dict(art.scalars)
    f = art.params["teb_hold_factor"]
    s["hold_allowance_z"] = 0.5 * s["hold_allowance_z"]
    s["teb_z"] = teb_from_level(s["smooth_level_z"], s["hold_allowance_z"], f)
    bad = dataclasses.replace(art, scalars=s)
    res = {r.name: r for r in qcheck.hold_cover_checks(bad, art.sc_period)}
    assert not res["TEB z covers its hold allowance's level set"].passed
    assert res["TEB xy covers its hold allowance's level set"].passed
    # a longer SC hold than the artifact states needs more: refused at 4x the period
    longer = {r.name: r for r in qcheck.hold_cover_checks(art, 4 * art.sc_period)}
    assert not all(r.passed for r in longer.values())


def test_check_re_derives_the_hold_with_the_rule_the_table_records(art):
    """The tracking tables record their hold's slope rule (the preset's); the hold-cover check
    re-derives the hold with it: a TEB from the sharper "cells" rule passes when the table says
    "cells" and is refused when it says "ring" (or nothing, as older artifacts); an unknown rule
    is refused by name. (On the coarse grid the two rules differ in z; in x/y they agree.)"""
    from synth.quad10d import tracking as qt
    from synth.quad10d.config import PRESETS, models, teb_from_level

    assert art.tables["tracking_value_xy"].attrs["hold_rule"] == "ring"
    t = art.tables["tracking_value_z"]
    assert t.attrs["hold_rule"] == PRESETS["coarse"]["hold_rule"]["z"] == "ring"
    p, f = art.params, art.params["teb_hold_factor"]
    lev = qt.table_levels(models(p)[1], t.grid, t.values, p, art.sc_period, "cells")
    assert lev.hold < 0.99 * art.scalars["hold_allowance_z"]  # else the test shows nothing
    s = dict(art.scalars)
    s.update(
        hold_allowance_z=lev.hold,
        smooth_level_z=lev.smooth,
        teb_z=teb_from_level(lev.smooth, lev.hold, f),
    )

    def verdict(attrs):
        tables = {**art.tables, t.name: dataclasses.replace(t, attrs=attrs)}
        bad = dataclasses.replace(art, scalars=s, tables=tables)
        res = {r.name: r for r in qcheck.hold_cover_checks(bad, art.sc_period)}
        return res["TEB z covers its hold allowance's level set"]

    assert verdict({**t.attrs, "hold_rule": "cells"}).passed
    assert not verdict({**t.attrs, "hold_rule": "ring"}).passed
    assert not verdict({k: v for k, v in t.attrs.items() if k != "hold_rule"}).passed
    unknown = verdict({**t.attrs, "hold_rule": "edges"})
    assert not unknown.passed and "unknown hold_rule 'edges'" in unknown.detail


def test_check_fails_when_phi_safer_is_too_large(art):
    """A PhiSafer table shifted up by its largest error bound plus 1 m claims states that can leave
    phi_safe within 2 Delta (a rollout leaves it)."""
    from hjreach.artifact import Artifact

    t = art.tables["v_kdelta_planar"]
    shift = float(np.max(art.tables["v_kdelta_planar_error_bound"].values)) + 1.0
    grown = dataclasses.replace(t, values=t.values + shift)
    tables = dict(art.tables, v_kdelta_planar=grown)
    bad = Artifact(
        art.model,
        art.delta,
        art.params,
        art.command,
        art.input_set,
        art.ac_period,
        art.sc_period,
        tables,
        art.scalars,
        art.meta,
        art.state_axes,
    )
    res = {r.name: r for r in q.check(bad, samples=300, audit_tables=False)}
    assert not res["P3 planar rollouts"].passed
    assert not res["P3 planar per-cell bound"].passed
    (audited,) = qcheck.audit(bad, tables=("v_kdelta_planar",))
    assert not audited.passed and audited.worst_slack < 0


def test_worst_case_planner_keeps_error_within_teb_from_every_handover_state(art):
    """Reference acceleration and disturbance play the value gradient's worst case; the tracker's
    bang-bang command is held for the SC period. Every hand-over state on a 9 x 9 lattice of the
    contract box (corners included) stays within the TEB for 6 s."""
    tv = art.tables["tracking_value_xy"]
    grid = tv.grid
    x0 = qcheck.handover_states(art.params, n_side=9)
    for dist in ("worst", "push"):
        r = ro.tracker_rollouts_x(
            grid,
            np.asarray(tv.values, float),
            x0,
            qcheck.tracker_params(art.params),
            horizon=6.0,
            sc_period=art.sc_period,
            dt=2e-3,
            disturbance=dist,
        )
        assert not r["left_grid"].any()
        assert r["max_err"].max() <= art.scalars["teb_xy"], dist
    # the bound is not vacuous: the worst hand-over state really drifts
    assert r["max_err"].max() > 0.3 * art.scalars["teb_xy"]


def _simulate_ac_then_sc(art, lo_art, x0, rng):
    """AC pushes down grad V_2Delta (held per AC period) until the DM (every Delta, runtime lookup)
    sees TTF2D; then the SC brakes a reset reference and the drone tracks it per axis from the worst
    hand-over attitude. Returns (min phi_safe margin during the AC phase, min reference margin and min
    drone clearance during the SC phase)."""
    p = art.params
    wmap, spec = qcheck.spec_from_artifact(art)
    t2 = art.tables.get(
        "v_2delta_planar_nodes", art.tables["v_2delta_planar"]
    )  # smooth, to steer by
    g2 = t2.grid
    grad = g2.gradient(np.asarray(t2.values, float))
    A = p["g"] * math.tan(math.radians(p["ac_theta_max_deg"]))
    dvm, dpm = p["d_v_max"], p["d_x_max"]
    dt = 0.005
    n = x0.shape[0]
    x = x0.copy()
    in_ac = np.ones(n, bool)
    ac_min = planar_margin(x, wmap, spec)
    steps_per_ac = round(art.ac_period / dt)
    steps_per_dm = round(art.delta / dt)
    a = np.zeros((n, 2))
    for k in range(int(1.0 / dt)):
        if k % steps_per_dm == 0 and k > 0:
            full = np.concatenate(
                [x[:, :2], np.full((n, 1), 3.0), x[:, 2:], np.zeros((n, 1)), np.zeros((n, 4))], 1
            )
            in_ac &= ~lo_art.ttf2d(full)
        if not in_ac.any():
            break
        if k % steps_per_ac == 0:
            gk = g2.interpolate(grad, np.clip(x, g2.lo, g2.hi))
            a = -A * np.sign(gk[:, 2:])
        dv = np.sign(a) * dvm
        dp = np.sign(x[:, 2:]) * dpm
        acc = np.where(in_ac[:, None], a + dv, 0.0)
        step = np.concatenate(
            [x[:, :2] + (x[:, 2:] + dp) * dt + 0.5 * acc * dt**2, x[:, 2:] + acc * dt], 1
        )
        x = np.where(in_ac[:, None], step, x)
        ac_min = np.minimum(ac_min, planar_margin(x, wmap, spec))
    # SC phase from the switch states: per axis, hand-over attitude at the hand-over set's extreme
    # (largest tilt, with its largest rate) that keeps accelerating along the velocity (the worst sign)
    tv = art.tables["tracking_value_xy"]
    tg = tv.grid
    tgrad = tg.gradient(np.asarray(tv.values, float))
    tp = qcheck.tracker_params(p)
    hs = qcheck.handover_set(p)
    th = hs.theta_max
    om = float(hs.vertices[np.argmax(hs.vertices[:, 0]), 1])
    p_ref, v_ref = x[:, :2].copy(), x[:, 2:].copy()
    rel = []
    for axis in range(2):
        s = np.where(v_ref[:, axis] >= 0, 1.0, -1.0)
        rel.append(np.stack([np.zeros(n), np.zeros(n), s * th, s * om], 1))
    ref_min = planar_margin(np.concatenate([p_ref, v_ref], 1), wmap, spec)
    clear = np.full(n, np.inf)
    boxes = wmap.boxes_xy
    hold = round(art.sc_period / 1e-3)
    u = [np.zeros(n), np.zeros(n)]
    h = 1e-3
    for k in range(int(8.0 / h)):
        t = k * h
        pr, vr = braking_state_planar(p_ref, v_ref, spec.a_brake_xy, t)
        _, vr_next = braking_state_planar(p_ref, v_ref, spec.a_brake_xy, t + h)
        a_ref = (vr_next - vr) / h
        drone = np.empty((n, 2))
        for axis in range(2):
            r = rel[axis]
            gk = tg.interpolate(tgrad, np.clip(r, tg.lo, tg.hi))
            if k % hold == 0:
                u[axis] = np.where(gk[:, 3] > 0, -tp.u_max, tp.u_max)
            dist = np.stack(
                [
                    a_ref[:, axis],
                    np.where(gk[:, 0] > 0, tp.d_x_max, -tp.d_x_max),
                    np.where(gk[:, 1] > 0, tp.d_v_max, -tp.d_v_max),
                ],
                1,
            )
            k1 = ro.track_x_rhs(r, u[axis], dist, tp)
            k2 = ro.track_x_rhs(r + h / 2 * k1, u[axis], dist, tp)
            k3 = ro.track_x_rhs(r + h / 2 * k2, u[axis], dist, tp)
            k4 = ro.track_x_rhs(r + h * k3, u[axis], dist, tp)
            rel[axis] = r + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            drone[:, axis] = pr[:, axis] + rel[axis][:, 0]
        if k % 20 == 0:
            ref_min = np.minimum(ref_min, planar_margin(np.concatenate([pr, vr], 1), wmap, spec))
        for b in boxes:  # L-inf distance of the drone from each column, and from the map edge
            d = np.max(np.maximum(np.maximum(b[0] - drone, drone - b[1]), 0), axis=1)
            clear = np.minimum(clear, d)
        edge = np.min(
            np.minimum(drone - np.asarray(wmap.lo[:2]), np.asarray(wmap.hi[:2]) - drone), axis=1
        )
        clear = np.minimum(clear, np.maximum(edge, 0) + (edge < 0) * -1.0)
    return ac_min, ref_min, clear


def test_ac_descending_v2delta_from_the_ttf2d_boundary_never_leaves_phi_safe(art, artifact_path):
    from hjreach.rta.lookup import load_artifact

    lo_art = load_artifact(artifact_path)
    from synth.audit import lookup

    t2 = art.tables["v_2delta_planar"]
    g2 = t2.grid
    rng = np.random.default_rng(5)
    X = rng.uniform(g2.lo, g2.hi, (200000, 4))
    v = lookup(t2, X)  # as the DM reads it (a cell table: nearest on the cell centres)
    x0 = X[(v > t2.margin) & (v < t2.margin + 0.05)][
        :60
    ]  # just outside TTF2D: the DM lets the AC go
    assert x0.shape[0] >= 20
    ac_min, ref_min, clear = _simulate_ac_then_sc(art, lo_art, x0, rng)
    assert np.all(ac_min > 0), "the state left phi_safe while the AC was in control"
    assert np.all(ref_min > 0), "the braking reference left phi_safe"
    assert np.all(clear > 0), "the drone touched an obstacle or the map edge under the SC"


def test_teb_shrinks_as_the_reference_acceleration_bound_shrinks():
    from dynamics.quad10d import ReferenceTrackingX

    grid = qtrack._track_grid((15, 15, 9, 11), (3.0, 3.0, 0.45, 3.5))
    levels = []
    for a in (0.25, 0.5, 1.0):
        sol = qtrack._max_cost(
            ReferenceTrackingX(a_ref_max=a),
            grid,
            dict(q.DEFAULT_PARAMS, track_max_time=4.0),
            "eno2",
            False,
        )
        c, _ = qtrack.handover_level(
            grid, np.asarray(sol.final, float), q.handover_set(q.DEFAULT_PARAMS)
        )
        levels.append(c)
    assert levels[0] < levels[1] < levels[2], levels


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"delta": 0.0}, "delta"),
        ({"delta": 0.1, "params": {"nope": 1.0}}, "nope"),
        ({"delta": 0.1, "params": {"k": 1}}, "k"),
        ({"delta": 0.1, "resolution": "ultra"}, "resolution"),
        ({"delta": 0.1, "ac_period": 0.2}, "ac-period"),
        ({"delta": 0.1, "params": {"a_ref_max": 5.0}}, "a_ref_max"),
    ],
)
def test_bad_configuration_is_refused_before_solving(tmp_path, kwargs, field):
    args = {"out": tmp_path / "x.h5", "progress": False}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=field):
        q.synthesize(**args)
    assert not (tmp_path / "x.h5").exists()


def test_bad_map_file_is_refused_naming_it(tmp_path):
    bad = tmp_path / "broken_map.json"
    bad.write_text(json.dumps({"bounds": {"min": [0, 0, 0], "max": [1, 1]}}))
    with pytest.raises(ConfigError, match="broken_map.json"):
        q.synthesize(delta=0.1, out=tmp_path / "x.h5", map_file=str(bad), progress=False)


def test_summary_mentions_the_tebs(art):
    text = q.summary(art)
    hs = q.handover_set(art.params)
    for what in (
        "FaSTrack planner padding",
        "hand-over level c",
        "TEB used",
        "10 deg can produce",
        f"{hs.omega_max:.2f} rad/s",
    ):
        assert what in text, what
    assert (
        f"{art.scalars['teb_xy']:.3f} m" in text
        and f"{art.scalars['handover_level_xy']:.4f} m^2" in text
    )


def _with_tables(art, **tables):
    from hjreach.artifact import Artifact

    return Artifact(
        art.model,
        art.delta,
        art.params,
        art.command,
        art.input_set,
        art.ac_period,
        art.sc_period,
        dict(art.tables, **tables),
        art.scalars,
        art.meta,
        art.state_axes,
    )


def _retable(t, values):
    from hjreach.artifact import Table

    return Table(
        t.name,
        t.grid,
        values,
        t.kind,
        t.sets,
        t.margin,
        t.margin_source,
        t.attrs,
        t.channels,
        t.interpolation,
    )


def test_margin_checks_pass_and_fail_on_a_shift_smaller_than_the_bound(art):
    """Same raw V, half the shift: the table claims PhiSafer where the bound does not allow it."""
    wmap, spec = qcheck.spec_from_artifact(art)
    ok = {r.name: r for r in qcheck._margin_checks(art, wmap, spec, period=art.sc_period)}
    assert ok["margins planar"].passed and ok["margins vertical"].passed, ok
    t, e = art.tables["v_kdelta_vertical"], art.tables["v_kdelta_vertical_error_bound"]
    half = np.asarray(e.values, float) / 2
    bad = _with_tables(
        art,
        v_kdelta_vertical=_retable(t, np.asarray(t.values, float) + half),
        v_kdelta_vertical_error_bound=_retable(e, half),
    )
    (res,) = qcheck._margin_checks(bad, wmap, spec, period=art.sc_period, parts=("vertical",))
    assert not res.passed
    # a phi_safe table that claims more than its closed form minus the interpolation bound
    t = art.tables["phi_safe_vertical"]
    bad = _with_tables(art, phi_safe_vertical=_retable(t, np.asarray(t.values, float) + 0.01))
    assert not qcheck._margin_checks(bad, wmap, spec, period=art.sc_period, parts=("vertical",))[
        0
    ].passed
    # a slower controller than the margins assume needs a larger hold term
    slow = qcheck._margin_checks(art, wmap, spec, period=5 * art.sc_period, parts=("vertical",))
    assert not slow[0].passed


def _brute_force_cell_bounds(v, dx, f, T, coarse):
    """Per cell, interpolation + hold (neighbour slopes) + discretization, by explicit loops (2-D)."""
    n0, n1 = v.shape
    sx = np.abs(np.diff(v, axis=0)) / dx[0]  # (n0-1, n1)
    sy = np.abs(np.diff(v, axis=1)) / dx[1]  # (n0, n1-1)
    out = np.zeros((n0 - 1, n1 - 1))
    for i in range(n0 - 1):
        for j in range(n1 - 1):
            Lx, Ly = max(sx[i, j], sx[i, j + 1]), max(sy[i, j], sy[i + 1, j])
            Nx = max(
                sx[a, b]
                for a in range(max(i - 1, 0), min(i + 2, n0 - 1))
                for b in range(max(j - 1, 0), min(j + 3, n1))
            )
            Ny = max(
                sy[a, b]
                for a in range(max(i - 1, 0), min(i + 3, n0))
                for b in range(max(j - 1, 0), min(j + 2, n1 - 1))
            )
            ci, cj = i // 2, j // 2
            gap = max(
                abs(v[2 * (ci + a), 2 * (cj + b)] - coarse[ci + a, cj + b])
                for a in (0, 1)
                for b in (0, 1)
            )
            out[i, j] = Lx * dx[0] / 2 + Ly * dx[1] / 2 + (Nx * f[0] + Ny * f[1]) * T + gap
    return out


def test_node_error_bound_carries_every_part_to_every_corner():
    """Each corner of every cell carries the cell's whole bound (interpolation + hold + discretization),
    not one part: a selection by the interpolation term alone would let a cell whose corners clear the
    level by more than that term but less than the total flip to the safe side."""
    from hjreach.artifact import Grid
    from synth.margins import node_error_bound

    grid = Grid.named(("a", "b"), ("1", "1"), (-1.0, 0.0), (1.0, 2.0), (9, 13))
    X = grid.states
    v = 4.0 * np.maximum(X[..., 0] - 0.3, 0) ** 2 + 0.1 * X[..., 0] + np.sin(3 * X[..., 1])
    coarse = v[::2, ::2] + 0.01 * np.cos(np.arange(5))[:, None]
    dx, f, T = np.asarray(grid.spacing), (2.0, 3.0), 0.05
    b = node_error_bound(grid, v, coarse=coarse, f_bound=f, period=T)
    assert set(b.parts) == {"interpolation", "command hold", "discretization"}
    need = _brute_force_cell_bounds(v, dx, f, T, coarse)
    e = b.total
    corners = np.minimum.reduce([e[:-1, :-1], e[1:, :-1], e[:-1, 1:], e[1:, 1:]])
    assert np.all(corners >= need - 1e-12)
    # soundness of the interpolation part against the function itself, between the nodes
    rng = np.random.default_rng(1)
    s = rng.uniform(grid.lo, grid.hi, (20000, 2))
    exact = 4.0 * np.maximum(s[:, 0] - 0.3, 0) ** 2 + 0.1 * s[:, 0] + np.sin(3 * s[:, 1])
    g = grid
    interp_only = node_error_bound(grid, v).total
    assert np.all(g.interpolate(v - interp_only, s) <= exact + 1e-12)
    with pytest.raises(ConfigError, match="more than one cell"):
        node_error_bound(grid, v, f_bound=f, period=1.0)


def test_interpolation_term_selects_cells_by_the_whole_bound():
    """A cell whose corners clear the level by more than its interpolation error but less than the
    total (interpolation + the other terms) must count."""
    from hjreach.artifact import Grid
    from synth.margins import interpolation_term

    grid = Grid.named(("a",), ("1",), (0.0,), (1.0,), (2,))
    v = np.array([1.0, 1.2])  # one cell: slope 0.2, e_C = 0.1; clears level 0 by 1.0
    assert interpolation_term(grid, v, level=0.0, slack=0.0).value == 0.0
    assert interpolation_term(grid, v, level=0.0, slack=0.95).value == pytest.approx(0.1)


SHIPPED = Path(__file__).resolve().parents[1] / "artifacts" / "quad10d_default.h5"


def test_resynthesis_matches_the_shipped_artifact(art):
    """The shipped coarse artifact is what the pipeline makes (same grids, sets, scalars, values)."""
    from hjreach.artifact import read_artifact

    if not SHIPPED.exists():
        pytest.skip(f"{SHIPPED} not shipped")
    ship = read_artifact(SHIPPED)
    assert ship.params == art.params and ship.delta == art.delta
    assert set(ship.tables) == set(art.tables)
    for name, t in art.tables.items():
        s = ship.tables[name]
        assert s.grid == t.grid and s.sets == t.sets and s.kind == t.kind, name
        finite = np.isfinite(t.values)
        assert np.array_equal(finite, np.isfinite(s.values)), name
        assert np.allclose(s.values[finite], t.values[finite], atol=1e-4), name
    for k, v in art.scalars.items():
        assert ship.scalars[k] == pytest.approx(v, rel=1e-5, abs=1e-7), k


def test_time_to_failure_tables_are_on_the_safe_side_of_the_dm_tables(art):
    """T (not a DM table) never claims more than the shipped V tables grant: T = +inf only where
    V_kDelta > 0 and T >= 2 Delta only where V_2Delta > 0; its values are output times."""
    d = art.delta
    for part in ("planar", "vertical"):
        t = art.tables[f"ttf_{part}"]
        # on T's grid: the node tables (a cell table's `_nodes`)
        T, v2, vk = (
            t.values,
            art.tables.get(f"v_2delta_{part}_nodes", art.tables[f"v_2delta_{part}"]).values,
            art.tables.get(f"v_kdelta_{part}_nodes", art.tables[f"v_kdelta_{part}"]).values,
        )
        times = np.asarray(t.attrs["output_times_s"], np.float32)
        # either branch of reach.ttf_table: the safe side of the margins, or (no convergence order
        # observed) T bounded by the reach-box certification alone
        assert t.margin_source.startswith(("safe side", "T = 0 everywhere"))
        assert np.all(np.isin(T[np.isfinite(T)], times))
        assert np.all(vk[np.isinf(T)] > 0) and np.all(v2[T >= np.float32(2 * d)] > 0)
        assert np.isinf(T).any() or part == "planar"  # the vertical part certifies its horizon
