"""The patrol planner: a plain node that publishes the next point of the surveillance loop.

The plan topic carries ``(x, y, z, kind)``: a point to fly to and stop at (``kind`` = `PATROL`) or a
landing spot (``kind`` = `LANDING`, the battery SC's plan). Its contract (`plan_contract`) admits a
point only where the motion-primitive artifact's φ_safe holds at rest: a plan never asks the drone
to stop where it could not stay (inside a padded building, off the map, below the floor). A plan
the contract refuses is dropped (the topic keeps the last valid plan, the drone keeps flying it)
and traced. (The shipped waypoints are in φ_safe at rest but not all in PhiSafer; the landing
spots are in PhiSafer at rest, so the motion module hands the landing back to its AC.)

The planner advances along the route (the waypoints with the crossroads' centre between arms, as
the quad study's AC) when the published state comes within `reach_radius` of its current target.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hjreach.errors import ConfigError

PATROL, LANDING = 0.0, 1.0


def plan_contract(motion_art, lo: Sequence[float], hi: Sequence[float]):
    """The plan topics' `Contract`: a box over (x, y, z, kind) and the rest-in-φ_safe predicate."""
    from hjreach.rta import Contract
    from hjreach.sets import Box

    axes = motion_art.axes
    ip = [axes.index(a) for a in ("p_x", "p_y", "p_z")]

    def at_rest_in_phi_safe(v: np.ndarray) -> bool:
        v = np.asarray(v, float).ravel()
        if v[3] not in (PATROL, LANDING):
            return False
        s = np.zeros(len(axes))
        s[ip] = v[:3]
        return bool(motion_art.phi_safe(s))

    box = Box([*lo, PATROL], [*hi, LANDING])
    return Contract(box, at_rest_in_phi_safe)


@dataclass(frozen=True)
class PlannerConfig:
    """The route (m), its crossroads' centre, the reach radius (m) and the period (s)."""

    waypoints: tuple[tuple[float, float, float], ...]
    hub: tuple[float, float, float] | None = (10.5, 10.0, 2.0)
    reach_radius: float = 1.0
    period: float = 0.01

    def __post_init__(self) -> None:
        if len(self.waypoints) < 2:
            raise ConfigError("waypoints", "the patrol needs at least 2 waypoints")
        if not self.reach_radius > 0:
            raise ConfigError("reach_radius", f"must be > 0 m, got {self.reach_radius}")

    def route(self) -> np.ndarray:
        pts: list[tuple[float, float, float]] = []
        for w in self.waypoints:
            pts += [w] if self.hub is None else [w, self.hub]
        return np.asarray(pts, float)


class WaypointPlanner:
    """Node body: ``init()`` and ``step(state, inputs)``; reads the DM state topic (positions by the
    motion artifact's axis names) and publishes the current route point on the plan topic."""

    def __init__(
        self, cfg: PlannerConfig, axes: Sequence[str], *, state_topic: str, plan_topic: str
    ):
        self.cfg, self.route = cfg, cfg.route()
        self.ip = [list(axes).index(a) for a in ("p_x", "p_y", "p_z")]
        self.state_topic, self.plan_topic = state_topic, plan_topic

    def init(self) -> dict:
        return {"k": 0, "visits": []}

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        p = np.asarray(inputs[self.state_topic], float)[self.ip]
        n = len(self.route)
        st = dict(st)
        if np.linalg.norm(p - self.route[st["k"] % n]) < self.cfg.reach_radius:
            st["visits"] = [*st["visits"], int(st["k"] % n)]
            st["k"] += 1
        return st, {self.plan_topic: np.r_[self.route[st["k"] % n], PATROL]}
