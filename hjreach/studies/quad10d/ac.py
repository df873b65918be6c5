"""The advanced controller: RotorPy's SE3 controller on fast minimum-snap segments, g1 → g2 → g3 → g4 → g1 …

Untrusted by design: it is tuned for speed (v_avg 1.2 m/s per segment, RotorPy's `MinSnap` through the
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

`FaultyAC` wraps it with an injected fault from a given time (used by the tests and the scenario):
"max_tilt_to_building": full tilt (the contract's bound) toward the nearest true box, hover thrust.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hjreach.errors import ConfigError
from hjreach.sets import Box
from hjreach.studies.quad10d.plant import (
    CityMap,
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
    v_avg: float = 1.2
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


@dataclass(frozen=True)
class Fault:
    """An injected AC fault: ``kind`` from ``start`` seconds on (see the module docstring)."""

    kind: str = "none"
    start: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("none", "max_tilt_to_building"):
            raise ConfigError("fault.kind", f"unknown fault {self.kind!r}")


def nearest_box_direction(p: np.ndarray, cmap: CityMap) -> np.ndarray:
    """Unit horizontal vector from p to the nearest point of the nearest true box (zero if inside)."""
    lo, hi = cmap.box_lo, cmap.box_hi
    near = np.clip(p[None, :2], lo[:, :2], hi[:, :2])
    d = near - p[None, :2]
    k = int(np.argmin(np.linalg.norm(d, axis=1)))
    n = float(np.linalg.norm(d[k]))
    return d[k] / n if n > 0 else np.zeros(2)


class FaultyAC:
    """`SE3WaypointAC` with a `Fault` injected (its own step still runs, so replanning state is kept)."""

    def __init__(self, inner: SE3WaypointAC, fault: Fault, cmap: CityMap):
        self.inner, self.fault, self.map = inner, fault, cmap

    def init(self) -> dict:
        return self.inner.init()

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        t = st["t"]
        st, out = self.inner.step(st, inputs)
        if self.fault.kind == "none" or t < self.fault.start - 1e-12:
            return st, out
        p = odometry_dict(inputs[self.inner.odom_topic])["x"]
        d = nearest_box_direction(p, self.map)
        th = np.asarray(self.inner.box.hi[:2])
        # full tilt on each axis toward the box (the sign of the direction), hover thrust
        cmd = np.array(
            [
                th[0] * np.sign(d[0]) if abs(d[0]) > 1e-9 else 0.0,
                th[1] * np.sign(d[1]) if abs(d[1]) > 1e-9 else 0.0,
                G / self.inner.kT,
            ]
        )
        return st, {self.inner.cmd_topic: saturate(cmd, self.inner.box)}


def visit_times(visits: Sequence[tuple[float, int]], n: int) -> float | None:
    """Time at which every one of the n waypoints has been visited once, or None."""
    seen: set[int] = set()
    for t, k in visits:
        seen.add(k)
        if len(seen) == n:
            return t
    return None
