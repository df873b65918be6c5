"""Figures of the composed patrol stack (`hjreach.studies.patrol`, SOTER Figure 2c, §5.2).

- `patrol_map`: the flight over the city (the quad study's `flight_map`, coloured by the motion
  module's controller, its switches marked) with the battery module's switch points on top (a
  square where it takes over to land, a diamond where it hands back), the landing spot and any
  exit from the battery's φ_safe.
- `charge_plot`: charge against time for several runs (one per battery rule), each with φ_safe's
  floor T_max(h(t)) along its own flight (dashed), the take-over and the touchdown marked.

Both read a `hjreach.rta.Trace` run with topics recorded (`PatrolStudy.run(spec, record=True)`).
matplotlib is imported inside the functions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.plot.quad import EXIT_COLOR, flight_map, recording
from hjreach.plot.trace import TO_AC_COLOR, TO_SC_COLOR

BATTERY_TOPIC = "battery/state"  # = hjreach.studies.patrol.battery.BATTERY_TOPIC
STATE_TOPIC = "quad10d/state"  # = hjreach.studies.quad10d.plant.STATE_TOPIC
PLAN_TOPIC = "battery/plan"  # = hjreach.studies.patrol.stack.SAFE_PLAN_TOPIC
RULE_COLORS = {"paper": "#6a1b9a", "altitude": "#00838f"}


def _series(trace: Any, topic: str) -> tuple[np.ndarray, np.ndarray]:
    rec = recording(trace)
    if topic not in rec.topics:
        raise ConfigError("trace", f"holds no samples of topic {topic!r}", source=rec.source)
    ts, vs = rec.topics[topic]
    return ts / 1e9, vs


def _written(fig: Any, path: str | Path | None, dpi: int) -> Any:
    """The figure, or (with a path) the path it was written to (the figure closed)."""
    import matplotlib.pyplot as plt

    if path is None:
        return fig
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return p


def patrol_map(trace: Any, study: Any, path: str | Path | None = None, *, dpi: int = 130) -> Any:
    """The patrol figure (module docstring); written to `path` when given. Returns the Figure
    (with `path`: the path). Artist gids: those of `flight_map` plus "battery to SC", "battery to
    AC", "landing spot", "battery exit"."""
    from matplotlib.lines import Line2D

    motion_only = replace(
        trace,
        events=[e for e in trace.events if not (e.kind == "violation" and e.source == "battery")],
    )
    fig = flight_map(motion_only, study.art, module="motion", waypoints=study.waypoints, zoom=False)
    ax = fig.axes[0]
    ts, S = _series(trace, STATE_TOPIC)
    ix, iy = study.art.axes.index("p_x"), study.art.axes.index("p_y")

    def at(t: float) -> np.ndarray:
        k = max(int(np.searchsorted(ts, t + 1e-12, side="right")) - 1, 0)
        return S[k, [ix, iy]]

    handles = []
    for to, marker, color in (("SC", "s", TO_SC_COLOR), ("AC", "D", TO_AC_COLOR)):
        pts = np.array(
            [at(e.time) for e in trace.switches("battery") if e.data["to"] == to], float
        ).reshape(-1, 2)
        if len(pts):
            ax.plot(
                *pts.T,
                marker,
                ls="",
                color=color,
                mec="k",
                ms=11,
                zorder=11,
                gid=f"battery to {to}",
            )
            label = "battery takes over (lands)" if to == "SC" else "battery hands back"
            handles.append(Line2D([], [], ls="", marker=marker, color=color, mec="k", label=label))
    _, P = _series(trace, PLAN_TOPIC)
    spots = P[P[:, 3] == 1.0][:, :2]
    if len(spots):
        ax.plot(*spots[-1], "v", color="#ef6c00", mec="k", ms=12, zorder=11, gid="landing spot")
        handles.append(
            Line2D([], [], ls="", marker="v", color="#ef6c00", mec="k", label="landing spot")
        )
    exits = np.array(
        [at(e.time) for e in trace.violations if e.source == "battery"], float
    ).reshape(-1, 2)
    if len(exits):
        ax.plot(*exits.T, "P", ls="", color=EXIT_COLOR, ms=12, zorder=12, gid="battery exit")
        handles.append(
            Line2D([], [], ls="", marker="P", color=EXIT_COLOR, label="left the battery's φ_safe")
        )
    if handles:  # a second legend, keeping flight_map's
        base = ax.get_legend()
        ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9)
        if base is not None:
            ax.add_artist(base)
    _, B = _series(trace, BATTERY_TOPIC)
    ax.set_title(
        ax.get_title() + f"\nbattery {B[0, 0]:.4f} → {B[-1, 0]:.4f}, "
        f"{len(trace.switches('battery'))} battery switches, {len(exits)} battery exits",
        fontsize=10,
    )
    return _written(fig, path, dpi)


def charge_plot(
    traces: Mapping[str, Any], battery_art: Any, path: str | Path | None = None, *, dpi: int = 130
) -> Any:
    """Charge against time for each run in `traces` (label -> Trace), with the floor T_max(h(t)).
    Artist gids: "charge <label>", "floor <label>", "take-over <label>", "touchdown <label>"."""
    import matplotlib.pyplot as plt

    t = battery_art.tables["t_max"]
    hs = np.linspace(t.grid.lo[0], t.grid.hi[0], t.grid.shape[0])
    tm = np.asarray(t.values, float).ravel()
    fig, ax = plt.subplots(figsize=(9.0, 5.0))
    for label, trace in traces.items():
        c = RULE_COLORS.get(label)
        ts, B = _series(trace, BATTERY_TOPIC)
        (ln,) = ax.plot(
            ts, B[:, 0], lw=2.0, color=c, label=f"charge ({label} rule)", gid=f"charge {label}"
        )
        c = ln.get_color()
        ax.plot(
            ts,
            np.interp(B[:, 1], hs, tm),
            ls="--",
            lw=1.2,
            color=c,
            label=f"T_max(h(t)) ({label})",
            gid=f"floor {label}",
        )
        take = [e.time for e in trace.switches("battery") if e.data["to"] == "SC"]
        t_take = (
            take[0] if take else (0.0 if trace.initial_modes.get("battery", "SC") == "SC" else None)
        )
        if t_take is not None:
            k = max(int(np.searchsorted(ts, t_take, side="right")) - 1, 0)
            ax.plot(ts[k], B[k, 0], "o", color=c, mec="k", ms=9, gid=f"take-over {label}")
            ax.annotate(
                f"lands ({t_take:.1f} s)",
                (ts[k], B[k, 0]),
                textcoords="offset points",
                xytext=(6, 6),
                fontsize=8,
            )
        ax.plot(ts[-1], B[-1, 0], "v", color=c, mec="k", ms=9, gid=f"touchdown {label}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("charge b (fraction)")
    ax.set_title(
        "battery charge with each rule; dashed: φ_safe's floor T_max(h) along the flight",
        fontsize=10,
    )
    ax.legend(fontsize=8)
    return _written(fig, path, dpi)
