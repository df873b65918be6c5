"""A third-party sampling planner behind a contract (SOTER §5.3) for the patrol stack.

OMPL's RRT* (PyPI ``ompl``, `RRTStar`) plans the next segment of the patrol, from the drone's
position to the next route point, among the *planner-padded* obstacles the motion artifact stores
(meta ``planner_obstacles``: the map's boxes inflated by max(``planner_padding_xy``,
``planner_padding_z``), FaSTrack's tracking bound of the kinematic planner) and inside the map
shrunk by the same padding. The padding is sound only for references no faster than the kinematic
planner the tracking game was solved against: ``b_max`` per horizontal axis and ``b_z_max``
vertically (artifact parameters, 0.5 m/s each), the *reference speed bound* (`Padding.speed`).

The plan topic `SEGMENT_TOPIC` carries a segment as a fixed-size vector (`pack`): ``(n, speed,
x0, y0, z0, …)`` with up to `MAX_VERTICES` vertices (unused ones repeat the last) and the mean speed
(m/s) the motion AC is to fly it at. Its contract (`Padding.contract`) admits a segment only when
every leg misses every padded box, every vertex lies in the padded map and the speed is within the
bound; `Padding.reason` names why one is refused ("malformed", "off_map", "obstacle" (a leg through
a building itself), "padding" (through the padding only), "speed"). A refused publish is dropped by
the executor (traced as ``dropped_publish``): the `SegmentFollower` keeps flying the last admitted
segment and holds (stops) at its end.

Injected bugs (`PlannerFault`, seeded, per plan with probability ``rate`` from ``start`` s on):
"through_obstacle" (a detour through the nearest building's centre), "through_padding" (a detour to
a point inside the nearest building's padding, outside the building) and "too_fast" (the RRT* path
at ``speed_factor`` times the bound). The planner records each injection, so a run can show that
every injected plan was dropped and no other (`plan_counts`).

The planner (node ``planner``) advances along the route as `WaypointPlanner` does, plans when its
goal changes, replans every ``replan_period`` s (so a dropped plan is followed by a fresh one) and
retries a failed solve after ``retry_period`` s. The follower (node ``follower``) turns the admitted
segment into the 4-vector patrol points the battery and motion modules read.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.studies.patrol.planner import PATROL

SEGMENT_TOPIC = "planner/segment"
MAX_VERTICES = 8
SEGMENT_SIZE = 2 + 3 * MAX_VERTICES
N, SPEED = 0, 1  # indices in the segment vector
PLANNER_BUGS: tuple[str, ...] = ("through_obstacle", "through_padding", "too_fast")
BUG_REASON = {"through_obstacle": "obstacle", "through_padding": "padding", "too_fast": "speed"}
REASONS: tuple[str, ...] = ("malformed", "off_map", "obstacle", "padding", "speed")


def pack(points: np.ndarray, speed: float) -> np.ndarray:
    """The segment vector of 2..`MAX_VERTICES` points (m) flown at `speed` (m/s)."""
    P = np.asarray(points, float).reshape(-1, 3)
    if not 2 <= len(P) <= MAX_VERTICES:
        raise ConfigError("segment", f"needs 2..{MAX_VERTICES} vertices, got {len(P)}")
    full = np.vstack([P, np.repeat(P[-1:], MAX_VERTICES - len(P), axis=0)])
    return np.r_[float(len(P)), float(speed), full.ravel()]


def unpack(v: np.ndarray) -> tuple[np.ndarray, float]:
    """(vertices (n, 3), speed) of a well-formed segment vector (`segment_reason` checks that)."""
    v = np.asarray(v, float).ravel()
    n = int(v[N])
    return v[2:].reshape(MAX_VERTICES, 3)[:n], float(v[SPEED])


def leg_hits_box(p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether the closed segment p0→p1 meets the closed box [lo, hi] (slab test, exact)."""
    d = p1 - p0
    t0, t1 = 0.0, 1.0
    for i in range(3):
        if abs(d[i]) < 1e-12:
            if p0[i] < lo[i] or p0[i] > hi[i]:
                return False
            continue
        a, b = (lo[i] - p0[i]) / d[i], (hi[i] - p0[i]) / d[i]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1:
            return False
    return True


def _boxes(items: Sequence[Mapping[str, Any]]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    return tuple((np.asarray(b["min"], float), np.asarray(b["max"], float)) for b in items)


@dataclass(frozen=True)
class Padding:
    """What a plan must respect, read from the motion artifact (module docstring): the buildings,
    the padded buildings, the padded map (lo, hi) and the reference speed bound (m/s)."""

    buildings: tuple[tuple[np.ndarray, np.ndarray], ...]
    padded: tuple[tuple[np.ndarray, np.ndarray], ...]
    lo: np.ndarray
    hi: np.ndarray
    speed: float
    pad: float

    @classmethod
    def from_artifact(cls, art: Any) -> Padding:
        meta, sc, prm = art.artifact.meta, art.scalars, art.params
        if "planner_obstacles" not in meta:
            raise ConfigError("artifact", "its meta has no 'planner_obstacles' (planner padding)")
        pad = max(float(sc["planner_padding_xy"]), float(sc["planner_padding_z"]))
        bounds = meta["map"]["bounds"]
        return cls(
            buildings=_boxes(meta["map"]["obstacles"]),
            padded=_boxes(meta["planner_obstacles"]),
            lo=np.asarray(bounds["min"], float) + pad,
            hi=np.asarray(bounds["max"], float) - pad,
            # a leg flown at speed v moves v|d_i| <= v along each axis: v <= min(b_max, b_z_max)
            # keeps every axis within the kinematic planner's bound
            speed=min(float(prm["b_max"]), float(prm["b_z_max"])),
            pad=pad,
        )

    def inflated(self, clearance: float) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        return tuple((lo - clearance, hi + clearance) for lo, hi in self.padded)

    def reason(self, v: np.ndarray) -> str | None:
        """None when the segment vector is admitted, else the first reason in `REASONS` order."""
        v = np.asarray(v, float).ravel()
        if v.size != SEGMENT_SIZE or not np.all(np.isfinite(v)):
            return "malformed"
        if v[N] != int(v[N]) or not 2 <= v[N] <= MAX_VERTICES:
            return "malformed"
        P, speed = unpack(v)
        if np.any(P < self.lo) or np.any(P > self.hi):
            return "off_map"
        legs = list(itertools.pairwise(P))
        for boxes, why in ((self.buildings, "obstacle"), (self.padded, "padding")):
            if any(leg_hits_box(a, b, lo, hi) for a, b in legs for lo, hi in boxes):
                return why
        if not 0 < speed <= self.speed:
            return "speed"
        return None

    def contract(self):
        """The plan topic's `Contract` (the predicate ``reason(v) is None``)."""
        from hjreach.rta import Contract

        return Contract(None, lambda v: self.reason(v) is None)


@dataclass(frozen=True)
class PlannerFault:
    """An injected planner bug (`PLANNER_BUGS`, or "none"): from ``start`` s on, each plan is bad
    with probability ``rate`` (drawn from ``seed`` and the plan's number); ``speed_factor`` is the
    "too_fast" plan's speed over the bound."""

    kind: str = "none"
    start: float = 0.0
    rate: float = 1.0
    speed_factor: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("none", *PLANNER_BUGS):
            raise ConfigError(
                "planner.kind", f"one of {('none', *PLANNER_BUGS)}, got {self.kind!r}"
            )
        if not (np.isfinite(self.start) and self.start >= 0):
            raise ConfigError("planner.start", f"must be a time >= 0 s, got {self.start!r}")
        if not 0 <= self.rate <= 1:
            raise ConfigError("planner.rate", f"must be a probability, got {self.rate!r}")
        if not self.speed_factor > 1:
            raise ConfigError("planner.speed_factor", f"must be > 1, got {self.speed_factor!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "start": float(self.start),
            "rate": float(self.rate),
            "speed_factor": float(self.speed_factor),
            "seed": int(self.seed),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PlannerFault:
        return cls(
            str(d["kind"]),
            float(d["start"]),
            float(d["rate"]),
            float(d["speed_factor"]),
            int(d["seed"]),
        )


@dataclass(frozen=True)
class SamplingConfig:
    """The planner's tuning: periods (s), RRT* iterations and wall cap (s), edge length and
    clearance beyond the padding (m), the altitude band (m), the speed (m/s, None: the bound) and
    the reach radius (m). The iteration count, not the wall cap, ends a solve, so a seeded plan is
    the same on any machine."""

    period: float = 0.1
    replan_period: float = 2.0
    retry_period: float = 0.5
    iterations: int = 400
    wall_cap: float = 1.0
    edge: float = 2.0
    clearance: float = 0.4
    z_band: tuple[float, float] = (1.0, 3.0)
    speed: float | None = None
    reach_radius: float = 1.0

    def __post_init__(self) -> None:
        for name in ("period", "replan_period", "retry_period", "wall_cap", "edge"):
            if not getattr(self, name) > 0:
                raise ConfigError(name, f"must be > 0, got {getattr(self, name)!r}")
        if self.iterations < 1 or self.clearance < 0 or not self.z_band[0] < self.z_band[1]:
            raise ConfigError("sampling", "need iterations >= 1, clearance >= 0, z_band lo < hi")


class RRTStar:
    """OMPL's RRT* in R³ (the third-party planner): `plan(start, goal, seed)` -> vertices or None."""

    def __init__(self, padding: Padding, cfg: SamplingConfig):
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)  # a reseed after the first RNG logs an error
        self.padding, self.cfg = padding, cfg
        self.lo = np.r_[padding.lo[:2], max(padding.lo[2], cfg.z_band[0])]
        self.hi = np.r_[padding.hi[:2], min(padding.hi[2], cfg.z_band[1])]

    @staticmethod
    def _free(boxes, p) -> bool:
        return not any(np.all(p >= lo) and np.all(p <= hi) for lo, hi in boxes)

    @staticmethod
    def _checker(boxes):
        """The validity checker OMPL calls (pure Python: it runs some 10⁴ times a plan)."""
        flat = [(*(float(c) for c in lo), *(float(c) for c in hi)) for lo, hi in boxes]

        def free(s) -> bool:
            x, y, z = s[0], s[1], s[2]
            for x0, y0, z0, x1, y1, z1 in flat:
                if x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1:
                    return False
            return True

        return free

    def plan(self, start: np.ndarray, goal: np.ndarray, seed: int) -> np.ndarray | None:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        start, goal = np.clip(start, self.lo, self.hi), np.clip(goal, self.lo, self.hi)
        boxes = self.padding.inflated(self.cfg.clearance)
        if not (self._free(boxes, start) and self._free(boxes, goal)):
            boxes = self.padding.padded  # near the padding: plan with none beyond it
            if not (self._free(boxes, start) and self._free(boxes, goal)):
                return None
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
        space = ob.RealVectorStateSpace(3)
        b = ob.RealVectorBounds(3)
        for i in range(3):
            b.setLow(i, float(self.lo[i]))
            b.setHigh(i, float(self.hi[i]))
        space.setBounds(b)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(self._checker(boxes))
        si = ss.getSpaceInformation()
        # edges are checked every 1 % of the space's extent (about 0.2 m): a leg between two
        # checked points cuts a box corner by at most 0.1 m, less than the clearance beyond the
        # padding, so an edge OMPL accepts stays clear of the padded boxes the contract checks
        si.setStateValidityCheckingResolution(0.01)
        a, g = si.allocState(), si.allocState()
        for i in range(3):
            a[i], g[i] = float(start[i]), float(goal[i])
        ss.setStartAndGoalStates(a, g, 0.01)
        rrt = og.RRTstar(si)
        rrt.setRange(self.cfg.edge)
        ss.setPlanner(rrt)
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        n = self.cfg.iterations
        ptc = ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(self.cfg.wall_cap),
            ob.PlannerTerminationCondition(lambda: rrt.numIterations() >= n),
        )
        status = ss.solve(ptc)
        if status.asString() != "Exact solution":
            return None
        path = ss.getSolutionPath()
        ss.getPathSimplifier().reduceVertices(path, 200, 50)  # by count, not by time: seeded
        P = np.array([[s[i] for i in range(3)] for s in path.getStates()])
        return P[:MAX_VERTICES] if len(P) > MAX_VERTICES else P


def _nearest_building(padding: Padding, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = [np.linalg.norm(p - np.clip(p, lo, hi)) for lo, hi in padding.buildings]
    return padding.buildings[int(np.argmin(d))]


def inject(kind: str, path: np.ndarray, speed: float, padding: Padding, factor: float):
    """(vertices, speed) of the bug `kind` applied to a valid RRT* `path` (module docstring)."""
    p = path[0]
    lo, hi = _nearest_building(padding, p)
    if kind == "too_fast":
        return path, speed * factor
    if kind == "through_obstacle":
        c = np.r_[(lo[:2] + hi[:2]) / 2, np.clip(p[2], lo[2] + 0.1, hi[2] - 0.1)]
        return np.vstack([p, c, path[-1]]), speed
    if kind == "through_padding":  # toward the building, stopping half the padding short of it
        q = np.clip(p, lo, hi)
        d = max(float(np.linalg.norm(p - q)), 1e-9)
        inside = q + (p - q) / d * (0.5 * padding.pad)
        return np.vstack([p, inside, path[: MAX_VERTICES - 2]]), speed
    raise ConfigError("planner.kind", f"unknown bug {kind!r}")


class SamplingPlanner:
    """Node body (``init()``, ``step(state, inputs)``): RRT* segments along the patrol route,
    published on `SEGMENT_TOPIC` only when new, with the injected bugs (module docstring)."""

    def __init__(
        self,
        route: np.ndarray,
        padding: Padding,
        cfg: SamplingConfig,
        fault: PlannerFault,
        axes: Sequence[str],
        *,
        state_topic: str,
    ):
        self.route, self.padding, self.cfg, self.fault = (
            np.asarray(route, float),
            padding,
            cfg,
            fault,
        )
        self.rrt = RRTStar(padding, cfg)
        self.ip = [list(axes).index(a) for a in ("p_x", "p_y", "p_z")]
        self.state_topic = state_topic
        self.speed = padding.speed if cfg.speed is None else float(cfg.speed)

    def init(self) -> dict:
        return {
            "t": 0.0,
            "k": 0,
            "visits": [],
            "next": 0.0,
            "plans": 0,
            "failed": 0,
            "injected": [],
        }

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        st = dict(st)
        t, st["t"] = st["t"], st["t"] + self.cfg.period
        p = np.asarray(inputs[self.state_topic], float)[self.ip]
        n = len(self.route)
        if np.linalg.norm(p - self.route[st["k"] % n]) < self.cfg.reach_radius:
            st["visits"] = [*st["visits"], int(st["k"] % n)]
            st["k"] += 1
            st["next"] = t
        if t + 1e-9 < st["next"]:
            return st, {}
        no = st["plans"] + st["failed"]
        path = self.rrt.plan(p, self.route[st["k"] % n], seed=self.fault.seed * 100_003 + no)
        if path is None:
            st["failed"] += 1
            st["next"] = t + self.cfg.retry_period
            return st, {}
        speed, f = self.speed, self.fault
        rng = np.random.default_rng([f.seed, no])
        if f.kind != "none" and t >= f.start and rng.random() < f.rate:
            path, speed = inject(f.kind, path, speed, self.padding, f.speed_factor)
            st["injected"] = [*st["injected"], [round(t, 6), f.kind]]
        st["plans"] += 1
        st["next"] = t + self.cfg.replan_period
        return st, {SEGMENT_TOPIC: pack(path, speed)}


class SegmentFollower:
    """Node body: the admitted segment's vertices one by one as patrol points (x, y, z, PATROL);
    a new segment restarts at its second vertex (its first is where the drone was), and at the
    last vertex the drone holds (stops)."""

    def __init__(
        self, axes: Sequence[str], *, state_topic: str, plan_topic: str, reach_radius: float = 0.6
    ):
        self.ip = [list(axes).index(a) for a in ("p_x", "p_y", "p_z")]
        self.state_topic, self.plan_topic, self.reach = state_topic, plan_topic, reach_radius

    def init(self) -> dict:
        return {"seg": None, "i": 1}

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        st = dict(st)
        seg = np.asarray(inputs[SEGMENT_TOPIC], float)
        if st["seg"] is None or not np.array_equal(seg, st["seg"]):
            st.update(seg=seg.copy(), i=1)
        P, _ = unpack(seg)
        p = np.asarray(inputs[self.state_topic], float)[self.ip]
        if st["i"] < len(P) - 1 and np.linalg.norm(p - P[st["i"]]) < self.reach:
            st["i"] += 1
        return st, {self.plan_topic: np.r_[P[st["i"]], PATROL]}


@dataclass(frozen=True)
class PlanCounts:
    """Plans of one run: produced (published), dropped by the contract per reason, injected per
    bug, failed solves; `all_injected_dropped`: the dropped plans are exactly the injected ones."""

    produced: int
    dropped: Mapping[str, int]
    injected: Mapping[str, int]
    failed: int

    @property
    def n_dropped(self) -> int:
        return sum(self.dropped.values())

    @property
    def n_injected(self) -> int:
        return sum(self.injected.values())

    @property
    def all_injected_dropped(self) -> bool:
        want = {BUG_REASON[k]: c for k, c in self.injected.items() if c}
        return {k: c for k, c in self.dropped.items() if c} == want

    def to_dict(self) -> dict[str, Any]:
        return {
            "produced": self.produced,
            "dropped": dict(self.dropped),
            "injected": dict(self.injected),
            "failed": self.failed,
        }


def plan_counts(trace: Any, padding: Padding, node: str = "planner") -> PlanCounts:
    """`PlanCounts` of a run from its trace (the dropped publishes on `SEGMENT_TOPIC`, classified
    by `Padding.reason`) and the planner node's final state."""
    from hjreach.rta.trace import DROPPED_PUBLISH

    st = trace.final_states[node]
    dropped = dict.fromkeys(REASONS, 0)
    for e in trace.of(DROPPED_PUBLISH):
        if e.data.get("topic") == SEGMENT_TOPIC:
            dropped[padding.reason(np.asarray(e.data["value"], float)) or "malformed"] += 1
    injected = dict.fromkeys(PLANNER_BUGS, 0)
    for _, kind in st["injected"]:
        injected[kind] += 1
    return PlanCounts(int(st["plans"]), dropped, injected, int(st["failed"]))


def quiet_exit(code: int = 0) -> None:
    """Exit without nanobind's "leaked" report at interpreter shutdown (exit code kept)."""
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
