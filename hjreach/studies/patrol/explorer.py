"""Safe exploration among unknown walls (appendix B.2) on the RotorPy drone: walls, sensor, AC, SC, DM.

The drone explores a bare map (the artifact's map bounds, no buildings) in which wall boxes, unknown
in advance, are drawn per episode. Nodes, all at the plant period except the DM (Δ):

- **sensor** (`WallSensor`): reads the true position from ``quad10d/state`` and publishes the
  horizontal extents of every wall it has sensed (a wall counts once its ∞-norm horizontal distance
  is within ``sense_range``; sensed walls accumulate in the node's local state) on
  ``exploration/walls``, a fixed (K, 4) array whose unsensed rows lie far away (`FAR`);
- **AC** (`ExplorerAC`): flies toward random targets in the map at ``v_cruise``, ignoring walls (an
  untrusted explorer), through a velocity PD loop on the artifact's command topic; it also
  publishes its planned velocity on ``exploration/plan``, whose AC contract is the speed cap
  |v_plan| <= v_cap (below; a plan over it is dropped and the SC takes over);
- **SC** (`ExplorationSC`): the flight study's `TrackingSC` (brakes along the velocity at a_ref_max,
  then moves slowly, tracking within the artifact's TEB) whose hand-back target is the known
  central area, and whose slow move stops (brakes again, rests) if a sensed wall comes within
  its stopping margin of the remaining segment;
- **DM**: `hjreach.rta.rta` with the hand-written predicates below.

**TTF2D** (`ttf2d`): fires when the ∞-norm horizontal distance from the drone to a sensed wall or
the map's boundary is at most d_fire = v_max·2Δ + v_max²/(2a) + TEB, or the horizontal speed exceeds
v_cap = v_max − 2Δ·a_ac (a_ac = g tan θ_max, the AC's contract tilt: the speed cannot pass v_max
before the DM acts). Why sound for the drone: at the last DM check that kept the AC the distance
exceeded d_fire; within 2Δ the drone moves at most v_max·2Δ; the SC's reference brakes from the
take-over state in at most v²/(2a) <= v_max²/(2a) (∞-norm ≤ path length); the drone stays within
the TEB of its reference per axis (∞-norm). A wall is sensed at distance ``sense_range`` >= d_fire
(the sensor runs every plant step), so no wall appears inside d_fire unannounced; a configuration
with a shorter range is refused (`ConfigError`).

**PhiSafer** (`phi_safer`): inside the central area (∞-norm within ``centre_radius`` of
``centre``), no sensed wall within d_fire + ``safer_margin``, speed below v_cap, and the artifact's
PhiSafer (its attitude gate and slow-speed condition; the centre is a free crossroads of its map).

φ_safe (the monitor, `phi_safe`): the drone's point is outside every true wall, inside the bounds,
above the ground.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.resources import data_file
from hjreach.studies.quad10d.plant import (
    APPLIED_TOPIC,
    ATTITUDE_TOPIC,
    IDX,
    ODOM_TOPIC,
    STATE_TOPIC,
    CityMap,
    PlantConfig,
    RotorPyPlant,
    Wind,
    segment_hits_boxes,
)
from hjreach.studies.quad10d.sc import SCConfig, TrackingSC, brake_step, finished_episodes

G = 9.81
WALLS_TOPIC = "exploration/walls"
PLAN_TOPIC = "exploration/plan"
MODULE = "exploration"
FAR = 1.0e6  # an unsensed wall row: a box this far away
DEFAULT_ARTIFACT = "quad10d_default.h5"

Walls = tuple[tuple[float, float, float, float], ...]  # (x_lo, y_lo, x_hi, y_hi) per wall


@dataclass(frozen=True)
class ExplorationConfig:
    """Speed cap (m/s), sensing range (m), central area (m), AC cruise (m/s) and the wall count."""

    v_max: float = 1.2
    sense_range: float = 3.0
    centre: tuple[float, float, float] = (10.5, 10.0, 2.0)
    centre_radius: float = 1.0
    safer_margin: float = 0.3
    v_cruise: float = 0.7
    max_walls: int = 6
    period: float = 0.01

    def __post_init__(self) -> None:
        if not self.v_max > 0:
            raise ConfigError("v_max", f"must be > 0 m/s, got {self.v_max}")
        if not 0 < self.v_cruise:
            raise ConfigError("v_cruise", f"must be > 0 m/s, got {self.v_cruise}")
        if not self.centre_radius > 0:
            raise ConfigError("centre_radius", f"must be > 0 m, got {self.centre_radius}")
        if int(self.max_walls) != self.max_walls or self.max_walls < 1:
            raise ConfigError("max_walls", f"must be a whole number >= 1, got {self.max_walls}")


def fire_distance(v_max: float, delta: float, a: float, teb: float) -> float:
    """d_fire = v_max·2Δ + v_max²/(2a) + TEB (m): covered before the DM acts, braking, tracking."""
    return v_max * 2.0 * delta + v_max * v_max / (2.0 * a) + teb


def speed_cap(v_max: float, delta: float, tilt: float) -> float:
    """v_cap = v_max − 2Δ·g·tan(tilt): below it, no AC command in contract passes v_max within 2Δ."""
    return v_max - 2.0 * delta * G * math.tan(tilt)


def wall_array(walls: Walls, k: int) -> np.ndarray:
    """(k, 4) rows (x_lo, y_lo, x_hi, y_hi), padded with far-away rows."""
    a = np.full((k, 4), FAR)
    if walls:
        a[: len(walls)] = np.asarray(walls, float)
    return a


def wall_distance(p: np.ndarray, walls: np.ndarray) -> float:
    """∞-norm horizontal distance from p (x, y, ...) to the nearest wall row (0 inside; inf if none)."""
    w = np.asarray(walls, float).reshape(-1, 4)
    if not w.size:
        return math.inf
    gx = np.maximum(np.maximum(w[:, 0] - p[0], p[0] - w[:, 2]), 0.0)
    gy = np.maximum(np.maximum(w[:, 1] - p[1], p[1] - w[:, 3]), 0.0)
    return float(np.min(np.maximum(gx, gy)))


def bounds_distance(p: np.ndarray, lo: Sequence[float], hi: Sequence[float]) -> float:
    """Horizontal distance from p to the map's boundary (negative outside)."""
    return float(min(p[0] - lo[0], hi[0] - p[0], p[1] - lo[1], hi[1] - p[1]))


class Geometry:
    """The predicates' constants: d_fire, v_cap, the central area, the map's bounds; see the module."""

    def __init__(self, art, cfg: ExplorationConfig, cmap: CityMap):
        self.cfg, self.art = cfg, art
        self.a = float(art.params["a_ref_max"])
        self.teb = float(art.scalars["teb_xy"])
        self.delta = float(art.delta)
        self.tilt = float(art.input_set.hi[0])
        self.d_fire = fire_distance(cfg.v_max, self.delta, self.a, self.teb)
        self.v_cap = speed_cap(cfg.v_max, self.delta, self.tilt)
        if cfg.sense_range < self.d_fire:
            raise ConfigError(
                "sense_range",
                f"{cfg.sense_range} m is shorter than the TTF2D's fire distance "
                f"v_max*2Δ + v_max²/(2a) + TEB = {self.d_fire:.3f} m (v_max {cfg.v_max}, "
                f"Δ {self.delta}, a {self.a}, TEB {self.teb:.3f}): a wall could appear inside it",
            )
        if not self.v_cap > 0:
            raise ConfigError(
                "v_max", f"{cfg.v_max} m/s leaves no speed cap after 2Δ at the AC's tilt bound"
            )
        if not cfg.v_cruise < self.v_cap:
            raise ConfigError(
                "v_cruise", f"{cfg.v_cruise} m/s is not below the speed cap {self.v_cap:.3f} m/s"
            )
        self.lo, self.hi = cmap.lo, cmap.hi
        self.ip = [art.axes.index(a) for a in ("p_x", "p_y", "p_z")]
        self.iv = [art.axes.index(a) for a in ("v_x", "v_y", "v_z")]
        self.n = len(art.axes)

    def split(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(DM state, sensed wall rows) from the DM's view vector."""
        s = np.asarray(s, float)
        return s[: self.n], s[self.n :].reshape(-1, 4)

    def clearance(self, s: np.ndarray) -> float:
        """∞-norm distance to the nearest sensed wall or the boundary."""
        x, w = self.split(s)
        p = x[self.ip]
        return min(wall_distance(p, w), bounds_distance(p, self.lo, self.hi))

    def ttf2d(self, s) -> bool:
        x, _ = self.split(s)
        v = x[self.iv]
        return bool(self.clearance(s) <= self.d_fire or math.hypot(v[0], v[1]) > self.v_cap)

    def phi_safer(self, s) -> bool:
        x, _ = self.split(s)
        p, v = x[self.ip], x[self.iv]
        c = np.asarray(self.cfg.centre, float)
        return bool(
            np.max(np.abs(p[:2] - c[:2])) <= self.cfg.centre_radius
            and self.clearance(s) > self.d_fire + self.cfg.safer_margin
            and math.hypot(v[0], v[1]) < self.v_cap
            and self.art.phi_safer(x)
        )

    def brake_clearance(self, s: np.ndarray, walls: np.ndarray, dt: float = 0.01) -> float:
        """∞-norm distance from the SC's braking reference path (from DM state s, at a) to the
        nearest of `walls`, minus the TEB: what P2a needs positive at a take-over."""
        x = np.asarray(s, float)
        p, v = x[self.ip][:2].copy(), x[self.iv][:2].copy()
        d = wall_distance(p, walls)
        while np.any(v):
            p, v = brake_step(p, v, self.a, dt)
            d = min(d, wall_distance(p, walls))
        return d - self.teb


class WallSensor:
    """Node body: accumulates the walls within range of the true position and publishes them."""

    def __init__(self, walls: Walls, cfg: ExplorationConfig, ip: Sequence[int]):
        self.walls = np.asarray(walls, float).reshape(-1, 4)
        self.cfg, self.ip = cfg, list(ip)

    def init(self) -> dict:
        return {"sensed": []}

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        p = np.asarray(inputs[STATE_TOPIC], float)[self.ip]
        sensed = list(st["sensed"])
        for k, w in enumerate(self.walls):
            if k not in sensed and wall_distance(p, w[None, :]) <= self.cfg.sense_range:
                sensed.append(k)
        rows = tuple(tuple(float(c) for c in self.walls[k]) for k in sensed)
        return {"sensed": sensed}, {WALLS_TOPIC: wall_array(rows, self.cfg.max_walls)}


@dataclass(frozen=True)
class ACFault:
    """The explorer's fault from ``start`` s: "none", "bias" (tilt offset, rad), "overspeed" (plans
    and flies ``factor`` × v_max) or "nan" (NaN commands)."""

    kind: str = "none"
    start: float = 0.0
    bias: tuple[float, float] = (0.0, 0.0)
    factor: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in AC_FAULTS:
            raise ConfigError("fault.kind", f"must be one of {AC_FAULTS}, got {self.kind!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "start": float(self.start),
            "bias": list(self.bias),
            "factor": float(self.factor),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ACFault:
        return cls(
            str(d["kind"]),
            float(d.get("start", 0.0)),
            tuple(float(b) for b in d.get("bias", (0.0, 0.0))),
            float(d.get("factor", 1.0)),
        )


AC_FAULTS: tuple[str, ...] = ("none", "bias", "overspeed", "nan")


class ExplorerAC:
    """Node body: random targets at ``v_cruise`` through a velocity PD loop (see the module)."""

    def __init__(
        self,
        cfg: ExplorationConfig,
        art,
        cmap: CityMap,
        fault: ACFault,
        seed: int,
        kT: float,
        first: Sequence[tuple[float, float]] = (),
    ):
        self.cfg, self.fault, self.kT = cfg, fault, kT
        self.tilt = float(art.input_set.hi[0])
        self.lo, self.hi = np.asarray(art.input_set.lo, float), np.asarray(art.input_set.hi, float)
        rng = np.random.default_rng(seed)
        m = 0.5
        self.targets = np.c_[
            rng.uniform(cmap.lo[0] + m, cmap.hi[0] - m, 64),
            rng.uniform(cmap.lo[1] + m, cmap.hi[1] - m, 64),
        ]
        if len(first):  # the explorer's first goals (e.g. the unknown rooms behind the walls)
            self.targets = np.r_[np.asarray(first, float).reshape(-1, 2), self.targets]

    def init(self) -> dict:
        return {"k": 0, "t": 0.0, "leg_t": 0.0}

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        o = np.asarray(inputs[ODOM_TOPIC], float)
        p, v = o[0:3], o[3:6]
        st = dict(st)
        f, t = self.fault, st["t"]
        on = f.kind != "none" and t >= f.start
        tgt = self.targets[st["k"] % len(self.targets)]
        if np.linalg.norm(tgt - p[:2]) < 1.0 or st["leg_t"] > 15.0:
            st["k"], st["leg_t"] = st["k"] + 1, 0.0
            tgt = self.targets[st["k"] % len(self.targets)]
        d = tgt - p[:2]
        speed = self.cfg.v_cruise * (f.factor if on and f.kind == "overspeed" else 1.0)
        vd = d / max(float(np.linalg.norm(d)), 1e-9) * speed
        acc = 1.5 * (vd - v[:2])
        th = np.arctan(acc / G)
        if on and f.kind == "bias":
            th = th + np.asarray(f.bias)
        uT = (G + 2.0 * (self.cfg.centre[2] - p[2]) - 2.5 * v[2]) / self.kT
        cmd = np.clip(np.r_[th, uT], self.lo, self.hi)
        if on and f.kind == "nan":
            cmd = np.full(3, np.nan)
        st["t"] = t + self.cfg.period
        st["leg_t"] += self.cfg.period
        return st, {"cmd": cmd, PLAN_TOPIC: np.r_[vd, 0.0]}


class ExplorationSC(TrackingSC):
    """`TrackingSC` with the central area as its hand-back target and a stop on a sensed wall."""

    def __init__(self, art, cfg: SCConfig, box, geo: Geometry, **topics: str):
        super().__init__(art, cfg, box, **topics)
        self.geo = geo
        # stop margin around the remaining slow segment: TEB + slow braking + one step (∞-norm)
        self.margin = geo.teb + cfg.v_slow**2 / (2 * self.a_xy) + cfg.v_slow * cfg.period + 0.05
        self.walls = np.zeros((0, 4))

    def init(self) -> dict:
        return {**super().init(), "blocked": 0}

    def _blocked(self, a: np.ndarray, b: np.ndarray) -> bool:
        w = self.walls[self.walls[:, 0] < FAR / 2]
        if not w.size:
            return False
        lo = np.c_[w[:, :2] - self.margin, np.full(len(w), -np.inf)]
        hi = np.c_[w[:, 2:] + self.margin, np.full(len(w), np.inf)]
        return bool(segment_hits_boxes(a, b, lo, hi).any())

    def handback_point(self, p: np.ndarray) -> np.ndarray:
        c = np.asarray(self.geo.cfg.centre, float)
        return c.copy() if not self._blocked(p, c) else p.copy()

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        self.walls = np.asarray(inputs[WALLS_TOPIC], float).reshape(-1, 4)
        moving = st["phase"] == "move" and st["goal"] is not None and st["p_ref"] is not None
        if moving and self._blocked(st["p_ref"], st["goal"]):  # a wall sensed on the way: stop
            st = {**st, "phase": "brake", "goal": None, "blocked": st["blocked"] + 1}
        st, out = super().step(st, inputs)
        cmd_topic = self.topics[3]
        return st, {cmd_topic: out[cmd_topic], PLAN_TOPIC: np.r_[st["v_ref"][:2], 0.0]}


@dataclass(frozen=True)
class RunSpec:
    """One flight: stack ("rta" or "ac"), start, walls, fault, wind, horizon (s), AC seed."""

    stack: str = "rta"
    start: tuple[float, float, float] = (10.5, 10.0, 2.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    walls: Walls = ()
    fault: ACFault = field(default_factory=ACFault)
    wind: Wind = field(default_factory=Wind)
    horizon: float = 10.0
    seed: int = 0
    targets: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.stack not in ("rta", "ac"):
            raise ConfigError("stack", f"must be 'rta' or 'ac', got {self.stack!r}")
        if not self.horizon > 0:
            raise ConfigError("horizon", f"must be > 0 s, got {self.horizon}")


@dataclass(frozen=True)
class RunResult:
    """Figures of one flight (s, m): collisions, φ_safe exits, switches, take-overs and their P2a
    margins (braking-reference clearance minus TEB to the true walls; flown clearance under SC)."""

    stack: str
    duration: float
    collisions: int
    collision_time: float | None
    phi_safe_exits: int
    ac_share: float
    switches: int
    contained: int
    takeovers: int
    handed_back: int
    stopped_on_wall: int
    sensed: int
    min_brake_margin: float | None
    brake_margins: tuple[float, ...]
    min_sc_clearance: float | None
    closest_approach: float
    d_fire: float
    trajectory: np.ndarray
    switch_points: list[tuple[float, float, str]]
    walls_sensed: Walls
    sc_episodes: tuple[tuple[float, float, bool], ...] = ()  # (t_start, t_end, handed_back)


class ExplorationStudy:
    """Loads the artifact once; builds and flies exploration runs (see the module docstring)."""

    def __init__(self, artifact: str | Path | None = None, cfg: ExplorationConfig | None = None):
        from hjreach.rta import load_artifact

        self.path = Path(artifact) if artifact is not None else data_file(DEFAULT_ARTIFACT)
        self.art = load_artifact(self.path)
        self.cfg = cfg or ExplorationConfig()
        m = CityMap.from_meta(self.art.artifact.meta["map"], source=str(self.path))
        self.bare = CityMap(m.lo, m.hi, (), ())
        self.geo = Geometry(self.art, self.cfg, self.bare)
        p = self.art.params
        self.plant_cfg = PlantConfig(
            kT=float(p["kT"]), d1=float(p["d1"]), period=self.art.ac_period
        )
        self.cmd_topic = self.art.input_topic

    def world(self, walls: Walls) -> CityMap:
        """The bare map with the episode's walls as full-height boxes."""
        boxes = tuple(((w[0], w[1], self.bare.lo[2]), (w[2], w[3], self.bare.hi[2])) for w in walls)
        return CityMap(
            self.bare.lo, self.bare.hi, boxes, tuple(f"wall{i}" for i in range(len(walls)))
        )

    def phi_safe(self, walls: Walls):
        """φ_safe on the DM view: the point outside every true wall, inside bounds, above ground."""
        w = np.asarray(walls, float).reshape(-1, 4)
        geo = self.geo

        def phi(s) -> bool:
            x, _ = geo.split(s)
            if not np.all(np.isfinite(x)):
                return False
            p = x[geo.ip]
            inside = bounds_distance(p, geo.lo, geo.hi) > 0 and p[2] > geo.lo[2]
            return bool(inside and (not w.size or wall_distance(p, w) > 0))

        return phi

    def build(self, spec: RunSpec):
        """(system, continuous plant, plant, SC body) for one run."""
        from hjreach.rta import Contract, RTASystem, Topic, node, rta

        cfg, art, geo = self.cfg, self.art, self.geo
        if len(spec.walls) > cfg.max_walls:
            raise ConfigError("walls", f"at most {cfg.max_walls} walls, got {len(spec.walls)}")
        plant = RotorPyPlant(
            replace(self.plant_cfg, wind=spec.wind),
            self.world(spec.walls),
            art.axes,
            cmd_topic=self.cmd_topic,
        )
        n = len(art.axes)
        hover = [0.0, 0.0, G / self.plant_cfg.kT]
        sc_box = art.sc_input_set or art.input_set
        tps = {
            t.name: t
            for t in (
                Topic(STATE_TOPIC, np.zeros(n)),
                Topic(ATTITUDE_TOPIC, np.zeros(4)),
                Topic(ODOM_TOPIC, np.r_[np.zeros(6), [0, 0, 0, 1.0], np.zeros(3)]),
                Topic(APPLIED_TOPIC, hover),
                Topic(self.cmd_topic, hover, assumes=sc_box),
                Topic(WALLS_TOPIC, wall_array((), cfg.max_walls)),
                Topic(PLAN_TOPIC, np.zeros(3)),
            )
        }
        acb = ExplorerAC(
            cfg, art, self.bare, spec.fault, spec.seed, self.plant_cfg.kT, spec.targets
        )

        class _AC:  # the AC body under the command topic's real name
            def init(_self):
                return acb.init()

            def step(_self, st, inputs):
                st, out = acb.step(st, inputs)
                return st, {self.cmd_topic: out["cmd"], PLAN_TOPIC: out[PLAN_TOPIC]}

        scb = ExplorationSC(
            art,
            SCConfig(period=art.sc_period),
            sc_box,
            geo,
            state_topic=STATE_TOPIC,
            attitude_topic=ATTITUDE_TOPIC,
            applied_topic=APPLIED_TOPIC,
            cmd_topic=self.cmd_topic,
        )
        outs = [tps[self.cmd_topic], tps[PLAN_TOPIC]]
        ac_node = node(
            period=cfg.period,
            subscribes=[tps[ODOM_TOPIC]],
            publishes=outs,
            name="exploration.AC",
            role="controller",
        )(_AC())
        sc_node = node(
            period=art.sc_period,
            subscribes=[
                tps[STATE_TOPIC],
                tps[ATTITUDE_TOPIC],
                tps[APPLIED_TOPIC],
                tps[WALLS_TOPIC],
            ],
            publishes=outs,
            name="exploration.SC",
            role="controller",
        )(scb)
        sensor = node(
            period=cfg.period,
            subscribes=[tps[STATE_TOPIC]],
            publishes=[tps[WALLS_TOPIC]],
            name="exploration.sensor",
            role="sensor",
        )(WallSensor(spec.walls, cfg, geo.ip))
        cap = geo.v_cap
        if spec.stack == "rta":
            phi_safer, ttf2d = geo.phi_safer, geo.ttf2d
            assumes = {
                self.cmd_topic: art.input_set,
                PLAN_TOPIC: Contract(predicate=lambda u: bool(math.hypot(u[0], u[1]) <= cap)),
            }
        else:  # the unprotected stack: the AC in control from t = 0, no speed contract
            phi_safer, ttf2d = (lambda s: True), (lambda s: False)
            assumes = {self.cmd_topic: art.input_set}
        mod = rta(
            MODULE,
            ac_node,
            sc_node,
            art.delta,
            phi_safer,
            ttf2d,
            phi_safe=self.phi_safe(spec.walls),
            state_of=lambda tp: np.r_[tp[STATE_TOPIC], np.ravel(tp[WALLS_TOPIC])],
            subscribes=[WALLS_TOPIC],
            artifact=art,
            ac_assumes=assumes,
        )
        system = RTASystem([mod], nodes=[sensor], topics=list(tps.values()))
        cp = plant.continuous_plant(plant.initial_state(spec.start, spec.velocity))
        return system, cp, plant, scb

    def run(self, spec: RunSpec, *, record: bool = False) -> tuple[RunResult, Any]:
        """Fly one run to the horizon or the first collision; returns (figures, trace); with
        `record`, the trace keeps the topics (for MCAP export)."""
        from hjreach.rta import Executor

        system, cp, plant, _scb = self.build(spec)
        hit: dict[str, float | None] = {"t": None}
        traj: list[np.ndarray] = []
        orig = plant.advance

        def advance(x, inputs, dt):
            y = orig(x, inputs, dt)
            traj.append(np.r_[y[IDX["t"]], y[IDX["x"]]])
            if hit["t"] is None and plant.collided(y):
                hit["t"] = float(y[IDX["t"]][0])
            return y

        cp = replace(cp, advance=advance)
        trace = Executor(system, plant=cp, record_topics=record).run(
            spec.horizon, stop_when=lambda tp: hit["t"] is not None
        )
        return self._figures(spec, trace, plant, np.asarray(traj).reshape(-1, 4), hit["t"]), trace

    def _figures(self, spec, trace, plant, traj, t_hit) -> RunResult:
        from hjreach.rta.trace import CONTAINED_FAULT

        dur = (trace.end_ns - trace.start_ns) / 1e9
        walls = np.asarray(spec.walls, float).reshape(-1, 4)
        sw = trace.switches(MODULE)
        eps = (
            finished_episodes(trace.final_states["exploration.SC"], dur)
            if spec.stack == "rta"
            else []
        )
        margins, flown = [], []
        for e in eps:
            if walls.size:
                margins.append(self.geo.brake_clearance(np.asarray(e["start"]), walls))
                seg = traj[(traj[:, 0] >= e["t_start"]) & (traj[:, 0] <= e["t_end"] + 1e-9)]
                if len(seg):
                    flown.append(min(wall_distance(q, walls) for q in seg[:, 1:]))
        points = []
        for ev in sw:
            k = int(np.searchsorted(traj[:, 0], ev.time)) if len(traj) else 0
            q = traj[min(k, len(traj) - 1), 1:] if len(traj) else np.asarray(spec.start)
            points.append((float(q[0]), float(q[1]), str(getattr(ev, "detail", ""))))
        sensed = trace.final_states["exploration.sensor"]["sensed"]
        x = trace.final_states["rotorpy"]
        return RunResult(
            stack=spec.stack,
            duration=dur,
            collisions=int(t_hit is not None),
            collision_time=t_hit,
            phi_safe_exits=len([e for e in trace.violations if e.source == MODULE]),
            ac_share=trace.time_in_ac(MODULE) / dur if dur > 0 else 0.0,
            switches=len(sw),
            contained=len(trace.of(CONTAINED_FAULT)),
            takeovers=len(eps),
            handed_back=sum(bool(e["handed_back"]) for e in eps),
            stopped_on_wall=int(trace.final_states["exploration.SC"].get("blocked", 0)),
            sensed=len(sensed),
            min_brake_margin=min(margins) if margins else None,
            brake_margins=tuple(float(m) for m in margins),
            min_sc_clearance=min(flown) if flown else None,
            closest_approach=float(x[IDX["clear_min"]][0]),
            d_fire=self.geo.d_fire,
            trajectory=traj,
            switch_points=points,
            walls_sensed=tuple(tuple(float(c) for c in walls[k]) for k in sensed),
            sc_episodes=tuple(
                (float(e["t_start"]), float(e["t_end"]), bool(e["handed_back"])) for e in eps
            ),
        )


def draw_walls(
    rng: np.random.Generator,
    geo: Geometry,
    cfg: ExplorationConfig,
    count: tuple[int, int] = (2, 5),
    size: tuple[float, float] = (1.0, 4.0),
) -> Walls:
    """Random wall boxes in the bare map, each clear of the central area by d_fire + 1 m (so that
    PhiSafer can hold there) and inside the bounds."""
    c = np.asarray(cfg.centre[:2], float)
    keep = cfg.centre_radius + geo.d_fire + cfg.safer_margin + 0.5
    out: list[tuple[float, float, float, float]] = []
    n = int(rng.integers(count[0], count[1] + 1))
    for _ in range(2000):
        if len(out) >= min(n, cfg.max_walls):
            break
        w, h = rng.uniform(*size, size=2)
        x0 = rng.uniform(geo.lo[0] + 1.0, geo.hi[0] - 1.0 - w)
        y0 = rng.uniform(geo.lo[1] + 1.0, geo.hi[1] - 1.0 - h)
        box = (float(x0), float(y0), float(x0 + w), float(y0 + h))
        if wall_distance(np.r_[c, 0.0], np.asarray([box])) > keep:
            out.append(box)
    return tuple(out)


def behind_walls(walls: Walls, cfg: ExplorationConfig, lo, hi, m: float = 0.5):
    """Per wall, a goal past it seen from the centre (the straight leg there crosses the wall)."""
    c = np.asarray(cfg.centre[:2], float)
    out = []
    for w in walls:
        wc = np.array([(w[0] + w[2]) / 2, (w[1] + w[3]) / 2])
        t = np.clip(wc + 0.5 * (wc - c), [lo[0] + m, lo[1] + m], [hi[0] - m, hi[1] - m])
        out.append((float(t[0]), float(t[1])))
    return tuple(out)
