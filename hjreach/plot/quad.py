"""Quadrotor flight figures (SOTER §5.1, Figure 8, on the RotorPy study `hjreach.studies.quad10d`).

- `flight_map`: the drone's path over the city map in the (x, y) plane: the map's true boxes as
  filled rectangles (their TEB-inflated boxes, φ_safe's obstacles, dashed), the waypoints, the path
  coloured by the controller in control (one line per AC or SC stretch), the DM's switch points
  (red dot: → SC on TTF2D, purple cross: → SC for another reason, green triangle: → AC), φ_safe
  exits of the module and collisions of the plant.
- `tracking_error`: |p − p_ref| per horizontal axis and vertically during the SC's episodes, with
  the artifact's TEBs (scalars teb_xy, teb_z) as lines: a flight above a line is a bug of the fit
  or of the bound (issue 12).
- `write_figures`: both as PNG files, for the study's one command.

The source is a `hjreach.rta.Trace` run with topics recorded (`Study.run(spec, mcap=...)` records
them) or the MCAP file it was written to. The SC's reference p_ref is its local state, which no
topic carries today: `reference_error` uses the topic `REFERENCE_TOPIC` when the trace has it
(p_ref, v_ref of the controller in control) and otherwise replays `TrackingSC` on the recorded
state, attitude and applied-command topics. The SC is deterministic in those inputs and the MCAP
floats round-trip exactly, so the replay is the SC's own reference; it is checked against the
recorded commands of every SC step (`TrackingError.mismatches`).

matplotlib is imported inside the functions; the quad study's modules used here import no RotorPy.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.plot.trace import (
    AC_COLOR,
    FAULT_COLOR,
    SC_COLOR,
    TO_AC_COLOR,
    TO_SC_COLOR,
    TracePath,
    _modes,
    trace_path,
)

MODULE = "quad10d"  # the study's RTA module (hjreach.studies.quad10d.scenario.MODULE)
REFERENCE_TOPIC = "quad10d/reference"  # (p_ref, v_ref) of the controller in control, if published
BUILDING_COLOR = "#5f5f5f"
INFLATED_COLOR = "#c62828"
COLLISION_COLOR = "#000000"
EXIT_COLOR = "#c51162"
ERR_COLORS = ("#1565c0", "#2e7d32", "#6d4c41")  # |x − x_ref|, |y − y_ref|, |z − z_ref|


# ----------------------------------------------------------------------------- reading a run
@dataclass(frozen=True)
class Recording:
    """All recorded topics of a run by name: (times [ns] (N,), values (N, d)); violation events."""

    topics: Mapping[str, tuple[np.ndarray, np.ndarray]]
    violations: tuple[tuple[float, str], ...]  # (time [s], source): module exits, plant collisions
    source: str

    def at(self, name: str, t_ns: int) -> np.ndarray:
        """The value of topic `name` in force at t_ns (its last sample at or before t_ns)."""
        ts, vs = self.topics[name]
        k = int(np.searchsorted(ts, t_ns, side="right")) - 1
        return vs[max(k, 0)]


def _rows(samples: Sequence[tuple[int, str, Sequence[float]]]) -> dict:
    by: dict[str, dict[int, tuple]] = {}
    for t_ns, name, value in samples:  # the last sample at one instant wins (the value in force)
        by.setdefault(name, {})[int(t_ns)] = tuple(value)
    out = {}
    for name, rows in by.items():
        ts = np.array(sorted(rows), dtype=np.int64)
        out[name] = (ts, np.array([rows[t] for t in ts], dtype=np.float64))
    return out


def recording(source: Any) -> Recording:
    """Every topic sample and violation of a Trace or an MCAP file (ConfigError names the field)."""
    from hjreach.rta.trace import Trace

    if isinstance(source, Recording):
        return source
    if isinstance(source, Trace):
        if not source.samples:
            raise ConfigError(
                "trace", "holds no topic samples: run with record_topics=True", source="<trace>"
            )
        viol = tuple((e.time, e.source) for e in source.violations)
        return Recording(_rows(source.samples), viol, "<trace>")
    if not isinstance(source, (str, Path)) or not Path(source).is_file():
        raise ConfigError("trace", f"expected a Trace or an MCAP file, got {source!r}")
    from mcap.reader import make_reader

    samples, viol = [], []
    try:
        with Path(source).open("rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages():
                if channel.topic.startswith("/topics/"):
                    value = json.loads(message.data)["value"]
                    samples.append((message.log_time, channel.topic[len("/topics/") :], value))
                elif channel.topic == "/rta/violation":
                    e = json.loads(message.data)
                    viol.append((int(e["time_ns"]) / 1e9, str(e["source"])))
    except Exception as exc:  # noqa: BLE001  (mcap raises its own errors on a damaged file)
        raise ConfigError(
            "trace",
            f"not a readable hjreach MCAP trace ({type(exc).__name__}: {exc})",
            source=source,
        ) from None
    if not samples:
        raise ConfigError("trace", "holds no /topics/<name> channels", source=source)
    return Recording(_rows(samples), tuple(viol), str(source))


def _state_path(source: Any, module: str) -> TracePath:
    from hjreach.studies.quad10d.plant import STATE_TOPIC

    return trace_path(source, topic=STATE_TOPIC, module=module)


def mode_runs(path: TracePath) -> list[tuple[int, int, str]]:
    """Maximal stretches (first sample, last sample, "AC"|"SC") of one controller in control.

    Segment k (sample k to k+1) is under the mode in force at sample k; a stretch ends at the first
    sample of the next one, so the drawn lines join. A run has 1 + (switches after its first
    sample) stretches; a switch at the first sample only sets the first stretch's mode.
    """
    n = len(path.times)
    if n < 2:
        return []
    runs, k0 = [], 0
    for k in range(1, n - 1):
        if path.in_ac[k] != path.in_ac[k0]:
            runs.append((k0, k, "AC" if path.in_ac[k0] else "SC"))
            k0 = k
    runs.append((k0, n - 1, "AC" if path.in_ac[k0] else "SC"))
    return runs


def _loaded(art: Any) -> Any:
    from hjreach.plot.regions import _loaded as load

    return load(art)


def _default_waypoints(meta: Mapping[str, Any]) -> tuple[tuple[float, float, float], ...]:
    wps = meta.get("map", {}).get("waypoints")
    if wps:
        return tuple(tuple(float(v) for v in w) for w in wps)
    from hjreach.studies.quad10d.ac import DEFAULT_WAYPOINTS

    return tuple(DEFAULT_WAYPOINTS)


# ----------------------------------------------------------------------------- the flight map
_SWITCH_STYLES = {
    "switch to SC": ("o", TO_SC_COLOR, 8),
    "switch to SC (fault)": ("X", FAULT_COLOR, 9),
    "switch to AC": ("^", TO_AC_COLOR, 9),
}
_EVENT_STYLES = {"phi_safe exit": ("D", EXIT_COLOR), "collision": ("X", COLLISION_COLOR)}


def _draw_map(ax: Any, meta: Mapping[str, Any], wps: np.ndarray, inflated: bool, tag: str) -> None:
    from matplotlib.patches import Rectangle

    wmap = meta["map"]
    b = wmap.get("bounds")
    if isinstance(b, Mapping):
        lo, hi = b["min"], b["max"]
        ax.add_patch(
            Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, ec="#424242")
        )
    for ob in wmap["obstacles"]:
        lo, hi = ob["min"], ob["max"]
        r = Rectangle(
            (lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fc=BUILDING_COLOR, ec="k", zorder=3
        )
        r.set_gid("building" + tag)
        ax.add_patch(r)
        ax.text(
            (lo[0] + hi[0]) / 2,
            (lo[1] + hi[1]) / 2,
            f"{ob.get('name', '')}\n{hi[2]:g} m",
            ha="center",
            va="center",
            color="white",
            fontsize=8,
            zorder=4,
            clip_on=True,
        )
    for ob in meta.get("phi_safe_inflated_obstacles", []) if inflated else []:
        lo, hi = ob["min"], ob["max"]
        r = Rectangle(
            (lo[0], lo[1]),
            hi[0] - lo[0],
            hi[1] - lo[1],
            fill=False,
            ec=INFLATED_COLOR,
            ls="--",
            lw=1.0,
            zorder=3,
        )
        r.set_gid("inflated" + tag)
        ax.add_patch(r)
    (wl,) = ax.plot(wps[:, 0], wps[:, 1], "*", color="#f9a825", mec="k", ms=16, zorder=7)
    wl.set_gid("waypoint" + tag)
    for k, w in enumerate(wps):
        ax.annotate(
            f"g{k + 1}",
            (w[0], w[1]),
            textcoords="offset points",
            xytext=(8, 6),
            zorder=7,
            annotation_clip=True,
        )


def _draw_flight(
    ax: Any, path: TracePath, marks: Mapping[str, np.ndarray], ix: int, iy: int, tag: str
) -> None:
    P = path.states[:, [ix, iy]]
    for k0, k1, mode in mode_runs(path):
        (ln,) = ax.plot(
            P[k0 : k1 + 1, 0],
            P[k0 : k1 + 1, 1],
            "-",
            color=AC_COLOR if mode == "AC" else SC_COLOR,
            lw=2.2,
            solid_capstyle="round",
            zorder=6,
        )
        ln.set_gid(f"{mode} segment{tag}")
    ax.plot(*P[0], "s", color="k", ms=7, zorder=8)
    for key, Q in marks.items():
        if key in _SWITCH_STYLES:
            m, c, ms = _SWITCH_STYLES[key]
            (ln,) = ax.plot(Q[:, 0], Q[:, 1], m, ls="", color=c, mec="white", ms=ms, zorder=9)
        else:
            m, c = _EVENT_STYLES[key]
            (ln,) = ax.plot(Q[:, 0], Q[:, 1], m, ls="", mfc="none", mec=c, mew=2, ms=12, zorder=10)
        ln.set_gid(key + tag)


def _marks(path: TracePath, rec: Recording, module: str, ix: int, iy: int) -> dict:
    """Points (x, y) per marker kind: switches at the DM state they were decided on (else the state
    sample in force), φ_safe exits of the module and plant collisions at the state sample."""
    out: dict[str, list] = {}
    for s in path.switches:
        pt = _at_time(path, s.time)[[ix, iy]] if s.state is None else np.take(s.state, [ix, iy])
        key = "switch to AC" if s.to == "AC" else "switch to SC"
        if s.to == "SC" and s.reason not in ("ttf2d", ""):
            key = "switch to SC (fault)"
        out.setdefault(key, []).append(pt)
    for t, src in rec.violations:
        key = "phi_safe exit" if src == module else "collision"
        out.setdefault(key, []).append(_at_time(path, t)[[ix, iy]])
    return {k: np.asarray(v, float).reshape(-1, 2) for k, v in out.items()}


def flight_map(
    source: Any,
    art: Any,
    ax: Any = None,
    *,
    module: str = MODULE,
    waypoints: Sequence[Sequence[float]] | None = None,
    inflated: bool = True,
    zoom: bool | None = None,
    title: str | None = None,
) -> Any:
    """Figure 8: the path over the map's true boxes (x, y), by controller, switches marked.

    art: the artifact (path or loaded) the DM ran with: its meta "map" gives the boxes and bounds,
    its `state_axes` name the state topic's components. waypoints default to the map's, else the
    AC's default loop. zoom: add a second panel on the path's neighbourhood (default: when the path
    spans under a third of the map and no `ax` is given). The map is `fig.axes[0]`; its artists carry
    gids for tests: "building", "inflated", "waypoint", "AC segment", "SC segment", "switch to SC",
    "switch to SC (fault)", "switch to AC", "phi_safe exit", "collision" (the zoom panel's end in
    " (zoom)"). Returns the Figure.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    la = _loaded(art)
    meta = la.artifact.meta
    wmap = meta.get("map")
    if not isinstance(wmap, Mapping) or "obstacles" not in wmap or "bounds" not in wmap:
        raise ConfigError("art", "the artifact's meta has no 'map' with bounds and obstacles")
    path = _state_path(source, module)
    rec = recording(source)
    axes = list(la.axes)
    ix, iy = axes.index("p_x"), axes.index("p_y")
    wps = np.asarray(waypoints if waypoints is not None else _default_waypoints(meta), float)
    lo, hi = np.asarray(wmap["bounds"]["min"], float), np.asarray(wmap["bounds"]["max"], float)
    P = path.states[:, [ix, iy]]
    span = float(np.max(P.max(axis=0) - P.min(axis=0))) if len(P) else 0.0
    if zoom is None:
        zoom = ax is None and span < float(np.max(hi[:2] - lo[:2])) / 3
    if ax is None:
        fig, axs = plt.subplots(1, 2 if zoom else 1, figsize=(14.0 if zoom else 7.4, 7.4))
        ax = axs[0] if zoom else axs
        zax = axs[1] if zoom else None
    else:
        zax = None
    fig = ax.figure
    marks = _marks(path, rec, module, ix, iy)

    _draw_map(ax, meta, wps, inflated, "")
    _draw_flight(ax, path, marks, ix, iy, "")
    ax.annotate("start", P[0], textcoords="offset points", xytext=(6, -12), fontsize=9)
    ax.set_xlim(lo[0] - 0.5, hi[0] + 0.5)
    ax.set_ylim(lo[1] - 0.5, hi[1] + 0.5)
    if zax is not None:
        c, half = (P.max(axis=0) + P.min(axis=0)) / 2, max(span / 2 * 1.25, 1.0)
        _draw_map(zax, meta, wps, inflated, " (zoom)")
        _draw_flight(zax, path, marks, ix, iy, " (zoom)")
        zax.annotate("start", P[0], textcoords="offset points", xytext=(6, -12), fontsize=9)
        zax.set_xlim(c[0] - half, c[0] + half)
        zax.set_ylim(c[1] - half, c[1] + half)
        zax.set_aspect("equal")
        zax.set_xlabel("x [m]")
        zax.set_title(f"zoom: {2 * half:.1f} m × {2 * half:.1f} m around the path", fontsize=10)
        ax.add_patch(
            Rectangle(c - half, 2 * half, 2 * half, fill=False, ec="k", ls=":", lw=1.2, zorder=5)
        )

    handles = [
        Patch(fc=BUILDING_COLOR, ec="k", label="building (true box)"),
        Line2D([], [], color=AC_COLOR, lw=2.2, label="AC in control"),
        Line2D([], [], color=SC_COLOR, lw=2.2, label="SC in control"),
        Line2D([], [], ls="", marker="*", color="#f9a825", mec="k", ms=12, label="waypoint"),
    ]
    if inflated and meta.get("phi_safe_inflated_obstacles"):
        handles.insert(1, Patch(fill=False, ec=INFLATED_COLOR, ls="--", label="inflated by TEB"))
    for key in marks:
        if key in _SWITCH_STYLES:
            m, c, _ms = _SWITCH_STYLES[key]
            handles.append(Line2D([], [], ls="", marker=m, color=c, mec="white", ms=8, label=key))
        else:
            m, c = _EVENT_STYLES[key]
            lab = "left φ_safe" if key == "phi_safe exit" else "collision (true boxes)"
            handles.append(
                Line2D([], [], ls="", marker=m, mfc="none", mec=c, mew=2, ms=9, label=lab)
            )
    if zax is not None:
        fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8)
        fig.subplots_adjust(bottom=0.16, wspace=0.12)
    else:
        ax.legend(
            handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    dur = float(path.times[-1] - path.times[0]) if len(path.times) else 0.0
    n_exit = len(marks.get("phi_safe exit", ()))
    n_coll = len(marks.get("collision", ()))
    if title is None:
        title = (
            f"{dur:.1f} s of flight, AC in control {path.time_in_ac() / dur:.0%} of it, "
            f"{len(path.switches)} switches, {n_exit} φ_safe exits, {n_coll} collisions"
            if dur > 0
            else "flight"
        )
    ax.set_title(title, fontsize=10)
    return fig


def _at_time(path: TracePath, t: float) -> np.ndarray:
    """The state sample in force at time t (the last at or before it)."""
    k = int(np.searchsorted(path.times, t + 1e-12, side="right")) - 1
    return path.states[max(k, 0)]


# ----------------------------------------------------------------------------- tracking error
@dataclass(frozen=True)
class TrackingError:
    """p − p_ref at every SC step of a run (NaN where no reference is known), and the TEBs.

    in_sc[k]: the SC is in control from times[k] on. how: where p_ref came from. mismatches: SC
    steps whose replayed command differs from the recorded one (0 when the replay is the SC's own
    reference; always 0 when p_ref came from a topic).
    """

    times: np.ndarray  # (N,) s
    err: np.ndarray  # (N, 3) m, p − p_ref
    in_sc: np.ndarray  # (N,) bool
    teb_xy: float
    teb_z: float
    how: str
    mismatches: int

    def episodes(self) -> list[tuple[float, float]]:
        """(start, end) [s] of each stretch with the SC in control."""
        out, t0 = [], None
        for k, s in enumerate(self.in_sc):
            if s and t0 is None:
                t0 = float(self.times[k])
            elif not s and t0 is not None:
                out.append((t0, float(self.times[k])))
                t0 = None
        if t0 is not None:
            out.append((t0, float(self.times[-1])))
        return out

    @property
    def under_sc(self) -> np.ndarray:
        """(N,) bool: samples reached under the SC's command (in_sc at k or at k − 1), so the
        sample at a hand-back, the last state the SC's command produced, counts."""
        return self.in_sc | np.r_[False, self.in_sc[:-1]]

    def max_abs(self) -> tuple[float, float, float]:
        """Largest |p − p_ref| per axis (x, y, z) over `under_sc` (0 without any)."""
        e = np.abs(self.err[self.under_sc])
        e = e[np.isfinite(e).all(axis=1)]
        return tuple(float(v) for v in e.max(axis=0)) if e.size else (0.0, 0.0, 0.0)


def reference_error(
    source: Any, art: Any, *, module: str = MODULE, sc: Any = None, box: Any = None
) -> TrackingError:
    """p − p_ref over the run: from `REFERENCE_TOPIC` if recorded, else by replaying the SC.

    sc, box: the `SCConfig` and command set the run's SC had (default, as `Study` builds the RTA
    stack: `SCConfig(period=art.sc_period)` and the artifact's SC command set, else its input set).
    A replay that differs from the run shows as `mismatches` > 0.
    """
    from hjreach.studies.quad10d.plant import APPLIED_TOPIC, ATTITUDE_TOPIC, STATE_TOPIC

    la = _loaded(art)
    rec = recording(source)
    path = _state_path(source, module)
    ip = [list(la.axes).index(a) for a in ("p_x", "p_y", "p_z")]
    teb_xy, teb_z = float(la.scalars["teb_xy"]), float(la.scalars["teb_z"])
    ts, S = rec.topics[STATE_TOPIC]
    times = ts / 1e9
    in_sc = ~_modes(times, path.switches)
    err = np.full((len(ts), 3), np.nan)
    if REFERENCE_TOPIC in rec.topics:
        rt, R = rec.topics[REFERENCE_TOPIC]
        k = np.searchsorted(ts, rt)
        ok = (k < len(ts)) & (ts[np.minimum(k, len(ts) - 1)] == rt)
        err[k[ok]] = S[k[ok]][:, ip] - R[ok][:, :3]
        return TrackingError(
            times, err, in_sc, teb_xy, teb_z, f"topic {REFERENCE_TOPIC!r}", mismatches=0
        )

    from hjreach.studies.quad10d.sc import SCConfig, TrackingSC

    missing = [t for t in (ATTITUDE_TOPIC, APPLIED_TOPIC) if t not in rec.topics]
    if missing:
        raise ConfigError(
            "trace", f"cannot replay the SC: no samples of {missing}", source=rec.source
        )
    cfg = sc if sc is not None else SCConfig(period=la.sc_period)
    if box is None:
        box = getattr(la, "sc_input_set", None) or la.input_set
    body = TrackingSC(
        la,
        cfg,
        box,
        state_topic=STATE_TOPIC,
        attitude_topic=ATTITUDE_TOPIC,
        applied_topic=APPLIED_TOPIC,
        cmd_topic=la.input_topic,
    )
    period_ns = round(cfg.period * 1e9)
    cmd = rec.topics.get(la.input_topic)
    st, mismatches = body.init(), 0
    for k, t in enumerate(ts):
        if t % period_ns:  # the SC steps on its period's grid only
            continue
        inputs = {
            STATE_TOPIC: S[k],
            ATTITUDE_TOPIC: rec.at(ATTITUDE_TOPIC, t),
            APPLIED_TOPIC: rec.at(APPLIED_TOPIC, t),
        }
        st, out = body.step(st, inputs)
        err[k] = S[k][ip] - st["p_ref"]
        if in_sc[k] and cmd is not None:
            j = int(np.searchsorted(cmd[0], t))
            recorded = cmd[1][j] if j < len(cmd[0]) and cmd[0][j] == t else None
            if recorded is None or not np.array_equal(recorded, out[la.input_topic]):
                mismatches += 1
    return TrackingError(times, err, in_sc, teb_xy, teb_z, "replayed TrackingSC", mismatches)


def tracking_error(
    source: Any,
    art: Any,
    axs: Any = None,
    *,
    module: str = MODULE,
    sc: Any = None,
    box: Any = None,
) -> Any:
    """|p − p_ref| per axis during the SC's episodes against the TEBs (two panels: x, y; z).

    source: a Trace, an MCAP file or a `TrackingError`; axs: two Axes (default: a new figure).
    Artists carry gids: "err_x", "err_y", "err_z", "teb_xy", "teb_z", "sc episode". Returns the
    Figure.
    """
    import matplotlib.pyplot as plt

    te = (
        source
        if isinstance(source, TrackingError)
        else reference_error(source, art, module=module, sc=sc, box=box)
    )
    if axs is None:
        fig, axs = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True)
    fig = axs[0].figure
    shown = np.where(te.under_sc[:, None], np.abs(te.err), np.nan)
    mx = te.max_abs()
    for ax, cols, teb, name in ((axs[0], (0, 1), te.teb_xy, "xy"), (axs[1], (2,), te.teb_z, "z")):
        for t0, t1 in te.episodes():
            ax.axvspan(t0, t1, color=SC_COLOR, alpha=0.10, lw=0, gid="sc episode")
        for c in cols:
            a = "xyz"[c]
            ax.plot(
                te.times,
                shown[:, c],
                color=ERR_COLORS[c],
                lw=1.4,
                label=f"|{a} − {a}_ref| (max {mx[c]:.3f} m)",
                gid=f"err_{a}",
            )
        ax.axhline(
            teb,
            color=INFLATED_COLOR,
            ls="--",
            lw=1.4,
            label=f"TEB_{name} = {teb:.3f} m",
            gid=f"teb_{name}",
        )
        ax.set_ylim(0, 1.15 * max(teb, *(mx[c] for c in cols)))
        ax.set_ylabel("tracking error [m]")
        ax.legend(loc="upper right", fontsize=8)
    axs[1].set_xlabel("t [s]   (shaded: SC in control)")
    chk = "" if te.how.startswith("topic") else f", {te.mismatches} command mismatches"
    axs[0].set_title(
        f"tracking error during {len(te.episodes())} SC episodes (p_ref: {te.how}{chk})",
        fontsize=10,
    )
    if te.times.size:
        axs[1].set_xlim(te.times[0], te.times[-1])
    return fig


def write_figures(
    source: Any,
    art: Any,
    out_dir: str | Path,
    *,
    stem: str = "quad10d",
    dpi: int = 130,
    module: str = MODULE,
    waypoints: Sequence[Sequence[float]] | None = None,
    sc: Any = None,
    box: Any = None,
) -> list[Path]:
    """Write `<stem>_flight_map.png` and `<stem>_tracking_error.png` under out_dir (created)."""
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in (
        ("flight_map", lambda: flight_map(source, art, module=module, waypoints=waypoints)),
        ("tracking_error", lambda: tracking_error(source, art, module=module, sc=sc, box=box)),
    ):
        f = fig()
        p = out / f"{stem}_{name}.png"
        f.savefig(p, dpi=dpi, bbox_inches="tight")
        plt.close(f)
        paths.append(p)
    return paths


__all__ = [
    "MODULE",
    "REFERENCE_TOPIC",
    "Recording",
    "TrackingError",
    "flight_map",
    "mode_runs",
    "recording",
    "reference_error",
    "tracking_error",
    "write_figures",
]
