"""hjreach.plot.quad: the quadrotor flight over the map (Figure 8) and the tracking error against the
TEB, on one short RotorPy episode of the RTA stack with the AC faulted to full tilt toward the
nearest building (so that the DM takes over and hands back), from the Trace and from its MCAP file.
The notebook notebooks/quad10d_flight.ipynb runs top to bottom."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy")
pytest.importorskip("mcap")
matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.colors import to_hex

from hjreach.plot.quad import (
    REFERENCE_TOPIC,
    flight_map,
    mode_runs,
    reference_error,
    tracking_error,
    write_figures,
)
from hjreach.plot.trace import AC_COLOR, SC_COLOR, trace_path
from hjreach.studies.quad10d.ac import Fault
from hjreach.studies.quad10d.plant import STATE_TOPIC
from hjreach.studies.quad10d.sc import finished_episodes
from hjreach.studies.quad10d.scenario import MODULE, EpisodeSpec, Study

pytestmark = pytest.mark.slow  # runs RotorPy (one 8 s episode, about 6 s of wall time)

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "quad10d_flight.ipynb"
SPEC = EpisodeSpec(
    stack="rta",
    start=(10.5, 10.0, 2.0),
    horizon=8.0,
    fault=Fault("max_tilt_to_building", 0.5),
    stop_when_visited=False,
)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    study = Study()
    mcap = tmp_path_factory.mktemp("quad") / "flight.mcap"
    res, trace = study.run(SPEC, mcap=mcap)
    return study, res, trace, mcap


def _gid(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


def _state_at(trace, t_ns):
    """The state topic's sample at t_ns, straight from the trace (not through the plot code)."""
    vals = [v for t, n, v in trace.samples if n == STATE_TOPIC and t == t_ns]
    return np.asarray(vals[-1])


def test_episode_switches_both_ways(run):
    _, res, trace, _ = run
    to = [e.data["to"] for e in trace.switches(MODULE)]
    assert "SC" in to and to.count("AC") >= 2, "the figures need take-overs and hand-backs"
    assert res.sc_episodes >= 2


@pytest.mark.parametrize("from_mcap", [False, True])
def test_flight_map_segments_follow_the_modes(run, from_mcap):
    study, _, trace, mcap = run
    fig = flight_map(mcap if from_mcap else trace, study.art)
    ax = fig.axes[0]
    segs = [a for a in ax.get_children() if a.get_gid() in ("AC segment", "SC segment")]
    times = sorted(e.time_ns for e in trace.switches(MODULE))
    later = [t for t in times if t > trace.start_ns]  # a switch at t = 0 only sets the first mode
    assert len(segs) == len(later) + 1
    # each stretch (in drawing order, joined end to start) has the colour of the mode the trace
    # has in force from its first sample on
    t_state = sorted(t for t, n, _ in trace.samples if n == STATE_TOPIC)
    intervals = list(trace.mode_intervals(MODULE))
    k0 = 0
    for ln in segs:
        xy = ln.get_xydata()
        np.testing.assert_allclose(xy[0], _state_at(trace, t_state[k0])[:2])
        mode = next(m for a, b, m in intervals if a <= t_state[k0] < b)
        assert to_hex(ln.get_color()) == to_hex(AC_COLOR if mode == "AC" else SC_COLOR)
        assert ln.get_gid() == f"{mode} segment" and len(xy) >= 2
        k0 += len(xy) - 1
    # the stretches join end to start and cover every state sample once
    n = sum(len(ln.get_xydata()) for ln in segs) - (len(segs) - 1)
    assert n == sum(1 for _, nm, _ in trace.samples if nm == STATE_TOPIC)
    plt.close(fig)


def test_switch_markers_sit_at_the_switch_states(run):
    study, _, trace, _ = run
    fig = flight_map(trace, study.art)
    ax = fig.axes[0]
    drawn = {
        "SC": np.concatenate(
            [
                ln.get_xydata()
                for g in ("switch to SC", "switch to SC (fault)")
                for ln in _gid(ax, g)
            ]
        ),
        "AC": np.concatenate([ln.get_xydata() for ln in _gid(ax, "switch to AC")]),
    }
    for to in ("SC", "AC"):
        want = np.array(
            [_state_at(trace, e.time_ns)[:2] for e in trace.switches(MODULE) if e.data["to"] == to]
        )
        assert drawn[to].shape == want.shape
        np.testing.assert_allclose(drawn[to], want, atol=1e-9)
    plt.close(fig)


def test_buildings_are_the_true_boxes(run):
    study, _, trace, _ = run
    fig = flight_map(trace, study.art, zoom=False)
    ax = fig.axes[0]
    rects = _gid(ax, "building")
    boxes = study.map.boxes
    assert len(rects) == len(boxes) and len(fig.axes) == 1
    got = sorted(
        (r.get_x(), r.get_y(), r.get_x() + r.get_width(), r.get_y() + r.get_height()) for r in rects
    )
    want = sorted((lo[0], lo[1], hi[0], hi[1]) for lo, hi in boxes)
    np.testing.assert_allclose(got, want)
    wp = _gid(ax, "waypoint")[0].get_xydata()
    np.testing.assert_allclose(wp, np.asarray(study.ac_cfg.waypoints)[:, :2])
    plt.close(fig)


def test_tracking_error_is_the_scs_own_and_teb_lines_at_the_scalars(run):
    study, _, trace, mcap = run
    te = reference_error(mcap, study.art)
    assert te.how == "replayed TrackingSC" and te.mismatches == 0
    # the SC's own per-episode statistics (its local state) are what the replay reproduces
    eps = finished_episodes(trace.final_states["quad10d.SC"], trace.end_ns / 1e9)
    assert len(eps) == len(te.episodes())
    mx = te.max_abs()
    assert max(mx[:2]) == pytest.approx(max(e["max_err_xy"] for e in eps), abs=1e-12)
    assert mx[2] == pytest.approx(max(e["max_err_z"] for e in eps), abs=1e-12)
    fig = tracking_error(te, study.art)
    a0, a1 = fig.axes
    assert _gid(a0, "teb_xy")[0].get_ydata()[0] == pytest.approx(study.art.scalars["teb_xy"])
    assert _gid(a1, "teb_z")[0].get_ydata()[0] == pytest.approx(study.art.scalars["teb_z"])
    ey = _gid(a0, "err_y")[0].get_ydata()
    assert np.nanmax(ey) == pytest.approx(mx[1])
    # nothing drawn while the AC is in control, away from the hand-back samples
    assert np.isnan(ey[~te.under_sc]).all() and np.isfinite(ey[te.in_sc]).all()
    plt.close(fig)


def test_reference_topic_is_used_when_recorded(run):
    """A trace that carries the reference topic: the error is state − that topic, not the replay."""
    study, _, trace, _ = run
    from dataclasses import replace

    te = reference_error(trace, study.art)
    ts = np.round(te.times * 1e9).astype(np.int64)
    S = np.array([v for t, n, v in trace.samples if n == STATE_TOPIC])
    ref = S[:, :3] - te.err + 0.25  # a reference 0.25 m off the SC's
    extra = [
        (int(t), REFERENCE_TOPIC, (*r, 0.0, 0.0, 0.0)) for t, r, ok in zip(ts, ref, te.in_sc) if ok
    ]
    tr2 = replace(trace, samples=[*trace.samples, *extra])
    te2 = reference_error(tr2, study.art)
    assert te2.how.startswith("topic")
    np.testing.assert_allclose(te2.err[te.in_sc], te.err[te.in_sc] - 0.25, atol=1e-9)
    assert np.isnan(te2.err[~te.in_sc]).all()


def test_write_figures_writes_two_pngs(run, tmp_path):
    study, _, _, mcap = run
    paths = write_figures(mcap, study.path, tmp_path / "figs", stem="ep", dpi=60)
    assert [p.name for p in paths] == ["ep_flight_map.png", "ep_tracking_error.png"]
    for p in paths:
        img = plt.imread(p)
        assert img.ndim == 3 and min(img.shape[:2]) > 100
        assert img[..., :3].std() > 0.05  # not a blank canvas


def test_mode_runs_count_from_the_path(run):
    _, _, trace, mcap = run
    path = trace_path(mcap, topic=STATE_TOPIC, module=MODULE)
    runs = mode_runs(path)
    assert all(a[2] != b[2] and a[1] == b[0] for a, b in itertools.pairwise(runs))
    assert runs[0][0] == 0 and runs[-1][1] == len(path.times) - 1
    assert sum(m == "SC" for *_, m in runs) == len(
        finished_episodes(trace.final_states["quad10d.SC"], 8.0)
    )


def test_importing_quad_plots_stays_light():
    code = (
        "import sys, hjreach.plot.quad; "
        "bad = [m for m in ('matplotlib', 'rotorpy', 'jax') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_notebook_runs(monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.delenv("HJREACH_QUAD_TRACE", raising=False)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), (
        "commit the notebook with its outputs cleared"
    )
    client = nbclient.NotebookClient(
        nb,
        timeout=120,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    client.execute()  # raises CellExecutionError naming the failing cell
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "SC commands differ" in text and " 0 of " in text
    assert "against TEB_xy" in text
    images = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.get("output_type") == "display_data" and "image/png" in o.get("data", {})
    ]
    assert len(images) == 2
