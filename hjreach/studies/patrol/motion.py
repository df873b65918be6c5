"""The motion primitives' AC on a plan topic: RotorPy's SE3 controller on a trajectory to the plan.

`PlanAC` is the quad study's AC (`hjreach.studies.quad10d.ac.SE3WaypointAC`: SE3 on minimum-snap
segments, commands saturated to the artifact's input set, untrusted) except that its target comes
from the plan topic instead of a route of its own:

- a patrol point (``kind`` = PATROL): a min-snap segment from the measured position and velocity to
  the point, ending at rest there, replanned when the plan changes, when the drone is more than
  `ACConfig.replan_error` from the segment (after an SC episode) or when the segment has run out;
  its mean speed is ``ACConfig.v_avg``, or the sampling planner's segment speed (``speed_of``);
- a landing spot (``kind`` = LANDING, the battery SC's plan): a trapezoidal vertical profile
  (`Descent`: from rest, accelerate to the descent speed, decelerate to rest at the spot's
  altitude) while a min-snap segment brings the drone over the spot horizontally at
  ``landing_speed`` on average (0.3 m/s, the tracking SC's slow speed: at the patrol's speed the
  approach alone makes the motion DM take over).

The descent is what the reserve pays for: T_max(h) is the charge of the *slowest* admissible landing
from altitude h at rest (synth/battery.py: accelerate at ``landing_accel`` to ``min_descent_rate``).
The flown profile (`FLOWN`, 0.5 m/s at 1 m/s²) must be no slower than the artifact's (`Descent.
no_slower_than` refuses it otherwise); the study's battery artifact assumes half that speed, so the
difference pays for the horizontal braking that runs at the same time and for the motion module's
SC episodes that interrupt a landing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from hjreach.errors import ConfigError
from hjreach.sets import Box
from hjreach.studies.patrol.planner import LANDING
from hjreach.studies.quad10d.ac import ACConfig, saturate, se3_to_cmd
from hjreach.studies.quad10d.plant import odometry_dict


@dataclass(frozen=True)
class Descent:
    """The landing's vertical profile: speeds (m/s) and acceleration (m/s²) from the battery artifact."""

    speed: float
    accel: float

    @classmethod
    def from_battery(cls, params: Mapping[str, float]) -> Descent:
        return cls(float(params["min_descent_rate"]), float(params["landing_accel"]))

    def at(self, z0: float, z1: float, t: float) -> tuple[float, float, float]:
        """(z, ż, z̈) at time t of the trapezoid from rest at z0 down to rest at z1 (z1 < z0)."""
        d = z0 - z1
        if d <= 0:
            return z0, 0.0, 0.0
        a, v = self.accel, self.speed
        if d < v * v / a:  # a triangle: never reaches the cruise speed
            v = math.sqrt(a * d)
        ta = v / a
        tc = (d - v * ta) / v
        if t <= 0:
            s, sd, sdd = 0.0, 0.0, 0.0
        elif t < ta:
            s, sd, sdd = 0.5 * a * t * t, a * t, a
        elif t < ta + tc:
            s, sd, sdd = 0.5 * a * ta * ta + v * (t - ta), v, 0.0
        elif t < 2 * ta + tc:
            u = t - ta - tc
            s, sd, sdd = 0.5 * a * ta * ta + v * tc + v * u - 0.5 * a * u * u, v - a * u, -a
        else:
            s, sd, sdd = d, 0.0, 0.0
        return z0 - s, -sd, sdd

    def no_slower_than(self, other: Descent, source: str) -> Descent:
        """self, refused (`ConfigError`) when slower than `other` (the artifact's landing contract)."""
        if self.speed < other.speed or self.accel < other.accel:
            raise ConfigError(
                "descent",
                f"the flown landing ({self.speed} m/s at {self.accel} m/s²) is slower than the "
                f"one the battery reserve was computed for ({other.speed} m/s at {other.accel} m/s²)",
                source=source,
            )
        return self

    def duration(self, z0: float, z1: float) -> float:
        d = max(z0 - z1, 0.0)
        if d == 0:
            return 0.0
        a, v = self.accel, self.speed
        if d < v * v / a:
            return 2 * math.sqrt(d / a)
        return 2 * v / a + (d - v * v / a) / v


#: the landing the patrol's AC flies
FLOWN = Descent(0.5, 1.0)


def _hold(p: np.ndarray) -> dict:
    z = np.zeros(3)
    return {
        "x": p.copy(),
        "x_dot": z,
        "x_ddot": z,
        "x_dddot": z,
        "x_ddddot": z,
        "yaw": 0.0,
        "yaw_dot": 0.0,
    }


class PlanAC:
    """The AC as a node body (``init()``, ``step(state, inputs)``); see the module docstring."""

    def __init__(
        self,
        cfg: ACConfig,
        quad_params: dict,
        box: Box,
        descent: Descent,
        *,
        kT: float,
        odom_topic: str,
        plan_topic: str,
        cmd_topic: str,
        landing_speed: float = 0.3,
        speed_of: Callable[[Mapping[str, np.ndarray]], float] | None = None,
    ):
        from rotorpy.controllers.quadrotor_control import SE3Control

        self.cfg, self.box, self.kT, self.descent = cfg, box, kT, descent
        self.mass = float(quad_params["mass"])
        self.se3 = SE3Control(quad_params)
        self.odom_topic, self.plan_topic, self.cmd_topic = odom_topic, plan_topic, cmd_topic
        self.wps = np.asarray(cfg.waypoints, float)  # what FaultyAC reads (no route of its own)
        self.landing_speed = float(landing_speed)
        # the patrol speed: the config's, or read from the inputs (the sampling planner's segment)
        self.speed_of = speed_of

    def init(self) -> dict:
        return {"t": 0.0, "plan": None, "seg": None, "t_plan": 0.0, "start": None}

    def _segment(self, p: np.ndarray, v: np.ndarray, goal: np.ndarray, v_avg: float):
        from rotorpy.trajectories.minsnap import MinSnap

        if np.linalg.norm(goal - p) < 0.05:
            return None
        return MinSnap(
            points=np.stack([p, goal]),
            v_avg=v_avg,
            v_start=list(v),
            v_end=[0.0] * 3,
            verbose=False,
        )

    def _flat(self, st: dict, t: float) -> dict:
        plan = np.asarray(st["plan"], float)
        seg, tau = st["seg"], t - st["t_plan"]
        flat = _hold(plan[:3]) if seg is None else dict(seg.update(tau))
        if plan[3] == LANDING:
            z0 = st["start"][2]
            z, zd, zdd = self.descent.at(z0, plan[2], tau)
            for k, val in (("x", z), ("x_dot", zd), ("x_ddot", zdd)):
                arr = np.array(flat[k], float)
                arr[2] = val
                flat[k] = arr
            for k in ("x_dddot", "x_ddddot"):
                arr = np.array(flat[k], float)
                arr[2] = 0.0
                flat[k] = arr
        return flat

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        s = odometry_dict(inputs[self.odom_topic])
        st = dict(st)
        t = st["t"]
        p, v = s["x"], s["v"]
        plan = np.asarray(inputs[self.plan_topic], float)
        replan = st["plan"] is None or not np.array_equal(plan, st["plan"])
        if not replan:  # off the reference (after an SC episode), or a patrol segment run out
            ref = self._flat(st, t)["x"]
            seg = st["seg"]
            late = plan[3] != LANDING and seg is not None and t - st["t_plan"] > seg.t_keyframes[-1]
            replan = late or np.linalg.norm(p - ref) > self.cfg.replan_error
        if replan:
            goal = plan[:3].copy()
            speed = self.cfg.v_avg if self.speed_of is None else float(self.speed_of(inputs))
            if plan[3] == LANDING:  # slowly over the spot, the descent from here
                goal[2], speed = p[2], self.landing_speed
                v = np.r_[v[:2], 0.0]
            st.update(
                plan=plan.copy(), seg=self._segment(p, v, goal, speed), t_plan=t, start=p.tolist()
            )
        flat = self._flat(st, t)
        ctrl = self.se3.update(t, {**s, "wind": np.zeros(3)}, flat)
        cmd = saturate(se3_to_cmd(ctrl, s["q"], self.mass, self.kT), self.box)
        st["t"] = t + self.cfg.period
        return st, {self.cmd_topic: cmd}
