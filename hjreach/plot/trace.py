"""Trajectory overlays from a run trace: AC and SC segments in different colours, switches marked.

The source is a `hjreach.rta.Trace` in memory (run with `record_topics=True`, so that it holds the
state topic's samples) or an MCAP file written by `Trace.to_mcap` (channels `/topics/<name>` for
topic values and `/rta/switch` for switches; `hjreach.rta.mcap_export`). The mode on the segment
from sample k to sample k+1 is the mode in force at sample k after every switch at or before its
time (every module starts in SC), so the segment drawn after a switch point has the new colour.
Switch points are drawn at the DM state recorded with the switch (the artifact's `state_axes`
order), marked as in the paper's Figures 8a and 11: a red dot where the DM takes over on TTF2D
(→ SC), a green triangle where it hands back (→ AC), and a purple cross where the SC took over
for another reason (a contained AC fault, a DM deadline miss, a non-finite state).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError

AC_COLOR = "#1f4e9c"  # dark blue: the advanced controller in control
SC_COLOR = "#e65100"  # dark orange: the safe controller in control
TO_SC_COLOR = "#d50000"  # switch AC -> SC
TO_AC_COLOR = "#00a040"  # switch SC -> AC
FAULT_COLOR = "#6a1b9a"  # switch AC -> SC for another reason than TTF2D (a contained fault, ...)
PLAIN_COLOR = "#212121"  # a run without an RTA module (e.g. the AC alone): no mode to show


@dataclass(frozen=True)
class Switch:
    """One mode switch of the module: time [s], new mode, reason, DM state (may be None)."""

    time: float
    to: str
    reason: str
    state: tuple[float, ...] | None


@dataclass(frozen=True)
class TracePath:
    """A module's trajectory: samples of the state topic with the mode in force at each.

    module is None for a run without an RTA module (the AC or SC alone as plain nodes): in_ac is
    then all False and the overlay draws the path in PLAIN_COLOR.
    """

    module: str | None
    topic: str
    times: np.ndarray  # (N,) seconds
    states: np.ndarray  # (N, d)
    in_ac: np.ndarray  # (N,) bool: mode in force from sample k on
    switches: tuple[Switch, ...]
    source: str

    def time_in_ac(self) -> float:
        """Seconds between samples spent under the AC (segment k counted with in_ac[k])."""
        dt = np.diff(self.times)
        return float(dt[self.in_ac[:-1]].sum()) if dt.size else 0.0


def _modes(times: np.ndarray, switches: Sequence[Switch]) -> np.ndarray:
    in_ac = np.zeros(times.shape, dtype=bool)
    sw = sorted(switches, key=lambda s: s.time)
    mode, j = "SC", 0
    for k, t in enumerate(times):
        while j < len(sw) and sw[j].time <= t + 1e-12:
            mode = sw[j].to
            j += 1
        in_ac[k] = mode == "AC"
    return in_ac


def _pick(
    names: Sequence[str], want: str | None, what: str, source: str, prefer: Sequence[str] = ()
) -> str:
    names = sorted(set(names))
    if want is not None:
        if want not in names:
            raise ConfigError(
                what, f"no {what} {want!r} in the trace; it has {names}", source=source
            )
        return want
    for p in prefer:
        hits = [n for n in names if n.lower() == p]
        if hits:
            return hits[0]
    if len(names) == 1:
        return names[0]
    raise ConfigError(
        what, f"the trace has {len(names)} {what}s {names}; name the one to plot", source=source
    )


def _from_trace(trace: Any, topic: str | None, module: str | None) -> TracePath:
    src = "<trace>"
    samples: dict[str, list[tuple[int, tuple]]] = {}
    for t_ns, name, value in trace.samples:
        samples.setdefault(name, []).append((int(t_ns), tuple(value)))
    if not samples:
        raise ConfigError(
            "trace", "holds no topic samples: run the executor with record_topics=True", source=src
        )
    modules = list(trace.modules) or sorted({e.source for e in trace.switches()})
    mod = _pick(modules, module, "module", src) if modules or module is not None else None
    multi = [n for n, rows in samples.items() if len(rows[0][1]) >= 2]
    top = _pick(
        list(samples) if topic is not None else (multi or list(samples)),
        topic,
        "topic",
        src,
        ("state",),
    )
    rows = samples[top]
    sw = tuple(
        Switch(e.time, str(e.data.get("to")), str(e.data.get("reason", "")), e.state)
        for e in (trace.switches(mod) if mod is not None else [])
    )
    return _build(mod, top, rows, sw, src)


def _from_mcap(path: Path, topic: str | None, module: str | None) -> TracePath:
    try:
        from mcap.reader import make_reader
    except ImportError as exc:  # pragma: no cover - mcap is a declared dependency
        raise ImportError("reading MCAP needs the 'mcap' package: pip install mcap") from exc
    src = str(path)
    samples: dict[str, list[tuple[int, tuple]]] = {}
    switches: list[dict] = []
    modules: set[str] = set()
    try:
        with path.open("rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages():
                t = channel.topic
                if t.startswith("/topics/"):
                    v = json.loads(message.data)["value"]
                    samples.setdefault(t[len("/topics/") :], []).append(
                        (int(message.log_time), tuple(v))
                    )
                elif t == "/rta/switch":
                    switches.append(json.loads(message.data))
                elif t.startswith("/rta/mode/"):
                    modules.add(t[len("/rta/mode/") :])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            "trace", f"not a readable hjreach MCAP trace ({type(exc).__name__}: {exc})", source=src
        ) from None
    except Exception as exc:  # noqa: BLE001  (mcap raises its own errors on a damaged file)
        raise ConfigError(
            "trace", f"not a readable MCAP file ({type(exc).__name__}: {exc})", source=src
        ) from None
    if not samples:
        raise ConfigError(
            "trace",
            "holds no /topics/<name> channels: record the run with record_topics=True",
            source=src,
        )
    modules |= {str(e.get("source")) for e in switches}
    mod = _pick(sorted(modules), module, "module", src) if modules or module is not None else None
    multi = [n for n, rows in samples.items() if len(rows[0][1]) >= 2]
    top = _pick(
        list(samples) if topic is not None else (multi or list(samples)),
        topic,
        "topic",
        src,
        ("state",),
    )

    def state(e: dict) -> tuple[float, ...] | None:
        s = e.get("state")
        if s is None:
            return None
        return tuple(float(v) for v in s)  # "nan"/"inf" strings parse with float()

    sw = tuple(
        Switch(
            int(e["time_ns"]) / 1e9,
            str(e["data"].get("to")),
            str(e["data"].get("reason", "")),
            state(e),
        )
        for e in switches
        if e.get("source") == mod
    )
    return _build(mod, top, samples[top], sw, src)


def _build(
    mod: str, top: str, rows: list[tuple[int, tuple]], sw: tuple[Switch, ...], src: str
) -> TracePath:
    rows = sorted(rows, key=lambda r: r[0])
    dims = {len(v) for _, v in rows}
    if len(dims) != 1:
        raise ConfigError(
            "topic", f"{top!r} changes length along the run ({sorted(dims)})", source=src
        )
    times = np.array([t for t, _ in rows], dtype=np.float64) / 1e9
    states = np.array([v for _, v in rows], dtype=np.float64)
    return TracePath(mod, top, times, states, _modes(times, sw), sw, src)


def trace_path(source: Any, *, topic: str | None = None, module: str | None = None) -> TracePath:
    """The trajectory of one RTA module from a Trace or an MCAP file path.

    topic: the state topic (default: one named "state", else the only vector topic); module: the
    RTA module whose mode colours the path (default: the only one). ConfigError names the field.
    """
    from hjreach.rta.trace import Trace

    if isinstance(source, TracePath):
        return source
    if isinstance(source, Trace):
        return _from_trace(source, topic, module)
    if isinstance(source, (str, Path)):
        p = Path(source)
        if not p.is_file():
            raise ConfigError("trace", "no such file", source=p)
        return _from_mcap(p, topic, module)
    raise ConfigError("trace", f"expected a Trace or an MCAP path, got {type(source).__name__}")


def _columns(path: TracePath, axes: Sequence[str], names: Sequence[str] | None) -> tuple[int, int]:
    d = path.states.shape[1]
    if names is None:
        raise ConfigError(
            "names", f"name the {d} components of topic {path.topic!r} to plot by axis"
        )
    names = list(names)
    if len(names) != d:
        raise ConfigError(
            "names",
            f"topic {path.topic!r} has {d} components but {len(names)} names {names} were given",
            source=path.source,
        )
    out = []
    for a in axes:
        if a not in names:
            raise ConfigError(
                "axes", f"axis {a!r} is not a component of topic {path.topic!r} {names}"
            )
        out.append(names.index(a))
    return out[0], out[1]


def trace_handles(
    linewidth: float = 2.2, *, plain: bool = False, faults: Sequence[str] = ()
) -> list[Any]:
    """Legend entries for the overlay: AC and SC segments, switches to SC and to AC (plain: a
    run without an RTA module; faults: reasons of switches to SC other than TTF2D)."""
    from matplotlib.lines import Line2D

    if plain:
        return [Line2D([], [], color=PLAIN_COLOR, lw=linewidth, label="trajectory (no RTA module)")]
    return [
        Line2D([], [], color=AC_COLOR, lw=linewidth, label="trajectory, AC in control"),
        Line2D([], [], color=SC_COLOR, lw=linewidth, label="trajectory, SC in control"),
        Line2D([], [], ls="", marker="o", color=TO_SC_COLOR, mec="white", label="switch → SC"),
        Line2D([], [], ls="", marker="^", color=TO_AC_COLOR, mec="white", label="switch → AC"),
    ] + (
        [
            Line2D(
                [],
                [],
                ls="",
                marker="X",
                color=FAULT_COLOR,
                mec="white",
                label=f"switch → SC: {', '.join(sorted(set(faults)))}",
            )
        ]
        if faults
        else []
    )


def overlay_trace(
    ax: Any,
    source: Any,
    axes: Sequence[str],
    names: Sequence[str] | None,
    *,
    topic: str | None = None,
    module: str | None = None,
    state_names: Sequence[str] | None = None,
    linewidth: float = 2.2,
    legend: bool = True,
) -> TracePath:
    """Draw the trajectory on `ax` over the two named `axes`.

    names: the components of the state topic, in order (e.g. the artifact's `state_axes`);
    state_names: the components of the DM state recorded with each switch (default: `names`).
    Segments are coloured AC_COLOR / SC_COLOR, drawn without antialiasing; switches are marked.
    """
    from matplotlib.collections import LineCollection

    path = trace_path(source, topic=topic, module=module)
    i, j = _columns(path, axes, names)
    P = path.states[:, [i, j]]
    if len(P) >= 2:
        segs = np.stack([P[:-1], P[1:]], axis=1)
        colors = (
            [AC_COLOR if a else SC_COLOR for a in path.in_ac[:-1]]
            if path.module is not None
            else [PLAIN_COLOR] * (len(P) - 1)
        )
        ax.add_collection(
            LineCollection(
                segs,
                colors=colors,
                linewidths=linewidth,
                antialiaseds=False,
                capstyle="round",
                zorder=6,
            )
        )
    ax.plot(*P[0], "s", color="k", ms=7, zorder=8)
    ax.annotate("start", P[0], textcoords="offset points", xytext=(6, 6), fontsize=9, zorder=8)
    ax.plot(*P[-1], "X", color="k", ms=8, zorder=8)
    snames = list(state_names) if state_names is not None else list(names or [])
    for s in path.switches:
        if s.state is not None and all(a in snames for a in axes) and len(s.state) == len(snames):
            pt = (s.state[snames.index(axes[0])], s.state[snames.index(axes[1])])
        else:  # no recorded DM state: the sample at the switch time
            k = int(np.clip(np.searchsorted(path.times, s.time - 1e-12), 0, len(P) - 1))
            pt = tuple(P[k])
        if s.to == "SC" and s.reason not in ("ttf2d", ""):
            ax.plot(*pt, "X", color=FAULT_COLOR, ms=8, mec="white", mew=0.8, zorder=9)
        elif s.to == "SC":
            ax.plot(*pt, "o", color=TO_SC_COLOR, ms=8, mec="white", mew=1.0, zorder=9)
        else:
            ax.plot(*pt, "^", color=TO_AC_COLOR, ms=9, mec="white", mew=1.0, zorder=9)
    if legend:  # replaces any legend on ax (plot_trace merges it with the regions' legend)
        ax.legend(
            handles=trace_handles(linewidth, plain=path.module is None, faults=_faults(path)),
            loc="best",
            fontsize=8,
        )
    return path


def _faults(path: TracePath) -> list[str]:
    return [s.reason for s in path.switches if s.to == "SC" and s.reason not in ("ttf2d", "")]


def _who(path: TracePath) -> str:
    who = f"module {path.module!r}" if path.module is not None else "a run without an RTA module"
    return f"{who} (topic {path.topic!r})"


def plot_trace(
    source: Any,
    art: Any = None,
    axes: Sequence[str] | None = None,
    at: Mapping[str, float] | None = None,
    *,
    names: Sequence[str] | None = None,
    topic: str | None = None,
    module: str | None = None,
    ax: Any = None,
    **region_kw: Any,
) -> tuple[Any, TracePath]:
    """The trajectory over the regions of `art` (if given) on the plane of two axes.

    names default to the artifact's `state_axes` (the state topic must have that many components).
    Without an artifact, `names` and `axes` are required and the path is drawn on bare axes.
    Returns (Axes, TracePath). Extra keywords go to `plot_regions`.
    """
    path = trace_path(source, topic=topic, module=module)
    if art is not None:
        from hjreach.plot.regions import _loaded, plot_regions

        la = _loaded(art)
        names = list(names) if names is not None else list(la.axes)
        axes = tuple(axes) if axes is not None else tuple(la.axes[:2])
        handles = trace_handles(plain=path.module is None, faults=_faults(path))
        ax, _ = plot_regions(la, axes, at, ax=ax, extra_handles=handles, **region_kw)
        ax.set_title(ax.get_title() + f"\ntrajectory of {_who(path)}, projected", fontsize=10)
        overlay_trace(ax, path, axes, names, state_names=list(la.axes), legend=False)
    else:
        if names is None or axes is None:
            raise ConfigError(
                "names", "without an artifact, give the topic's component names and two axes"
            )
        from hjreach.plot.regions import _new_axes

        ax = _new_axes(ax, (8.0, 5.6))
        overlay_trace(ax, path, axes, names)
        ax.autoscale_view()
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1])
        ax.set_title(f"trajectory of {_who(path)}", fontsize=10)
    return ax, path


__all__ = [
    "AC_COLOR",
    "FAULT_COLOR",
    "PLAIN_COLOR",
    "SC_COLOR",
    "TO_AC_COLOR",
    "TO_SC_COLOR",
    "Switch",
    "TracePath",
    "overlay_trace",
    "plot_trace",
    "trace_handles",
    "trace_path",
]
