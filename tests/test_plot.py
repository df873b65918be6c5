"""hjreach.plot: region slices, table slices, isosurfaces, trace overlays and `hjreach plot`.

Pixel tests: a figure is rasterized with fig.canvas (Agg), the axes' pixels are counted per region
colour, and each colour's share is compared with the share of raster cells in that region, which
the test computes from the table values itself (node values, or numpy interpolation). Tolerance:
1.5 percentage points per region (the cells are drawn without antialiasing; what remains is the
rounding of cell edges to whole pixels along the region boundaries).
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt

from hjreach.artifact import read_artifact
from hjreach.errors import ConfigError
from hjreach.plot.regions import (
    REGION_COLORS,
    REGION_NAMES,
    isosurface,
    plot_regions,
    plot_table,
    region_slice,
)
from hjreach.plot.trace import (
    AC_COLOR,
    SC_COLOR,
    TO_AC_COLOR,
    TO_SC_COLOR,
    overlay_trace,
    plot_trace,
    trace_path,
)
from hjreach.rta.lookup import load_artifact

ROOT = Path(__file__).resolve().parents[1]
ART = {m: ROOT / "artifacts" / f"{m}_default.h5" for m in ("quad10d", "battery", "mountaincar")}
TOL = 0.015


@pytest.fixture(scope="module")
def loaded():
    return {m: load_artifact(p) for m, p in ART.items()}


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _rgb(hex_color: str) -> np.ndarray:
    return np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)


def _axes_pixels(ax) -> np.ndarray:
    """The RGB pixels inside the axes (spines and a 3-pixel frame cut off)."""
    fig = ax.figure
    fig.canvas.draw()
    buf = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    bb = ax.get_window_extent()
    H = buf.shape[0]
    x0, x1 = int(np.ceil(bb.x0)) + 3, int(np.floor(bb.x1)) - 3
    y0, y1 = H - int(np.floor(bb.y1)) + 3, H - int(np.ceil(bb.y0)) - 3
    return buf[y0:y1, x0:x1]


def _colour_shares(pixels: np.ndarray, colours) -> np.ndarray:
    n = pixels.shape[0] * pixels.shape[1]
    return np.array([(pixels == _rgb(c)).all(axis=-1).sum() / n for c in colours])


def _cell_shares(region: np.ndarray) -> np.ndarray:
    return np.array([(region == k).mean() for k in range(len(REGION_NAMES))])


def _codes(safe, ttf, safer):
    return np.where(safe, np.where(ttf, 1, np.where(safer, 3, 2)), 0)


def _bare_axes():
    fig = plt.figure(figsize=(8, 5), dpi=100)
    return fig.add_axes([0.08, 0.08, 0.9, 0.9])


# ---------------------------------------------------------------------- regions: set sizes


def test_mountaincar_node_slice_matches_table_and_pixels(loaded):
    la = loaded["mountaincar"]
    ax, sl = plot_regions(
        la, ("x", "v"), resolution="nodes", contours=False, legend=False, ax=_bare_axes()
    )
    t = la.tables
    assert sl.raster == "nodes" and sl.region.shape == t["phi_safe"].grid.shape
    # the sets straight from the node values (margin 0; nearest-node tables)
    spec = {n: next(iter(t[n].sets.values())) for n in ("phi_safe", "v_2delta", "v_kdelta")}
    safe = t["phi_safe"].values <= spec["phi_safe"].level
    ttf = t["v_2delta"].values <= spec["v_2delta"].level
    safer = t["v_kdelta"].values > spec["v_kdelta"].level
    expect = _codes(safe, ttf, safer)
    np.testing.assert_array_equal(sl.region, expect)
    assert sl.conflicts == 0 and not (safer & ~safe).any()
    # the artifact's own bookkeeping of the set sizes
    assert safe.mean() == pytest.approx(la.scalars["phi_safe_fraction"], abs=1e-9)
    px = _colour_shares(_axes_pixels(ax), REGION_COLORS)
    assert px.sum() > 0.99  # every pixel is one of the four region colours
    np.testing.assert_allclose(px, _cell_shares(expect), atol=TOL)


def test_quad10d_node_slice_matches_tables_and_pixels(loaded):
    la = loaded["quad10d"]
    ax, sl = plot_regions(
        la,
        ("p_x", "p_y"),
        {"v_x": 0.0, "v_y": 0.0, "p_z": 3.0, "v_z": 0.0},
        resolution="nodes",
        contours=False,
        obstacles=False,
        legend=False,
        ax=_bare_axes(),
    )
    t = la.tables
    X, Y = np.meshgrid(sl.x, sl.y, indexing="ij")

    def part(name, planar: bool):
        """The table at the raster points, its other axes where the slice evaluated it, read as
        the DM reads it (the planar sets are cell tables on a finer grid than the raster's)."""
        from synth.audit import lookup

        tab = t[name]
        used = sl.at_used[name]
        cols = [
            X if a == "p_x" else Y if a == "p_y" else np.full(X.shape, used[a])
            for a in tab.grid.axes
        ]
        v = lookup(tab, np.stack(cols, -1).reshape(-1, tab.grid.ndim)).reshape(X.shape)
        return (v if planar else v[0, 0]), tab.margin

    def inside(name, planar, holds_gt=True):
        v, eps = part(name, planar)
        return v > eps if holds_gt else v <= eps  # levels 0; margins on the conservative side

    safe = inside("phi_safe_planar", True) & inside("phi_safe_vertical", False)
    ttf = inside("v_2delta_planar", True, False) | inside("v_2delta_vertical", False, False)
    safer = inside("v_kdelta_planar", True) & inside("v_kdelta_vertical", False)
    expect = _codes(safe, ttf, safer)
    np.testing.assert_array_equal(sl.region, expect)
    assert all((sl.region == k).any() for k in range(4)), "every region appears on this slice"
    px = _colour_shares(_axes_pixels(ax), REGION_COLORS)
    np.testing.assert_allclose(px, _cell_shares(expect), atol=TOL)


def test_battery_uniform_slice_matches_numpy_interpolation_and_pixels(loaded):
    la = loaded["battery"]
    ax, sl = plot_regions(
        la,
        ("b", "h"),
        lims={"b": (-0.002, 0.02), "h": (0.0, 6.0)},
        resolution=(241, 121),
        contours=False,
        legend=False,
        ax=_bare_axes(),
    )
    t = la.tables
    B, H = np.meshgrid(sl.x, sl.y, indexing="ij")
    ps = t["phi_safe"]
    cb, ch = ps.grid.coordinates
    # phi_safe = b - T_max(h), bilinear on its 2 x 14 grid: interpolate along h, then b
    col = np.stack([np.interp(H, ch, ps.values[i].astype(np.float64)) for i in range(2)])
    v_safe = col[0] + (col[1] - col[0]) * (B - cb[0]) / (cb[1] - cb[0])
    v_b = np.interp(B, t["v_2delta"].grid.coordinates[0], t["v_2delta"].values.astype(np.float64))
    s_safe, s_ttf = ps.sets["phi_safe"], t["v_2delta"].sets["ttf2d"]
    s_safer = t["v_kdelta"].sets["phi_safer"]
    safe = v_safe > s_safe.level + ps.margin
    ttf = v_b <= s_ttf.level + t["v_2delta"].margin
    safer = v_b > s_safer.level + t["v_kdelta"].margin
    expect = _codes(safe, ttf, safer)
    assert (sl.region != expect).mean() < 0.002  # float rounding exactly on a boundary only
    # the constant rule's switch band is the strip phi_safe ∩ {b <= cost* + T_max}
    assert sl.counts()["switch"] > 0 and sl.counts()["hand_back"] == 0
    px = _colour_shares(_axes_pixels(ax), REGION_COLORS)
    np.testing.assert_allclose(px, _cell_shares(expect), atol=TOL)


@pytest.mark.parametrize(
    "model, axes, at",
    [
        ("quad10d", ("p_x", "v_x"), {"p_y": 10.3, "v_y": 0.2, "p_z": 2.9, "v_z": -0.1}),
        ("battery", ("b", "h"), {}),
        ("mountaincar", ("v", "x"), {}),
    ],
)
def test_interpolated_slice_equals_runtime_predicates(loaded, model, axes, at):
    """method='interpolate' evaluates each set exactly as the DM does (LoadedArtifact.holds)."""
    la = loaded[model]
    sl = region_slice(la, axes, at, method="interpolate", resolution=(37, 29))
    X, Y = np.meshgrid(sl.x, sl.y, indexing="ij")
    full = {a: np.full(X.shape, v) for a, v in sl.at.items()}
    full[axes[0]], full[axes[1]] = X, Y
    states = np.stack([full[a] for a in la.axes], axis=-1)
    for s in ("phi_safe", "ttf2d", "phi_safer"):
        np.testing.assert_array_equal(sl.masks[s], np.asarray(la.holds(s, states)), err_msg=s)


def test_nearest_method_snaps_each_table_to_its_node(loaded):
    sl = region_slice(loaded["quad10d"], ("p_x", "p_y"), {"v_x": 0.31, "p_z": 3.07})
    vx_nodes = loaded["quad10d"].tables["v_2delta_planar"].grid.coordinates[2]
    assert sl.at_used["v_2delta_planar"]["v_x"] == pytest.approx(
        vx_nodes[np.argmin(np.abs(vx_nodes - 0.31))]
    )
    pz_nodes = loaded["quad10d"].tables["phi_safe_vertical"].grid.coordinates[0]
    pz = pz_nodes[np.argmin(np.abs(pz_nodes - 3.07))]
    assert pz != pytest.approx(3.07) and sl.at_used["phi_safe_vertical"]["p_z"] == pytest.approx(pz)
    assert "nearest node" in sl.fixed_text()
    assert (
        "interpolated"
        in region_slice(
            loaded["quad10d"], ("p_x", "p_y"), {"v_x": 0.31}, method="interpolate"
        ).fixed_text()
    )


def test_margins_shrink_the_safe_sets(loaded):
    la = loaded["battery"]
    kw = {"lims": {"b": (-0.002, 0.02)}, "resolution": (801, 41)}
    on, off = region_slice(la, ("b", "h"), **kw), region_slice(la, ("b", "h"), margins=False, **kw)
    assert (on.masks["phi_safe"] <= off.masks["phi_safe"]).all()
    assert (on.masks["ttf2d"] >= off.masks["ttf2d"]).all()
    assert on.masks["phi_safe"].sum() < off.masks["phi_safe"].sum()


# ---------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"axes": ("p_x", "nope")}, "axes"),
        ({"axes": ("p_x", "p_x")}, "axes"),
        ({"axes": ("p_x",)}, "axes"),
        ({"axes": ("x_r", "v_r")}, "axes"),  # tracking axes are not state axes
        ({"axes": ("p_x", "p_y"), "at": {"p_x": 1.0}}, "at"),
        ({"axes": ("p_x", "p_y"), "at": {"q": 1.0}}, "at"),
        ({"axes": ("p_x", "p_y"), "at": {"v_x": 9.0}}, "at"),
        ({"axes": ("p_x", "p_y"), "at": {"v_x": float("nan")}}, "at"),
        ({"axes": ("p_x", "p_y"), "method": "cubic"}, "method"),
        ({"axes": ("p_x", "p_y"), "resolution": "fine"}, "resolution"),
        ({"axes": ("p_x", "p_y"), "resolution": 1}, "resolution"),
        ({"axes": ("p_x", "p_y"), "lims": {"p_x": (5, 1)}}, "lims"),
        ({"axes": ("p_x", "p_y"), "table": "nope"}, "table"),
    ],
)
def test_bad_input_is_refused_naming_the_field(loaded, kwargs, field):
    with pytest.raises(ConfigError) as e:
        region_slice(loaded["quad10d"], **kwargs)
    assert e.value.field == field


def test_missing_artifact_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        region_slice(tmp_path / "missing.h5")


def test_table_refusals(loaded):
    la = loaded["quad10d"]
    with pytest.raises(ConfigError, match="unknown axis 'p_x'"):
        plot_table(la, "tracking_value_xy", ("p_x", "v_r"))
    with pytest.raises(ConfigError) as e:
        isosurface(loaded["battery"])
    assert e.value.field == "set"
    with pytest.raises(ConfigError) as e:
        isosurface(la, table="phi_safe_vertical")
    assert e.value.field == "table"


# ---------------------------------------------------------------------- tables, 3D, map


def test_table_slice_shows_the_node_values(loaded):
    la = loaded["quad10d"]
    ax, ts = plot_table(la, "tracking_value_xy", ("x_r", "v_r"), {"theta": 0.0, "omega": 0.0})
    t = la.tables["tracking_value_xy"]
    it, io = (int(np.argmin(np.abs(c))) for c in t.grid.coordinates[2:])
    np.testing.assert_allclose(ts.values, t.values[:, :, it, io])
    np.testing.assert_allclose(
        np.asarray(ax.collections[0].get_array()).reshape(ts.values.T.shape), ts.values.T
    )
    _, ttf = plot_table(la, "ttf_planar")
    assert np.isinf(ttf.values).any()  # "never within the horizon" kept, drawn white


def test_obstacles_are_drawn_on_workspace_slices_only(loaded):
    la = loaded["quad10d"]
    ax, _ = plot_regions(la, ("p_x", "p_y"))
    names = {t.get_text() for t in ax.texts}
    assert {"house_sw", "house_se", "house_nw", "house_ne", "shed"} <= names
    ax2, _ = plot_regions(la, ("p_x", "v_x"))
    assert not ax2.texts


@pytest.mark.parametrize(
    "set_name, table",
    [
        ("phi_safer", "v_kdelta_planar"),
        ("ttf2d", "v_2delta_planar"),
        ("phi_safe", "phi_safe_planar"),
    ],
)
def test_isosurface_volume_matches_the_set_size(loaded, set_name, table):
    """The closed mesh's volume against the set's volume counted on the table: the trapezoid rule
    over the nodes (exact bookkeeping) and over a 4x refined mesh of the multilinear interpolant
    (what marching cubes approximates; within 10 %: on the shipped coarse grid, 21 x 21 nodes at
    TEB 1.5 m, PhiSafer spans few cells and measured 8 % apart)."""
    pytest.importorskip("skimage")
    la = loaded["quad10d"]
    ax, iso = isosurface(la, set_name, ("p_x", "p_y", "v_x"), {"v_y": 0.0})
    t = la.tables[table]
    spec = t.sets[set_name]
    # the v_y node the surface was cut at (a cell table has no node at 0: the tie rounds up)
    j = int(np.argmin(np.abs(t.grid.coordinates[3] - iso.at_used["v_y"])))

    def volume(values, coords):
        inside = (
            values > spec.level + t.margin
            if spec.holds == "gt"
            else values <= spec.level + t.margin
        )
        w = np.ones(inside.shape)
        for d in range(3):
            wd = np.ones(inside.shape[d])
            wd[[0, -1]] = 0.5
            w = w * wd.reshape([-1 if k == d else 1 for k in range(3)])
        return float((w * inside).sum() * np.prod([c[1] - c[0] for c in coords]))

    assert iso.node_volume == pytest.approx(volume(t.values[:, :, :, j], t.grid.coordinates[:3]))
    fine = [np.linspace(c[0], c[-1], 4 * (len(c) - 1) + 1) for c in t.grid.coordinates[:3]]
    mesh = list(np.meshgrid(*fine, indexing="ij"))
    vals = la.value(table, np.stack(mesh + [np.full_like(mesh[0], iso.at_used["v_y"])], axis=-1))
    assert iso.volume == pytest.approx(volume(vals, fine), rel=0.10)
    assert ax.collections, "the surface is drawn"


# ---------------------------------------------------------------------- traces


def _line_trace():
    """A hand-made trace: x from 0 to 1 at v = 0.5, AC from t = 0, SC from t = 0.5."""
    from hjreach.rta.trace import Trace

    tr = Trace(modules=("m",))
    ts = np.linspace(0.0, 1.0, 101)
    for t in ts:
        tr.samples.append((round(t * 1e9), "state", (float(t), 0.5)))
    tr.add(
        0,
        "switch",
        "m",
        "SC -> AC",
        state=[0.0, 0.5],
        **{"from": "SC", "to": "AC", "reason": "phi_safer"},
    )
    tr.add(
        int(0.5e9),
        "switch",
        "m",
        "AC -> SC",
        state=[0.5, 0.5],
        **{"from": "AC", "to": "SC", "reason": "ttf2d"},
    )
    tr.start_ns, tr.end_ns = 0, int(1e9)
    return tr


def test_trace_overlay_colours_segments_by_mode():
    ax = _bare_axes()
    path = overlay_trace(ax, _line_trace(), ("x", "v"), ("x", "v"), legend=False)
    ax.set_xlim(-0.1, 1.1)
    ax.set_ylim(0, 1)
    assert path.in_ac[:50].all() and not path.in_ac[50:].any()
    px = _axes_pixels(ax)
    cols = {
        c: np.argwhere((px == _rgb(c)).all(axis=-1))[:, 1]
        for c in (AC_COLOR, SC_COLOR, TO_SC_COLOR, TO_AC_COLOR)
    }
    assert all(len(v) > 0 for v in cols.values()), "both segment colours and both markers are drawn"
    # pixel column of x = 0.5 (the switch to SC), relative to the crop
    x_sw = ax.transData.transform((0.5, 0.5))[0] - (np.ceil(ax.get_window_extent().x0) + 3)
    assert cols[AC_COLOR].max() < x_sw + 2 and cols[SC_COLOR].min() > x_sw - 2
    assert abs(np.median(cols[TO_SC_COLOR]) - x_sw) < 3
    ratio = len(cols[AC_COLOR]) / len(cols[SC_COLOR])
    assert 0.7 < ratio < 1.4  # equal path lengths under each controller


def test_trace_from_a_real_run_and_its_mcap_agree(tmp_path):
    pytest.importorskip("mcap")
    from hjreach.rta import ContinuousPlant, RTASystem, Topic, node, rta, simulate
    from hjreach.sets import Box

    A, P = 1.0, 10.0
    State = Topic("State", default=[0.0, 0.0])
    Accel = Topic("Accel", default=[0.0], assumes=Box([-A], [A]))

    def ttf(s):
        g = P - (s[0] + s[1] * abs(s[1]) / (2 * A))
        return 0.0 if g <= 0 else (np.sqrt(max(s[1], 0.0) ** 2 + A * g) - s[1]) / A

    @node(period=0.02, subscribes=[State], publishes=[Accel])
    def eager(state, inputs):
        p, v = inputs["State"]
        return state, {"Accel": [float(np.clip(2.0 * (12.0 - p) - 1.5 * v, -A, A))]}

    @node(period=0.05, subscribes=[State], publishes=[Accel])
    def brake(state, inputs):
        return state, {"Accel": [-A if inputs["State"][1] > -0.5 else 0.0]}

    cart = rta(
        "cart",
        eager,
        brake,
        0.1,
        phi_safer=lambda s: ttf(s) > 0.3,
        ttf2d=lambda s: ttf(s) <= 0.2,
        phi_safe=lambda s: s[0] + s[1] * abs(s[1]) / (2 * A) <= P + 1e-9,
    )
    plant = ContinuousPlant(
        [0.0, 0.0],
        subscribes=["Accel"],
        publishes=["State"],
        derivative=lambda x, u: [x[1], u["Accel"][0]],
        substep=1e-3,
    )
    trace = simulate(RTASystem([cart]), 4.0, plant=plant)
    mem = trace_path(trace)
    assert mem.topic == "State" and mem.module == "cart" and len(mem.switches) >= 2
    assert mem.in_ac.any() and (~mem.in_ac).any()
    assert mem.time_in_ac() == pytest.approx(trace.time_in_ac("cart"), abs=0.05)
    f = trace.to_mcap(tmp_path / "run.mcap")
    disk = trace_path(f)
    np.testing.assert_array_equal(disk.times, mem.times)
    np.testing.assert_array_equal(disk.states, mem.states)
    np.testing.assert_array_equal(disk.in_ac, mem.in_ac)
    assert disk.switches == mem.switches
    ax, _ = plot_trace(f, names=("p", "v"), axes=("p", "v"))
    px = _axes_pixels(ax)
    for c in (AC_COLOR, SC_COLOR, TO_SC_COLOR, TO_AC_COLOR):
        assert (px == _rgb(c)).all(axis=-1).any(), c


def test_switch_reasons_and_runs_without_a_module(tmp_path):
    """A switch to SC for another reason than TTF2D (a contained fault) gets its own marker; a run
    without an RTA module (the AC alone) is drawn in one neutral colour."""
    from hjreach.plot.trace import FAULT_COLOR, PLAIN_COLOR
    from hjreach.rta.trace import Trace

    tr = _line_trace()
    tr.add(
        int(0.8e9),
        "switch",
        "m",
        "AC -> SC",
        state=[0.8, 0.5],
        **{"from": "AC", "to": "SC", "reason": "ac_fault"},
    )
    ax = _bare_axes()
    overlay_trace(ax, tr, ("x", "v"), ("x", "v"))
    ax.set_xlim(-0.1, 1.1)
    ax.set_ylim(0, 1)
    px = _axes_pixels(ax)
    assert (px == _rgb(FAULT_COLOR)).all(axis=-1).any()
    assert any("ac_fault" in t.get_text() for t in ax.get_legend().get_texts())
    plain = Trace()
    plain.samples[:] = tr.samples
    path = trace_path(plain)
    assert path.module is None and not path.in_ac.any() and not path.switches
    ax2 = _bare_axes()
    overlay_trace(ax2, path, ("x", "v"), ("x", "v"), legend=False)
    ax2.set_xlim(-0.1, 1.1)
    ax2.set_ylim(0, 1)
    px2 = _axes_pixels(ax2)
    assert (px2 == _rgb(PLAIN_COLOR)).all(axis=-1).any()
    assert (
        not (px2 == _rgb(AC_COLOR)).all(axis=-1).any()
        and not (px2 == _rgb(SC_COLOR)).all(axis=-1).any()
    )
    assert trace_path(plain.to_mcap(tmp_path / "plain.mcap")).module is None


def test_trace_refusals(tmp_path):
    from hjreach.rta.trace import Trace

    with pytest.raises(ConfigError, match="record_topics"):
        trace_path(Trace(modules=("m",)))
    with pytest.raises(ConfigError) as e:
        trace_path(_line_trace(), topic="nope")
    assert e.value.field == "topic"
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    with pytest.raises(ConfigError) as e:
        trace_path(bad)
    assert e.value.field == "trace"
    with pytest.raises(ConfigError) as e:
        overlay_trace(_bare_axes(), _line_trace(), ("x", "q"), ("x", "v"))
    assert e.value.field == "axes"
    with pytest.raises(ConfigError) as e:
        overlay_trace(_bare_axes(), _line_trace(), ("x", "v"), ("x", "v", "w"))
    assert e.value.field == "names"


def test_trace_over_mountaincar_regions(tmp_path):
    """A trace over an artifact's regions: the overlay is drawn on top of the shaded slice."""
    tr = _line_trace()
    tr.samples[:] = [(t, n, (-0.5 + 0.3 * v[0], 0.02)) for t, n, v in tr.samples]
    ax, _path = plot_trace(tr, ART["mountaincar"])
    px = _axes_pixels(ax)
    assert (px == _rgb(AC_COLOR)).all(axis=-1).any() and (px == _rgb(SC_COLOR)).all(axis=-1).any()
    assert (px == _rgb(REGION_COLORS[3])).all(axis=-1).mean() > 0.3
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("AC in control" in s for s in labels) and any("φ_safer" in s for s in labels)


# ---------------------------------------------------------------------- the CLI verb


def _cli(argv):
    from hjreach.plot.cli import add_parser

    p = argparse.ArgumentParser(prog="hjreach")
    add_parser(p.add_subparsers(dest="verb", required=True))
    args = p.parse_args(argv)
    return args.func(args)


@pytest.mark.parametrize("model", ["quad10d", "battery", "mountaincar"])
def test_cli_plots_each_shipped_artifact(tmp_path, model, capsys):
    out = tmp_path / f"{model}.png"
    assert _cli(["plot", str(ART[model]), "-o", str(out)]) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "region shares" in capsys.readouterr().out


def test_cli_variants_and_refusals(tmp_path):
    q = str(ART["quad10d"])
    assert (
        _cli(
            [
                "plot",
                q,
                "--axes",
                "p_x",
                "v_x",
                "--at",
                "p_y=10",
                "--method",
                "interpolate",
                "-o",
                str(tmp_path / "a.png"),
            ]
        )
        == 0
    )
    if importlib.util.find_spec("skimage") is not None:  # the isosurface needs scikit-image
        assert _cli(["plot", q, "--axes", "p_x", "p_y", "v_x", "-o", str(tmp_path / "b.png")]) == 0
    assert (
        _cli(
            [
                "plot",
                q,
                "--table",
                "tracking_control_xy",
                "--axes",
                "theta",
                "omega",
                "-o",
                str(tmp_path / "c.png"),
            ]
        )
        == 0
    )
    assert (
        _cli(
            [
                "plot",
                str(ART["battery"]),
                "--range",
                "b=-0.002:0.02",
                "--resolution",
                "nodes",
                "--table",
                "hj_reserve",
                "-o",
                str(tmp_path / "d.png"),
            ]
        )
        == 0
    )
    for argv, field in [
        (["plot", str(tmp_path / "none.h5"), "-o", str(tmp_path / "x.png")], "FILE"),
        (["plot", q, "-o", str(tmp_path / "x.bmp")], "--out"),
        (["plot", q, "-o", str(tmp_path / "nodir" / "x.png")], "--out"),
        (["plot", q, "--at", "v_x", "-o", str(tmp_path / "x.png")], "--at"),
        (["plot", q, "--at", "v_x=fast", "-o", str(tmp_path / "x.png")], "--at"),
        (["plot", q, "--range", "p_x=3", "-o", str(tmp_path / "x.png")], "--range"),
        (["plot", q, "--axes", "p_x", "-o", str(tmp_path / "x.png")], "--axes"),
        (["plot", q, "--axes", "p_x", "bogus", "-o", str(tmp_path / "x.png")], "axes"),
        (["plot", q, "--table", "nope", "-o", str(tmp_path / "x.png")], "--table"),
        (
            ["plot", q, "--trace", str(tmp_path / "none.mcap"), "-o", str(tmp_path / "x.png")],
            "--trace",
        ),
        (["plot", q, "--resolution", "lots", "-o", str(tmp_path / "x.png")], "--resolution"),
    ]:
        with pytest.raises(ConfigError) as e:
            _cli(argv)
        assert e.value.field == field, argv


def test_cli_with_an_mcap_trace(tmp_path, capsys):
    pytest.importorskip("mcap")
    tr = _line_trace()
    tr.samples[:] = [(t, n, (-0.5 + 0.3 * v[0], 0.02)) for t, n, v in tr.samples]
    f = tr.to_mcap(tmp_path / "t.mcap")
    assert (
        _cli(["plot", str(ART["mountaincar"]), "--trace", str(f), "-o", str(tmp_path / "t.png")])
        == 0
    )
    assert "2 switches" in capsys.readouterr().out


def test_runtime_and_cli_stay_light():
    code = (
        "import sys, hjreach.rta, hjreach.plot, hjreach.plot.cli; "
        "bad = [m for m in ('matplotlib', 'skimage', 'jax') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_shipped_artifacts_are_readable():
    for p in ART.values():
        assert read_artifact(p).tables
