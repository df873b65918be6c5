"""The sampling planner's figure (`hjreach.studies.patrol.sampling`, SOTER §5.3).

`plan_map`: the patrol figure (`hjreach.plot.patrol.patrol_map`: the flight by controller, switches,
battery marks) with the planner-padded boxes (dotted), every admitted segment (thin, green) and
every plan the segment topic's contract dropped (dashed, red, a cross where the drone was when it
was planned, labelled with the reason). Reads a `hjreach.rta.Trace` run with topics recorded
(`PatrolStudy.run(spec, record=True)` with a sampling planner). matplotlib is imported inside.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hjreach.plot.patrol import _series, _written, patrol_map

SEGMENT_TOPIC = "planner/segment"  # = hjreach.studies.patrol.sampling.SEGMENT_TOPIC
ADMITTED_COLOR, DROPPED_COLOR, PADDING_COLOR = "#2e7d32", "#d50000", "#1565c0"


def unpack(v: np.ndarray) -> tuple[np.ndarray, float]:
    """(vertices (n, 3), speed) of a segment vector ``(n, speed, x0, y0, z0, …)`` (the layout of
    `hjreach.studies.patrol.sampling.pack`; a malformed count is clipped so it can be drawn)."""
    v = np.asarray(v, float).ravel()
    pts = v[2:].reshape(-1, 3)
    n = int(np.clip(np.nan_to_num(v[0], nan=2.0), 2, len(pts)))
    return pts[:n], float(v[1])


def plan_map(trace: Any, study: Any, path: str | Path | None = None, *, dpi: int = 130) -> Any:
    """The figure (module docstring); written to `path` when given. Returns the Figure (with
    `path`: the path). Artist gids: those of `patrol_map` plus "padding", "admitted plan",
    "dropped plan", "dropped at" and "dropped <reason>"."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    from hjreach.rta.trace import DROPPED_PUBLISH

    fig = patrol_map(trace, study)
    ax = fig.axes[0]
    pad = study.padding
    for lo, hi in pad.padded:
        ax.add_patch(
            Rectangle(
                lo[:2],
                *(hi[:2] - lo[:2]),
                fill=False,
                ec=PADDING_COLOR,
                ls=":",
                lw=1.2,
                zorder=3,
                gid="padding",
            )
        )
    _, S = _series(trace, SEGMENT_TOPIC)
    seen: list[np.ndarray] = []
    for v in S:
        if any(np.array_equal(v, u) for u in seen):
            continue
        seen.append(v)
        P, _ = unpack(v)
        ax.plot(
            *P[:, :2].T, "-", color=ADMITTED_COLOR, lw=0.9, alpha=0.8, zorder=4, gid="admitted plan"
        )
    drops = [e for e in trace.of(DROPPED_PUBLISH) if e.data.get("topic") == SEGMENT_TOPIC]
    reasons: dict[str, int] = {}
    for e in drops:
        v = np.asarray(e.data["value"], float)
        why = pad.reason(v) or "malformed"
        reasons[why] = reasons.get(why, 0) + 1
        P, speed = unpack(v)
        ax.plot(*P[:, :2].T, "--", color=DROPPED_COLOR, lw=1.3, zorder=9, gid="dropped plan")
        ax.plot(*P[0, :2], "X", color=DROPPED_COLOR, mec="k", ms=9, zorder=10, gid="dropped at")
        label = why if why != "speed" else f"speed {speed:.2f} m/s"
        ax.annotate(
            label,
            P[0, :2],
            textcoords="offset points",
            xytext=(5, -10),
            fontsize=7,
            color=DROPPED_COLOR,
            gid=f"dropped {why}",
        )
    handles = [
        Line2D([], [], ls=":", color=PADDING_COLOR, label="planner padding"),
        Line2D([], [], color=ADMITTED_COLOR, label="admitted plans"),
        Line2D([], [], ls="--", marker="X", color=DROPPED_COLOR, mec="k", label="dropped plans"),
    ]
    base = ax.get_legend()
    ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)
    if base is not None:  # keep patrol_map's legend
        ax.add_artist(base)
    counts = ", ".join(f"{k} {n}" for k, n in sorted(reasons.items())) or "none"
    ax.set_title(
        ax.get_title() + f"\n{len(seen)} plans admitted, {len(drops)} dropped ({counts})",
        fontsize=10,
    )
    return _written(fig, path, dpi)
