"""The composed surveillance stack (SOTER Figure 2c): planner ∥ battery module ∥ motion primitives.

Topics are chained so that the outputs stay disjoint (§4.1): the planner publishes
``patrol/plan``; the battery module (AC: forward it, SC: a landing plan) publishes
``battery/plan``; the motion-primitive module (AC: SE3 on that plan, `PlanAC`; SC: the quad study's
tracking SC) publishes the artifact's command topic, which the RotorPy plant (with the charge,
`BatteryPlant`) applies. `RTASystem` checks the composition at construction: a stack wired so that
two units publish one topic is refused (`miswired_system`, tests/test_patrol.py).

Per module the stack is "rta" (AC, SC and the artifact's DM), "ac" (the AC alone: PhiSafer ≡ True,
TTF2D ≡ False) or "sc" (PhiSafer ≡ False). The battery module may start in AC mode
(`Executor.run(initial_modes=)`): an episode is a slice of a mission whose battery module handed the
planner control at a full charge long before (φ_safer = b > 0.85), and the start check refuses a
start in TTF2D.

The battery module resumes in AC mode where its rule allows (`starts_in_ac`). A run ends at the horizon, at a collision, when the battery is empty (b ≤ 0), or at touchdown (the
landing plan applied, the drone over its spot: within `TOUCH_XY` horizontally and `TOUCH_Z` vertically,
slower than `TOUCH_SPEED`; the final descent from there is the certified one the touchdown charge
pays for). The horizontal tolerance is the tracking SC's: under a 1 m/s wind it holds the spot with
a steady 0.2-0.25 m offset (measured), so a tighter test would let the drone hover until empty.

    study = PatrolStudy();  fig, trace = study.run(PatrolSpec(b0=0.02));  print(fig.row())

``python -m hjreach.studies.patrol.stack`` flies one patrol per stack and draws it
(``--figures DIR``); ``python -m hjreach.studies.patrol.rules`` is the battery rules' comparison.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.resources import data_file
from hjreach.rta.module import AC, SC
from hjreach.studies.patrol.battery import (
    BATTERY_TOPIC,
    DEFAULT_BATTERY_ARTIFACT,
    RULES,
    BatteryPlant,
    Drain,
    ForwardPlan,
    LandingSC,
    LandingSpots,
    check_thrust_bound,
    power_model,
    touchdown_charge,
)
from hjreach.studies.patrol.motion import FLOWN, Descent, PlanAC
from hjreach.studies.patrol.planner import (
    LANDING,
    PATROL,
    PlannerConfig,
    WaypointPlanner,
    plan_contract,
)
from hjreach.studies.patrol.sampling import (
    SEGMENT_TOPIC,
    SPEED,
    Padding,
    PlannerFault,
    SamplingConfig,
    SamplingPlanner,
    SegmentFollower,
    pack,
)
from hjreach.studies.quad10d import scenario as quad
from hjreach.studies.quad10d.ac import Fault, FaultyAC
from hjreach.studies.quad10d.plant import (
    APPLIED_TOPIC,
    ATTITUDE_TOPIC,
    ODOM_TOPIC,
    STATE_TOPIC,
    RotorPyPlant,
    Wind,
)
from hjreach.studies.quad10d.sc import TrackingSC, finished_episodes

PLAN_TOPIC = "patrol/plan"
SAFE_PLAN_TOPIC = "battery/plan"
BATTERY, MOTION, PLANNER = "battery", "motion", "planner"
STACKS = ("rta", "ac", "sc")
TOUCH_XY, TOUCH_Z, TOUCH_SPEED = 0.5, 0.2, 0.3


@dataclass(frozen=True)
class PatrolSpec:
    """One episode: per-module stacks, battery rule, start (m, m/s, charge), horizon (s), wind,
    the motion AC's fault, the drain and the planner's waypoint order (None: the study's).
    planner: None flies the waypoint planner; a `PlannerFault` (kind "none" for no bug) the RRT*
    sampling planner (`hjreach.studies.patrol.sampling`) with that bug. contracts: False drops the
    plan topics' contracts (the unprotected planner stack)."""

    battery: str = "rta"
    motion: str = "rta"
    rule: str = "altitude"
    start: tuple[float, float, float] = (10.5, 5.0, 2.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    b0: float = 0.02
    horizon: float = 30.0
    wind: Wind = field(default_factory=Wind)
    fault: Fault = field(default_factory=Fault)
    drain: Drain = field(default_factory=Drain)
    waypoints: tuple[tuple[float, float, float], ...] | None = None
    planner: PlannerFault | None = None
    contracts: bool = True

    def __post_init__(self) -> None:
        for what in ("battery", "motion"):
            if getattr(self, what) not in STACKS:
                raise ConfigError(what, f"must be one of {STACKS}, got {getattr(self, what)!r}")
        if self.rule not in RULES:
            raise ConfigError("rule", f"must be one of {list(RULES)}, got {self.rule!r}")
        if not self.horizon > 0:
            raise ConfigError("horizon", f"must be > 0 s, got {self.horizon}")


@dataclass(frozen=True)
class PatrolResult:
    """Measured figures of one episode (s, m, charge fractions)."""

    battery: str
    motion: str
    rule: str
    duration: float
    landed: bool
    landing_start: float | None  # the battery DM's take-over (s), None if it never took over
    touchdown_charge: float | None  # b at the spot minus T_max(spot altitude)
    min_reserve_margin: float  # min over the flight of b - T_max(h) (< 0: battery φ_safe left)
    battery_exits: int
    motion_exits: int
    collisions: int
    empty: bool
    visited: int
    ac_share_battery: float
    ac_share_motion: float
    switches_battery: int
    switches_motion: int
    sc_episodes: int
    handed_back: int
    open_at_end: int
    dropped_plans: int
    landing_time: float | None  # s from the battery's take-over to touchdown (None: no touchdown)
    wall_s: float

    def row(self) -> str:
        td = "-" if self.touchdown_charge is None else f"{self.touchdown_charge:.5f}"
        ls = "-" if self.landing_start is None else f"{self.landing_start:.1f}"
        return (
            f"{self.battery:<3}/{self.motion:<3} {self.rule:<8} {self.duration:>6.1f} {ls:>6} "
            f"{td:>9} {self.min_reserve_margin:>9.5f} {self.battery_exits:>4} {self.motion_exits:>4} "
            f"{self.collisions:>4} {self.visited:>3} {100 * self.ac_share_battery:>6.1f} "
            f"{100 * self.ac_share_motion:>6.1f} {self.sc_episodes:>4} {self.handed_back:>4} "
            f"{self.wall_s:>6.1f}"
        )


HEADER = (
    "bat/mot rule      dur_s land_s touch_chg min_margin bexit mexit coll vis bat_ac mot_ac "
    "SCep back wall_s"
)


class PatrolStudy:
    """Loads both artifacts once and builds/runs episodes (module docstring)."""

    def __init__(
        self,
        motion_artifact: str | Path | None = None,
        battery_artifact: str | Path | None = None,
        *,
        landing_z: float = 1.0,
        descent: Descent = FLOWN,
        sampling: SamplingConfig | None = None,
    ):
        from hjreach.rta import load_artifact

        self.quad = quad.Study(motion_artifact)
        self.art = self.quad.art
        self.bpath = (
            Path(battery_artifact)
            if battery_artifact is not None
            else data_file(DEFAULT_BATTERY_ARTIFACT)
        )
        self.batt = load_artifact(self.bpath)
        if abs(self.batt.delta - self.art.delta) > 1e-12:
            raise ConfigError(
                "battery artifact",
                f"Δ = {self.batt.delta} s differs from the motion artifact's {self.art.delta} s",
                source=str(self.bpath),
            )
        self.model = power_model(self.batt)
        self.max_thrust = check_thrust_bound(
            self.model, self.quad.plant_cfg.kT, self.quad.sc_box, self.batt
        )
        self.spots = LandingSpots(self.art, landing_z)
        self.descent = descent.no_slower_than(
            Descent.from_battery(self.batt.params), str(self.bpath)
        )
        m = self.quad.map
        self.plan_box = (m.lo, m.hi)
        self.waypoints = tuple(self.quad.ac_cfg.waypoints)
        self._ip = [self.art.axes.index(a) for a in ("p_x", "p_y", "p_z")]
        self.sampling = sampling or SamplingConfig()
        self.padding = Padding.from_artifact(self.art)

    # ------------------------------------------------------------------ topics and units
    def topics(self, spec: PatrolSpec | None = None):
        """The stack's topics; with a sampling planner also its segment topic (a hold at the
        start until the first plan). Contracts unless ``spec.contracts`` is False."""
        from hjreach.rta import Topic

        on = spec is None or spec.contracts
        contract = plan_contract(self.art, *self.plan_box) if on else None
        first = np.r_[self.waypoints[0], PATROL]
        tps = [
            *self.quad.topics(),
            Topic(BATTERY_TOPIC, [1.0, 0.0]),
            Topic(PLAN_TOPIC, first, assumes=contract),
            Topic(SAFE_PLAN_TOPIC, first, assumes=contract),
        ]
        if spec is not None and spec.planner is not None:
            hold = pack([spec.start, spec.start], self.padding.speed)
            seg = self.padding.contract() if on else None
            tps.append(Topic(SEGMENT_TOPIC, hold, assumes=seg))
        return tps

    def _predicates(self, stack: str, art, ttf2d_set: str = "ttf2d"):
        if stack == "rta":
            return art.phi_safer, (lambda s, _n=ttf2d_set: art.holds(_n, s))
        if stack == "ac":
            return (lambda s: True), (lambda s: False)
        return (lambda s: False), (lambda s: False)

    def _motion_predicates(self, stack: str):
        """The motion DM's predicates on (state, plan kind). With the RTA, a landing plan makes
        TTF2D true and PhiSafer false: the landing is flown by the tracking SC (to the spot, at its
        slow speed), so the battery SC's promise (P2a: it lands inside the reserve) rests on
        certified controllers only, never on the untrusted AC following the plan (a frozen or
        biased AC would hover on until the battery is empty)."""
        art = self.art
        if stack != "rta":
            safer, ttf = self._predicates(stack, art)
            return (lambda s: safer(s[:-1])), (lambda s: ttf(s[:-1]))

        def phi_safer(s):
            return s[-1] != LANDING and bool(art.phi_safer(s[:-1]))

        def ttf2d(s):
            return s[-1] == LANDING or bool(art.ttf2d(s[:-1]))

        return phi_safer, ttf2d

    def _sampling_nodes(self, spec: PatrolSpec, tps: dict, wps) -> list:
        """The RRT* planner (node "planner") and its segment follower (node "follower")."""
        from hjreach.rta import node

        cfg = self.sampling
        route = PlannerConfig(wps, hub=self.quad.ac_cfg.hub).route()
        planner = node(
            period=cfg.period,
            subscribes=[tps[STATE_TOPIC]],
            publishes=[tps[SEGMENT_TOPIC]],
            name="planner",
            role="app",
        )(
            SamplingPlanner(
                route, self.padding, cfg, spec.planner, self.art.axes, state_topic=STATE_TOPIC
            )
        )
        follower = node(
            period=self.quad.ac_cfg.period,
            subscribes=[tps[STATE_TOPIC], tps[SEGMENT_TOPIC]],
            publishes=[tps[PLAN_TOPIC]],
            name="follower",
            role="app",
        )(SegmentFollower(self.art.axes, state_topic=STATE_TOPIC, plan_topic=PLAN_TOPIC))
        return [planner, follower]

    def units(self, spec: PatrolSpec, tps: dict, plant: RotorPyPlant):
        """([planner nodes], battery module, motion module) for one episode."""
        from hjreach.rta import node, rta

        art, cmd = self.art, self.quad.cmd_topic
        wps = spec.waypoints or self.waypoints
        sampling = spec.planner is not None
        planners = self._sampling_nodes(spec, tps, wps) if sampling else []
        planner = node(
            period=self.quad.ac_cfg.period,
            subscribes=[tps[STATE_TOPIC]],
            publishes=[tps[PLAN_TOPIC]],
            name="planner",
            role="app",
        )(
            WaypointPlanner(
                PlannerConfig(wps, hub=self.quad.ac_cfg.hub, period=self.quad.ac_cfg.period),
                art.axes,
                state_topic=STATE_TOPIC,
                plan_topic=PLAN_TOPIC,
            )
        )
        b_ac = node(
            period=self.batt.ac_period,
            subscribes=[tps[PLAN_TOPIC]],
            publishes=[tps[SAFE_PLAN_TOPIC]],
            name="battery.AC",
            role="controller",
        )(ForwardPlan(PLAN_TOPIC, SAFE_PLAN_TOPIC))
        b_sc = node(
            period=self.batt.sc_period,
            subscribes=[tps[STATE_TOPIC]],
            publishes=[tps[SAFE_PLAN_TOPIC]],
            name="battery.SC",
            role="controller",
        )(LandingSC(self.spots, self._ip, state_topic=STATE_TOPIC, out_topic=SAFE_PLAN_TOPIC))
        safer, ttf = self._predicates(spec.battery, self.batt, RULES[spec.rule])
        battery = rta(
            BATTERY,
            b_ac,
            b_sc,
            self.batt.delta,
            safer,
            ttf,
            phi_safe=self.batt.phi_safe,
            state_of=lambda tp: tp[BATTERY_TOPIC],
            subscribes=[tps[BATTERY_TOPIC]],
        )
        acb = PlanAC(
            replace(self.quad.ac_cfg, waypoints=wps),
            plant.qp,
            self.quad.box,
            self.descent,
            kT=self.quad.plant_cfg.kT,
            odom_topic=ODOM_TOPIC,
            plan_topic=SAFE_PLAN_TOPIC,
            cmd_topic=cmd,
            speed_of=(lambda inp: inp[SEGMENT_TOPIC][SPEED]) if sampling else None,
        )
        body: Any = (
            FaultyAC(acb, spec.fault, self.quad.map, art=art) if spec.fault.kind != "none" else acb
        )
        m_ac = node(
            period=self.quad.ac_cfg.period,
            subscribes=[
                tps[ODOM_TOPIC],
                tps[SAFE_PLAN_TOPIC],
                *([tps[SEGMENT_TOPIC]] if sampling else []),
            ],
            publishes=[tps[cmd]],
            name="motion.AC",
            role="controller",
        )(body)
        scb = TrackingSC(
            art,
            replace(self.quad.sc_cfg, mission=spec.motion == "sc", waypoints=wps),
            self.quad.sc_box,
            state_topic=STATE_TOPIC,
            attitude_topic=ATTITUDE_TOPIC,
            applied_topic=APPLIED_TOPIC,
            cmd_topic=cmd,
            landing_topic=SAFE_PLAN_TOPIC,
            landing_kind=LANDING,
        )
        m_sc = node(
            period=self.quad.sc_cfg.period,
            subscribes=[
                tps[STATE_TOPIC],
                tps[ATTITUDE_TOPIC],
                tps[APPLIED_TOPIC],
                tps[SAFE_PLAN_TOPIC],
            ],
            publishes=[tps[cmd]],
            name="motion.SC",
            role="controller",
        )(scb)
        safer, ttf = self._motion_predicates(spec.motion)
        motion = rta(
            MOTION,
            m_ac,
            m_sc,
            art.delta,
            safer,
            ttf,
            phi_safe=lambda s: self.quad.phi_safe(s[:-1]),
            state_of=lambda tp: np.r_[tp[STATE_TOPIC], tp[SAFE_PLAN_TOPIC][3]],
            artifact=art,
            ac_assumes={cmd: self.quad.box},
        )
        return planners or [planner], battery, motion

    def build(self, spec: PatrolSpec):
        """(system, continuous plant, battery plant) for one episode."""
        from hjreach.rta import RTASystem

        inner = RotorPyPlant(
            replace(self.quad.plant_cfg, wind=spec.wind),
            self.quad.map,
            self.art.axes,
            cmd_topic=self.quad.cmd_topic,
        )
        tps = {t.name: t for t in self.topics(spec)}
        planners, battery, motion = self.units(spec, tps, inner)
        system = RTASystem([battery, motion], nodes=planners, topics=list(tps.values()))
        bp = BatteryPlant(inner, self.model, spec.drain, self.quad.plant_cfg.kT)
        x0 = bp.initial_state(inner.initial_state(spec.start, spec.velocity), spec.b0)
        return system, bp.continuous_plant(x0), bp

    # ------------------------------------------------------------------ running
    def run(self, spec: PatrolSpec, *, record: bool = False) -> tuple[PatrolResult, Any]:
        """Run one episode; returns (figures, trace)."""
        from hjreach.rta import Executor

        system, cp, bp = self.build(spec)
        end = {"collision": False, "empty": False, "touch": None}
        margin = {"min": np.inf}
        t_max = self.batt.tables["t_max"]
        hs = np.linspace(t_max.grid.lo[0], t_max.grid.hi[0], t_max.grid.shape[0])
        reserve = np.asarray(t_max.values, float).ravel()
        clock = {"t": 0.0}
        dt = self.quad.plant_cfg.period

        def stop(topics) -> bool:
            clock["t"] += dt
            b, h = (float(v) for v in topics[BATTERY_TOPIC])
            margin["min"] = min(margin["min"], b - float(np.interp(h, hs, reserve)))
            plan = np.asarray(topics[SAFE_PLAN_TOPIC], float)
            s = np.asarray(topics[STATE_TOPIC], float)
            if plan[3] == LANDING and end["touch"] is None:
                p, v = s[self._ip], s[[self.art.axes.index(a) for a in ("v_x", "v_y", "v_z")]]
                d = p - plan[:3]
                over = np.linalg.norm(d[:2]) <= TOUCH_XY and abs(d[2]) <= TOUCH_Z
                if over and np.linalg.norm(v) <= TOUCH_SPEED:
                    end["touch"] = (clock["t"], b, float(p[2]))
            if b <= 0:
                end["empty"] = True
            return end["collision"] or end["empty"] or end["touch"] is not None

        orig = cp.advance

        def advance(x, inputs, dt_):
            y = orig(x, inputs, dt_)
            if not end["collision"] and bp.collided(y):
                end["collision"] = True
            return y

        cp = replace(cp, advance=advance)
        modes = {BATTERY: AC} if self.starts_in_ac(spec) else {}
        t0 = time.perf_counter()
        trace = Executor(system, plant=cp, record_topics=record).run(
            spec.horizon, stop_when=stop, initial_modes=modes
        )
        wall = time.perf_counter() - t0
        return self._figures(spec, trace, end, margin["min"], wall), trace

    def _figures(self, spec, trace, end, min_margin, wall) -> PatrolResult:
        from hjreach.rta.trace import DROPPED_PUBLISH

        dur = (trace.end_ns - trace.start_ns) / 1e9
        viol = trace.violations
        sw_b, sw_m = trace.switches(BATTERY), trace.switches(MOTION)
        take = [e.time for e in sw_b if e.data["to"] == SC]
        eps = finished_episodes(trace.final_states["motion.SC"], dur) if spec.motion != "ac" else []
        back = sum(e["handed_back"] for e in eps)
        touch = end["touch"]
        plans = [
            e
            for e in trace.of(DROPPED_PUBLISH)
            if e.data.get("topic") in (PLAN_TOPIC, SAFE_PLAN_TOPIC, SEGMENT_TOPIC)
        ]
        return PatrolResult(
            battery=spec.battery,
            motion=spec.motion,
            rule=spec.rule,
            duration=dur,
            landed=touch is not None,
            landing_start=take[0]
            if take
            else (0.0 if trace.initial_modes.get(BATTERY) == SC else None),
            touchdown_charge=None
            if touch is None
            else touchdown_charge(self.batt, touch[1], touch[2]),
            min_reserve_margin=float(min_margin),
            battery_exits=sum(e.source == BATTERY for e in viol),
            motion_exits=sum(e.source == MOTION for e in viol),
            collisions=sum(e.source == quad.cp_name() for e in viol),
            empty=bool(end["empty"]),
            visited=len(trace.final_states["planner"]["visits"]),
            ac_share_battery=trace.time_in_ac(BATTERY) / dur if dur > 0 else 0.0,
            ac_share_motion=trace.time_in_ac(MOTION) / dur if dur > 0 else 0.0,
            switches_battery=len(sw_b),
            switches_motion=len(sw_m),
            sc_episodes=len(eps),
            handed_back=back,
            open_at_end=len(eps) - back,
            dropped_plans=len(plans),
            landing_time=None if touch is None else touch[0] - (take[0] if take else 0.0),
            wall_s=wall,
        )

    def starts_in_ac(self, spec: PatrolSpec) -> bool:
        """The battery module resumes in AC unless its stack is "sc" or its rule's TTF2D already
        holds at the start (then its SC lands at once: the paper's constant rule, started below
        its threshold, lands "needlessly early" from t = 0)."""
        if spec.battery == "sc":
            return False
        if spec.battery == "ac":
            return True
        s0 = np.array([spec.b0, spec.start[2]])
        return not bool(self.batt.holds(RULES[spec.rule], s0))

    def miswired_system(self, spec: PatrolSpec):
        """The stack with the battery SC publishing on the motion command topic (a landing thrust)
        instead of the plan: two modules then share an output, and `RTASystem` refuses it."""
        from hjreach.rta import RTASystem, node, rta

        tps = {t.name: t for t in self.topics()}
        inner = RotorPyPlant(
            self.quad.plant_cfg, self.quad.map, self.art.axes, cmd_topic=self.quad.cmd_topic
        )
        planners, battery, motion = self.units(spec, tps, inner)
        cmd = self.quad.cmd_topic
        hover = inner.hover_cmd
        b_ac = node(
            period=self.batt.ac_period,
            subscribes=[tps[PLAN_TOPIC]],
            publishes=[tps[cmd]],
            name="battery.AC",
        )(lambda st, inp: (st, {cmd: hover}))
        b_sc = node(
            period=self.batt.sc_period,
            subscribes=[tps[STATE_TOPIC]],
            publishes=[tps[cmd]],
            name="battery.SC",
        )(lambda st, inp: (st, {cmd: hover}))
        wrong = rta(
            BATTERY,
            b_ac,
            b_sc,
            self.batt.delta,
            battery.phi_safer,
            battery.ttf2d,
            phi_safe=self.batt.phi_safe,
            state_of=lambda tp: tp[BATTERY_TOPIC],
            subscribes=[tps[BATTERY_TOPIC]],
        )
        return RTASystem([wrong, motion], nodes=planners, topics=list(tps.values()))


def compare(study: PatrolStudy, spec: PatrolSpec, figures: str | Path | None = None):
    """One patrol per stack (both modules protected, both unprotected, both SC), same start."""
    rows, traces = [], {}
    for stack in STACKS:
        res, trace = study.run(
            replace(spec, battery=stack, motion=stack), record=figures is not None
        )
        rows.append(res)
        traces[stack] = trace
    if figures is not None:
        from hjreach.plot.patrol import patrol_map

        d = Path(figures)
        d.mkdir(parents=True, exist_ok=True)
        path = patrol_map(traces["rta"], study, d / "patrol_rta.png")
        print(f"wrote {path}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="the composed patrol stack: RTA, AC only, SC only")
    ap.add_argument("--artifact", default=None, help="motion-primitive (quad10d) artifact")
    ap.add_argument("--battery-artifact", default=None)
    ap.add_argument("--horizon", type=float, default=40.0)
    ap.add_argument("--b0", type=float, default=0.022, help="charge at the start (fraction)")
    ap.add_argument("--rule", default="altitude", choices=tuple(RULES))
    ap.add_argument("--fault", default="none")
    ap.add_argument("--fault-start", type=float, default=2.0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--figures", default=None, help="folder for the RTA run's patrol figure")
    a = ap.parse_args(argv)
    study = PatrolStudy(a.artifact, a.battery_artifact)
    spec = PatrolSpec(rule=a.rule, b0=a.b0, horizon=a.horizon, fault=Fault(a.fault, a.fault_start))
    rows = compare(study, spec, a.figures)
    print(
        f"motion artifact {study.quad.path}, battery artifact {study.bpath}, b0 {a.b0}, rule {a.rule}"
    )
    print(HEADER)
    for r in rows:
        print(r.row())
    if a.json:
        Path(a.json).write_text(__import__("json").dumps([asdict(r) for r in rows], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
