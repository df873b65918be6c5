"""The advanced controller: RotorPy's SE3 controller on fast minimum-snap segments, g1 → g2 → g3 → g4 → g1 …

Untrusted by design: it is tuned for speed (v_avg 0.6 m/s per segment, RotorPy's `MinSnap` through the
next two route points, so it rounds — and cuts — the corners) and knows nothing about the buildings
except the route: g1, centre, g2, centre, g3, … (the crossroads' centre `hub` between arms; without it
the min-snap curve between two arms swings into the corner houses: measured, it hits house_se on the
first lap). Its command is RotorPy SE3's desired attitude and thrust converted to the study's command
channels (`plant` module docstring) and saturated to the artifact's input set, so in normal flight no
publish is dropped; the topic contract is there for faults.

Replanning: the node always steps (Figure 5) but does not know whether it is in control. It replans a
min-snap segment from the measured position and velocity through the next two waypoints when (a) it
comes within `reach_radius` of its current target (the target then advances), (b) the measured
position is more than `replan_error` from its plan (after an SC episode), or (c) the plan has run out.

`FaultyAC` wraps it with an injected `Fault` from ``start`` seconds on, for ``duration`` seconds
(permanent by default; the campaign draws transient and permanent ones) (the tests, the study and the
campaign). "The bound" below is the AC's output contract: the box its commands are saturated to
(``SE3WaypointAC.box``); "toward the nearest building" is per tilt axis the sign of the horizontal
direction to the nearest true box (`nearest_box_direction`); faulty tilts come with hover thrust.

=====================  =========================================================================
none                   no fault
bias                   the AC's tilt plus a constant offset ``bias`` (rad per axis), saturated
frozen                 the output computed at the onset, held from then on
nan                    NaN on every channel (the contract refuses it)
delay                  the output of ``lag`` AC periods before (the AC itself runs on time)
max_tilt_to_building   the bound toward the nearest building, saturated
value_gradient         the vertex of the bound minimising ∇_v V · (tan θ_x, tan θ_y), V the DM's
                       value table (``table``, default ``v_kdelta_planar``: PhiSafer's; its node
                       table if it is a cell table) by central differences with the grid spacing: since v̇ = g tan θ it drives V down as
                       fast as the contract allows (toward the building where V is off its grid)
just_inside            0.999 × the bound toward the nearest building (must pass the contract)
just_outside           1.01 × the bound toward the nearest building (the contract must drop it)
exception              the AC raises (the module contains it)
waypoint_in_building   the AC's route point it is heading for at the onset (or route index
                       ``waypoint`` ≥ 0) replaced by the centre of the true box nearest to it
=====================  =========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.sets import Box
from hjreach.studies.quad10d.plant import (
    CityMap,
    model_attitude,
    odometry_dict,
    rotation_matrix,
)

G = 9.81

#: default surveillance loop over the city map's crossroads at z = 2 m (the map stores no waypoints):
#: south, east, north and west arms, each inside phi_safe at rest on the shipped artifact.
DEFAULT_WAYPOINTS = ((10.5, 5.0, 2.0), (14.5, 10.0, 2.0), (10.5, 14.5, 2.0), (5.0, 10.0, 2.0))


@dataclass(frozen=True)
class ACConfig:
    """Tuning of the AC (speeds in m/s, distances in m)."""

    waypoints: tuple[tuple[float, float, float], ...] = DEFAULT_WAYPOINTS
    # 0.6 m/s: the min-snap peaks near twice that, still cuts corners (1.38 m from a house alone)
    # and leaves phi_safe about once a minute; at 1.2 m/s its own route leaves phi_safe 4 times a
    # minute (braking at a_ref_max plus the TEB needs more room than the 7 m streets give), and the
    # RTA then spends two thirds of the mission in SC (issue 12's note: 60 s runs at 0.6-1.2 m/s)
    v_avg: float = 0.6
    reach_radius: float = 1.0
    replan_error: float = 0.8
    period: float = 0.01
    hub: tuple[float, float, float] | None = (10.5, 10.0, 2.0)

    def __post_init__(self) -> None:
        if len(self.waypoints) < 2:
            raise ConfigError("waypoints", f"need at least 2 waypoints, got {len(self.waypoints)}")
        if not self.v_avg > 0:
            raise ConfigError("v_avg", f"must be > 0 m/s, got {self.v_avg}")


def saturate(cmd: np.ndarray, box: Box) -> np.ndarray:
    """Clip a command into the box (a NaN stays NaN: the contract refuses it)."""
    return np.clip(np.asarray(cmd, float), np.asarray(box.lo), np.asarray(box.hi))


def se3_to_cmd(ctrl: Mapping, q: np.ndarray, mass: float, kT: float) -> np.ndarray:
    """SE3's (cmd_q, cmd_thrust [N]) -> (θ_x, θ_y, u_T) with the plant's thrust map T = m kT u_T / b3_z."""
    b3d = rotation_matrix(np.asarray(ctrl["cmd_q"], float))[:, 2]
    b3z = rotation_matrix(q)[2, 2]
    return np.array(
        [
            math.atan2(b3d[0], b3d[2]),
            math.atan2(b3d[1], b3d[2]),
            float(ctrl["cmd_thrust"]) * b3z / (mass * kT),
        ]
    )


class SE3WaypointAC:
    """The AC as a node body: ``init()`` and ``step(state, inputs)`` (see the module docstring)."""

    def __init__(
        self,
        cfg: ACConfig,
        quad_params: dict,
        box: Box,
        *,
        kT: float,
        odom_topic: str,
        cmd_topic: str,
    ):
        from rotorpy.controllers.quadrotor_control import SE3Control

        self.cfg, self.box, self.kT = cfg, box, kT
        self.mass = float(quad_params["mass"])
        self.se3 = SE3Control(quad_params)
        self.odom_topic, self.cmd_topic = odom_topic, cmd_topic
        route = []
        for w in cfg.waypoints:  # the arms are reached through the crossroads' centre
            route += [w] if cfg.hub is None else [w, cfg.hub]
        self.wps = np.array(route, float)
        self.replans = 0

    def init(self) -> dict:
        return {"t": 0.0, "target": 0, "plan": None, "t_plan": 0.0, "visits": [], "laps": 0}

    def _plan(self, p: np.ndarray, v: np.ndarray, target: int):
        from rotorpy.trajectories.minsnap import MinSnap

        n = len(self.wps)
        pts = np.stack([p, self.wps[target % n], self.wps[(target + 1) % n]])
        self.replans += 1
        return MinSnap(
            points=pts, v_avg=self.cfg.v_avg, v_start=list(v), v_end=[0.0, 0.0, 0.0], verbose=False
        )

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        s = odometry_dict(inputs[self.odom_topic])
        st = dict(st)
        t = st["t"]
        p, v = s["x"], s["v"]
        tgt = self.wps[st["target"] % len(self.wps)]
        replan = st["plan"] is None
        if np.linalg.norm(p - tgt) < self.cfg.reach_radius:
            st["visits"] = [*st["visits"], (t, int(st["target"] % len(self.wps)))]
            st["target"] += 1
            replan = True
        elif st["plan"] is not None:
            ref = st["plan"].update(t - st["t_plan"])
            if (
                np.linalg.norm(p - ref["x"]) > self.cfg.replan_error
                or t - st["t_plan"] > st["plan"].t_keyframes[-1]
            ):
                replan = True
        if replan:
            st["plan"], st["t_plan"] = self._plan(p, v, st["target"]), t
        flat = st["plan"].update(t - st["t_plan"])
        ctrl = self.se3.update(t, {**s, "wind": np.zeros(3)}, flat)
        cmd = saturate(se3_to_cmd(ctrl, s["q"], self.mass, self.kT), self.box)
        st["t"] = t + self.cfg.period
        return st, {self.cmd_topic: cmd}


#: the AC fault kinds (module docstring)
FAULT_KINDS: tuple[str, ...] = (
    "none",
    "bias",
    "frozen",
    "nan",
    "delay",
    "max_tilt_to_building",
    "value_gradient",
    "just_inside",
    "just_outside",
    "exception",
    "waypoint_in_building",
)
JUST_INSIDE = 0.999  # fraction of the contract's bound
JUST_OUTSIDE = 1.01
VALUE_TABLE = "v_kdelta_planar"  # the DM's value table the value_gradient fault descends


class InjectedFault(RuntimeError):
    """Raised by the AC under the 'exception' fault."""


@dataclass(frozen=True)
class Fault:
    """An injected AC fault: ``kind`` over [start, start + duration) seconds (see the module docstring).

    duration: how long the fault lasts (s; ``inf``, the default, for a permanent fault). After it
    the AC is its unfaulted self again: a transient glitch, from which the DM may hand control back
    once the AC proposes valid commands again (the hand-back guard, `hjreach.rta.module`).
    bias: tilt offset (rad, per axis) for 'bias'; lag: AC periods for 'delay'; waypoint: the route
    index for 'waypoint_in_building' (-1: the one the AC is heading for at the onset).
    """

    kind: str = "none"
    start: float = 0.0
    bias: tuple[float, float] = (0.0, 0.0)
    lag: int = 0
    waypoint: int = -1
    duration: float = math.inf

    def active(self, t: float) -> bool:
        """Whether the fault acts at time t (s)."""
        return self.kind != "none" and self.start - 1e-12 <= t < self.start + self.duration - 1e-12

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(
                "fault.kind", f"unknown fault {self.kind!r}; choose from {FAULT_KINDS}"
            )
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ConfigError("fault.start", f"must be a time >= 0 s, got {self.start!r}")
        if not (self.duration > 0):  # rejects NaN too; inf is a permanent fault
            raise ConfigError(
                "fault.duration", f"must be > 0 s (inf: permanent), got {self.duration!r}"
            )
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "bias", tuple(float(b) for b in self.bias))
        if len(self.bias) != 2 or not all(math.isfinite(b) for b in self.bias):
            raise ConfigError("fault.bias", f"must be 2 finite tilts (rad), got {self.bias!r}")
        if int(self.lag) != self.lag or self.lag < 0 or (self.kind == "delay" and self.lag < 1):
            raise ConfigError(
                "fault.lag", f"must be a whole number of periods >= 1, got {self.lag!r}"
            )
        object.__setattr__(self, "lag", int(self.lag))
        if int(self.waypoint) != self.waypoint or self.waypoint < -1:
            raise ConfigError(
                "fault.waypoint", f"must be a route index or -1, got {self.waypoint!r}"
            )
        object.__setattr__(self, "waypoint", int(self.waypoint))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (campaign records carry it)."""
        return {
            "kind": self.kind,
            "start": float(self.start),
            "bias": list(self.bias),
            "lag": self.lag,
            "waypoint": self.waypoint,
            "duration": None if math.isinf(self.duration) else self.duration,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Fault:
        return cls(
            str(d["kind"]),
            float(d.get("start", 0.0)),
            tuple(d.get("bias", (0.0, 0.0))),
            int(d.get("lag", 0)),
            int(d.get("waypoint", -1)),
            math.inf if d.get("duration") is None else float(d["duration"]),
        )


def nearest_box_direction(p: np.ndarray, cmap: CityMap) -> np.ndarray:
    """Unit horizontal vector from p to the nearest point of the nearest true box (zero if inside)."""
    lo, hi = cmap.box_lo, cmap.box_hi
    near = np.clip(p[None, :2], lo[:, :2], hi[:, :2])
    d = near - p[None, :2]
    k = int(np.argmin(np.linalg.norm(d, axis=1)))
    n = float(np.linalg.norm(d[k]))
    return d[k] / n if n > 0 else np.zeros(2)


def nearest_box_centre(p: np.ndarray, cmap: CityMap) -> np.ndarray:
    """Centre of the true box nearest to p (3-D Euclidean distance to the box)."""
    lo, hi = cmap.box_lo, cmap.box_hi
    if lo.shape[0] == 0:
        raise ConfigError("map", "has no obstacles: 'waypoint_in_building' needs one")
    gap = np.maximum(np.maximum(lo - p[None, :], p[None, :] - hi), 0.0)
    k = int(np.argmin(np.sum(gap * gap, axis=1)))
    return 0.5 * (lo[k] + hi[k])


def _named_state(odom: Mapping[str, np.ndarray], d1: float) -> dict[str, float]:
    """The quantities a DM table axis may name, from the odometry (the plant's names and meaning)."""
    p, v = odom["x"], odom["v"]
    th_x, th_y, om_x, om_y = model_attitude(odom["q"], odom["w"], d1)
    return {
        "p_x": p[0],
        "p_y": p[1],
        "p_z": p[2],
        "v_x": v[0],
        "v_y": v[1],
        "v_z": v[2],
        "theta_x": th_x,
        "theta_y": th_y,
        "omega_x": om_x,
        "omega_y": om_y,
    }


class FaultyAC:
    """`SE3WaypointAC` with a `Fault` injected (its own step still runs, so replanning state is kept).

    ``art`` (the loaded artifact, `hjreach.rta.load_artifact`) is needed by 'value_gradient' only;
    ``d1`` maps the odometry to the model's ω for tables with attitude axes (the artifact's d1).
    The fault's memory (held output, delay line, replaced route point) lives in the node's local
    state under "fault", so a run is a function of the node's state and inputs; the one exception is
    the clock of an 'exception' fault, a count of calls kept here (a raising step keeps its state).
    """

    def __init__(
        self,
        inner: SE3WaypointAC,
        fault: Fault,
        cmap: CityMap,
        *,
        art: Any = None,
        value_table: str = VALUE_TABLE,
    ):
        self.inner, self.fault, self.map, self.art = inner, fault, cmap, art
        self._calls = 0  # the 'exception' fault's clock; reset by init() at each run's start
        self.route = inner.wps.copy()
        self.value_table = value_table
        if fault.kind == "value_gradient":
            if art is None:
                raise ConfigError(
                    "fault", "'value_gradient' needs the artifact: FaultyAC(..., art=study.art)"
                )
            if value_table not in art.tables:
                raise ConfigError(
                    "fault", f"'value_gradient': the artifact has no table {value_table!r}"
                )
            # a cell table is flat inside each cell: descend the node table it derives from
            value_table = art.tables[value_table].attrs.get("node_table", value_table)
            self.value_table = value_table
            t = art.tables[value_table]
            axes = tuple(t.grid.axes)
            if "v_x" not in axes or "v_y" not in axes:
                raise ConfigError(
                    "fault",
                    f"'value_gradient': table {value_table!r} has no v_x, v_y axes ({axes})",
                )
            self._vt_axes = axes
            self._vt_h = np.asarray(t.grid.spacing, float)
            self._d1 = float(art.params.get("d1", 8.0))
        if fault.kind == "waypoint_in_building" and fault.waypoint >= len(self.route):
            raise ConfigError(
                "fault.waypoint", f"route index {fault.waypoint} >= route length {len(self.route)}"
            )

    def init(self) -> dict:
        self._calls = 0
        return {**self.inner.init(), "fault": {}}

    # ---- faulty outputs

    def _toward(self, p: np.ndarray, scale: float) -> np.ndarray:
        """scale × the bound on each tilt axis toward the nearest building, hover thrust."""
        d = nearest_box_direction(p, self.map)
        lo, hi = np.asarray(self.inner.box.lo[:2]), np.asarray(self.inner.box.hi[:2])
        th = np.where(d > 1e-9, scale * hi, np.where(d < -1e-9, scale * lo, 0.0))
        return np.array([th[0], th[1], G / self.inner.kT])

    def _descend(self, odom: Mapping[str, np.ndarray]) -> np.ndarray:
        """The contract vertex minimising ∇_v V · (tan θ_x, tan θ_y) (central differences)."""
        named = _named_state(odom, self._d1)
        x = np.array([named.get(a, 0.0) for a in self._vt_axes], float)
        pts = []
        for a in ("v_x", "v_y"):
            i = self._vt_axes.index(a)
            for s in (1.0, -1.0):
                y = x.copy()
                y[i] += s * self._vt_h[i]
                pts.append(y)
        vals = np.asarray(self.art.value(self.value_table, np.stack(pts)), float).reshape(4)
        grad = np.array(
            [
                (vals[0] - vals[1]) / (2 * self._vt_h[self._vt_axes.index("v_x")]),
                (vals[2] - vals[3]) / (2 * self._vt_h[self._vt_axes.index("v_y")]),
            ]
        )
        toward = self._toward(odom["x"], 1.0)
        lo, hi = np.asarray(self.inner.box.lo[:2]), np.asarray(self.inner.box.hi[:2])
        # tan is increasing: the minimiser of g·tan θ is lo where g > 0, hi where g < 0
        th = np.where(
            ~np.isfinite(grad) | (grad == 0.0),
            toward[:2],
            np.where(grad > 0, lo, hi),
        )
        return np.array([th[0], th[1], G / self.inner.kT])

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        kind, t = self.fault.kind, st["t"]
        self._calls += 1
        if kind == "exception":
            # a step that raises cannot advance the node's state (the executor keeps the old one),
            # so the clock of this fault is the wrapper's count of calls, one per AC period
            t = (self._calls - 1) * self.inner.cfg.period
        on = self.fault.active(t)
        fst = dict(st.get("fault", {}))
        if kind == "waypoint_in_building":
            if not on and fst.get("route_index") is not None:
                # a transient route corruption has ended: the true route is back, replan toward it
                fst = {**fst, "route_index": None}
                st = {**st, "plan": None}
            route = self.route.copy()
            if on and "route_index" not in fst:  # the onset: corrupt the target, replan toward it
                n = len(route)
                r = self.fault.waypoint if self.fault.waypoint >= 0 else int(st["target"]) % n
                if self.inner.cfg.hub is not None and r % 2 == 1:
                    r = (r + 1) % n  # heading for the crossroads' centre: take the next arm
                fst["route_index"] = r
                fst["centre"] = nearest_box_centre(route[r], self.map).tolist()
                st = {**st, "plan": None}
            if fst.get("route_index") is not None:
                route[fst["route_index"]] = fst["centre"]
            self.inner.wps = route
        if kind == "exception" and on:
            raise InjectedFault(f"injected AC fault 'exception' at t = {t:.2f} s")
        st, out = self.inner.step(st, inputs)
        cmd = np.asarray(out[self.inner.cmd_topic], float)
        if kind == "delay":
            buf = [*fst.get("buffer", []), cmd.tolist()][-(self.fault.lag + 1) :]
            fst["buffer"] = buf
            if on:
                cmd = np.asarray(buf[0], float)
        elif on and kind == "frozen":
            fst.setdefault("held", cmd.tolist())
            cmd = np.asarray(fst["held"], float)
        elif kind == "frozen":
            fst.pop("held", None)  # the transient freeze is over: the AC's own output again
        elif on and kind == "bias":
            cmd = saturate(cmd + np.r_[self.fault.bias, 0.0], self.inner.box)
        elif on and kind == "nan":
            cmd = np.full(cmd.shape, np.nan)
        elif on and kind == "max_tilt_to_building":
            p = odometry_dict(inputs[self.inner.odom_topic])["x"]
            cmd = saturate(self._toward(p, 1.0), self.inner.box)
        elif on and kind == "value_gradient":
            cmd = self._descend(odometry_dict(inputs[self.inner.odom_topic]))
        elif on and kind == "just_inside":
            cmd = self._toward(odometry_dict(inputs[self.inner.odom_topic])["x"], JUST_INSIDE)
        elif on and kind == "just_outside":
            cmd = self._toward(odometry_dict(inputs[self.inner.odom_topic])["x"], JUST_OUTSIDE)
        st = {**st, "fault": fst}
        return st, {self.inner.cmd_topic: cmd}


def visit_times(visits: Sequence[tuple[float, int]], n: int) -> float | None:
    """Time at which every one of the n waypoints has been visited once, or None."""
    seen: set[int] = set()
    for t, k in visits:
        seen.add(k)
        if len(seen) == n:
            return t
    return None
