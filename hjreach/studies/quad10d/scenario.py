"""The quadrotor study: RotorPy plant + SE3 AC + tracking SC + the artifact's DM, run by `hjreach.rta`.

Three stacks, all run by the same executor so their figures compare:

- ``rta``: one RTA module (AC, SC, Δ, PhiSafer, TTF2D from the artifact, φ_safe from the artifact);
- ``ac``: the AC alone (the same module with PhiSafer ≡ True, TTF2D ≡ False: the DM hands the AC
  control at t = 0 and never takes it back);
- ``sc``: the SC alone flying the mission (PhiSafer ≡ False; the SC's slow moves go waypoint to
  waypoint through the crossroads' centre).

All nodes run at the plant rate (0.01 s, the artifact's AC/SC periods), the DM every Δ = 0.1 s. The DM
reads ``quad10d/state`` (p, v in the artifact's `state_axes` order). φ_safe exits are the module's
violations, judged on φ_safe's closed form (`exact_phi_safe`; the DM reads the tables); collisions are
the plant's (true boxes, segment test between steps). A run ends at the
horizon, at the first collision, or when every waypoint has been visited in order (within 1 m).
With ``EpisodeSpec.overtime`` an RTA run whose SC is in control at the horizon goes on until it hands
back (or withholds a hand-back from a faulted AC inside PhiSafer), up to that many seconds more: P2b is
then shown for every SC episode, not cut off. The mission figures (visits, AC share, switches) are
taken over the horizon alone; collisions, φ_safe exits and the SC episodes over the whole run.

Run ``python -m hjreach.studies.quad10d.scenario`` for the comparison table.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.resources import data_file
from hjreach.studies.quad10d.ac import FAULT_KINDS, ACConfig, Fault, FaultyAC, SE3WaypointAC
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
)
from hjreach.studies.quad10d.sc import SCConfig, TrackingSC, finished_episodes

#: the artifact made for this plant: the attitude loop fitted to RotorPy's, the take-over set grown by
#: the plant's measured error (`hjreach synth quad10d --delta 0.1 --preset rotorpy --resolution coarse`).
#: The paper-model artifact (quad10d_default.h5, the main job's defaults) flies too (--artifact), but
#: RotorPy's take-over attitudes leave its hand-over set: its TEB does not describe this plant
DEFAULT_ARTIFACT = "quad10d_rotorpy.h5"
STACKS = ("ac", "rta", "sc")
MODULE = "quad10d"


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode: stack, start (position, velocity), horizon (s), wind, AC fault, waypoint order."""

    stack: str = "rta"
    start: tuple[float, float, float] = (10.0, 10.0, 2.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    horizon: float = 20.0
    wind: Wind = field(default_factory=Wind)
    fault: Fault = field(default_factory=Fault)
    waypoints: tuple[tuple[float, float, float], ...] | None = None
    stop_when_visited: bool = True
    #: seconds an RTA run may go on past the horizon to see the SC episode open there end (P2b)
    overtime: float = 0.0

    def __post_init__(self) -> None:
        if self.stack not in STACKS:
            raise ConfigError("stack", f"must be one of {STACKS}, got {self.stack!r}")
        if not self.horizon > 0:
            raise ConfigError("horizon", f"must be > 0 s, got {self.horizon}")
        if not self.overtime >= 0:
            raise ConfigError("overtime", f"must be >= 0 s, got {self.overtime}")


@dataclass(frozen=True)
class EpisodeResult:
    """Measured figures of one episode (seconds, metres)."""

    stack: str
    duration: float
    visit_time: float | None
    visited: int
    collisions: int
    collision_time: float | None
    phi_safe_exits: int
    ac_share: float
    switches: int
    switches_per_min: float
    closest_approach: float
    sc_episodes: int
    handed_back: int
    open_at_end: int
    max_err_xy: float
    max_err_z: float
    teb_xy: float
    teb_z: float
    max_handover_theta: float
    max_handover_omega: float
    max_handover_value: float
    handover_level: float
    wall_s: float
    #: 1 if the SC episode still open at the end has reached PhiSafer again (P2b's first half), its
    #: hand-back withheld because the faulted AC has not proposed a valid command since
    open_in_phi_safer: int = 0
    #: seconds flown past the horizon to finish the SC episode open there (`EpisodeSpec.overtime`)
    overtime: float = 0.0
    #: SC episodes handed back after the horizon (in the overtime)
    handed_back_late: int = 0

    def row(self) -> str:
        vt = "-" if self.visit_time is None else f"{self.visit_time:.1f}"
        return (
            f"{self.stack:<4} {vt:>7} {self.visited:>3} {self.collisions:>4} {self.phi_safe_exits:>5} "
            f"{100 * self.ac_share:>6.1f} {self.switches_per_min:>7.1f} {self.closest_approach:>7.2f} "
            f"{self.sc_episodes:>4} {self.handed_back:>4} {self.max_err_xy:>6.3f}/{self.teb_xy:.3f} "
            f"{self.max_err_z:>6.3f}/{self.teb_z:.3f} {self.wall_s:>6.1f}"
        )


HEADER = (
    "stack visit_s vis coll exits  ac_%  sw/min  clear_m  SCep back  err_xy/TEB   err_z/TEB_z   "
    "wall_s"
)


class _Visits:
    """In-order waypoint visits (within `radius` m) from the published state; a stop_when predicate."""

    def __init__(self, wps: np.ndarray, ip: list[int], radius: float = 1.0):
        self.wps, self.ip, self.radius = wps, ip, radius
        self.k, self.times, self.t = 0, [], 0.0

    def update(self, s: np.ndarray, t: float) -> None:
        if self.k < len(self.wps) and np.linalg.norm(s[self.ip] - self.wps[self.k]) < self.radius:
            self.times.append(t)
            self.k += 1


class Study:
    """Loads the artifact once and builds/runs episodes (see the module docstring)."""

    def __init__(
        self,
        artifact: str | Path | None = None,
        *,
        plant: PlantConfig | None = None,
        ac: ACConfig | None = None,
        sc: SCConfig | None = None,
    ):
        from hjreach.rta import load_artifact

        self.path = Path(artifact) if artifact is not None else data_file(DEFAULT_ARTIFACT)
        self.art = load_artifact(self.path)
        p = self.art.params
        self.map = CityMap.from_meta(self.art.artifact.meta["map"], source=str(self.path))
        self.plant_cfg = plant or PlantConfig(
            kT=float(p["kT"]), d1=float(p["d1"]), period=self.art.ac_period
        )
        self.ac_cfg = ac or ACConfig(
            period=self.art.ac_period, waypoints=self.map.waypoints or ACConfig().waypoints
        )
        self.sc_cfg = sc or SCConfig(period=self.art.sc_period)
        self.phi_safe = exact_phi_safe(self.art)
        self.box = self.art.input_set  # the AC's contract (what the reach tables ranged over)
        # the topic admits what the SC may command (the tracking tables' bound), a superset
        self.sc_box = self.art.sc_input_set or self.box
        self.cmd_topic = self.art.input_topic

    def topics(self):
        from hjreach.rta import Topic

        n = len(self.art.axes)
        hover = [0.0, 0.0, 9.81 / self.plant_cfg.kT]
        return [
            Topic(STATE_TOPIC, np.zeros(n)),
            Topic(ATTITUDE_TOPIC, np.zeros(4)),
            Topic(ODOM_TOPIC, np.r_[np.zeros(6), [0, 0, 0, 1.0], np.zeros(3)]),
            Topic(APPLIED_TOPIC, hover),
            Topic(self.cmd_topic, hover, assumes=self.sc_box),
        ]

    def build(self, spec: EpisodeSpec):
        """(system, continuous plant, plant object, AC body, SC body, visit tracker) for one episode."""
        from dataclasses import replace

        from hjreach.rta import RTASystem, node, rta

        wps = spec.waypoints or self.ac_cfg.waypoints
        plant = RotorPyPlant(
            replace(self.plant_cfg, wind=spec.wind),
            self.map,
            self.art.axes,
            cmd_topic=self.cmd_topic,
        )
        acb = SE3WaypointAC(
            replace(self.ac_cfg, waypoints=wps),
            plant.qp,
            self.box,
            kT=self.plant_cfg.kT,
            odom_topic=ODOM_TOPIC,
            cmd_topic=self.cmd_topic,
        )
        ac_body: Any = (
            FaultyAC(acb, spec.fault, self.map, art=self.art) if spec.fault.kind != "none" else acb
        )
        scb = TrackingSC(
            self.art,
            replace(self.sc_cfg, mission=spec.stack == "sc", waypoints=wps),
            self.sc_box,
            state_topic=STATE_TOPIC,
            attitude_topic=ATTITUDE_TOPIC,
            applied_topic=APPLIED_TOPIC,
            cmd_topic=self.cmd_topic,
        )
        tps = {t.name: t for t in self.topics()}
        ac_node = node(
            period=self.ac_cfg.period,
            subscribes=[tps[ODOM_TOPIC]],
            publishes=[tps[self.cmd_topic]],
            name="quad10d.AC",
            role="controller",
        )(ac_body)
        sc_node = node(
            period=self.sc_cfg.period,
            subscribes=[tps[STATE_TOPIC], tps[ATTITUDE_TOPIC], tps[APPLIED_TOPIC]],
            publishes=[tps[self.cmd_topic]],
            name="quad10d.SC",
            role="controller",
        )(scb)
        art = self.art
        if spec.stack == "rta":
            phi_safer, ttf2d = art.phi_safer, art.ttf2d
        elif spec.stack == "ac":
            phi_safer, ttf2d = (lambda s: True), (lambda s: False)
        else:
            phi_safer, ttf2d = (lambda s: False), (lambda s: False)
        mod = rta(
            MODULE,
            ac_node,
            sc_node,
            art.delta,
            phi_safer,
            ttf2d,
            phi_safe=self.phi_safe,
            state_of=lambda tp: tp[STATE_TOPIC],
            artifact=art,
            ac_assumes={self.cmd_topic: self.box},
        )
        system = RTASystem([mod], topics=list(tps.values()))
        x0 = plant.initial_state(spec.start, spec.velocity)
        cp = plant.continuous_plant(x0)
        ip = [art.axes.index(a) for a in ("p_x", "p_y", "p_z")]
        visits = _Visits(np.asarray(wps, float), ip)
        return system, cp, plant, acb, scb, visits

    def run(
        self, spec: EpisodeSpec, *, mcap: str | Path | None = None
    ) -> tuple[EpisodeResult, Any]:
        """Run one episode; returns (figures, trace)."""
        from hjreach.rta import Executor

        system, cp, plant, _acb, _scb, visits = self.build(spec)
        collided = {"t": None}
        state = {"t": 0.0}

        def stop(topics) -> bool:
            state["t"] += self.plant_cfg.period
            if state["t"] <= spec.horizon:  # the mission is judged over the horizon
                visits.update(np.asarray(topics[STATE_TOPIC], float), state["t"])
            return (visits.k == len(visits.wps) and spec.stop_when_visited) or collided[
                "t"
            ] is not None

        orig = plant.advance

        def advance(x, inputs, dt):
            y = orig(x, inputs, dt)
            if collided["t"] is None and plant.collided(y):
                collided["t"] = float(y[IDX["t"]][0])
            return y

        from dataclasses import replace as _r

        cp = _r(cp, advance=advance)
        t0 = time.perf_counter()
        trace = Executor(system, plant=cp, record_topics=mcap is not None).run(
            spec.horizon, stop_when=stop, overtime=spec.overtime if spec.stack == "rta" else 0.0
        )
        wall = time.perf_counter() - t0
        if mcap is not None:
            trace.to_mcap(mcap)
        return self._figures(spec, trace, plant, visits, collided["t"], wall), trace

    def _figures(self, spec, trace, plant, visits, t_coll, wall) -> EpisodeResult:
        end = (trace.end_ns - trace.start_ns) / 1e9
        h_ns = round(spec.horizon * 1e9)
        dur = min(end, spec.horizon)  # the mission's figures: over the horizon
        viol = trace.violations
        coll = [e for e in viol if e.source == cp_name()]
        exits = [e for e in viol if e.source == MODULE]
        sw = trace.switches(MODULE)
        x = trace.final_states[cp_name()]
        sc_st = trace.final_states["quad10d.SC"]
        eps = finished_episodes(sc_st, end)
        if spec.stack == "ac":
            eps = []
        to_ac = [e.time_ns for e in sw if e.data.get("to") == "AC"]
        if eps and not eps[-1]["handed_back"] and to_ac and to_ac[-1] >= eps[-1]["t_start"] * 1e9:
            # the DM handed back at the run's last instant(s), before the SC could see it
            eps[-1] = {**eps[-1], "handed_back": True, "t_end": to_ac[-1] / 1e9}
        back = sum(e["handed_back"] for e in eps)
        late = sum(e["handed_back"] and e["t_end"] > spec.horizon for e in eps)
        att = np.array([e["attitude"] for e in eps], float).reshape(-1, 4)
        to_sc = [e.time_ns for e in sw if e.data.get("to") == "SC"]
        sw_h = [e for e in sw if e.time_ns < h_ns]
        open_safer = int(
            len(eps) > back and bool(to_sc) and trace.withheld_since(MODULE, to_sc[-1])
        )
        return EpisodeResult(
            stack=spec.stack,
            duration=dur,
            visit_time=visits.times[-1] if visits.k == len(visits.wps) else None,
            visited=visits.k,
            collisions=len(coll),
            collision_time=t_coll,
            phi_safe_exits=len(exits),
            ac_share=trace.time_in_ac(MODULE, h_ns) / dur if dur > 0 else 0.0,
            switches=len(sw_h),
            switches_per_min=len(sw_h) / dur * 60 if dur > 0 else 0.0,
            closest_approach=float(x[IDX["clear_min"]][0]),
            sc_episodes=len(eps),
            handed_back=back,
            open_at_end=len(eps) - back,
            max_err_xy=max((e["max_err_xy"] for e in eps), default=0.0),
            max_err_z=max((e["max_err_z"] for e in eps), default=0.0),
            teb_xy=float(self.art.scalars["teb_xy"]),
            teb_z=float(self.art.scalars["teb_z"]),
            max_handover_theta=float(np.max(np.abs(att[:, :2]))) if att.size else 0.0,
            max_handover_omega=float(np.max(np.abs(att[:, 2:]))) if att.size else 0.0,
            max_handover_value=self._handover_value(att),
            handover_level=float(self.art.scalars["handover_level_xy"]),
            wall_s=wall,
            open_in_phi_safer=open_safer,
            overtime=max(0.0, end - spec.horizon),
            handed_back_late=late,
        )

    def _handover_value(self, att: np.ndarray) -> float:
        """max over take-overs and axes of the tracking value V(0, 0, θ, ω) (m²; NaN off its grid)."""
        if not att.size:
            return 0.0
        pts = np.concatenate(
            [
                np.c_[np.zeros((len(att), 2)), att[:, [0, 2]]],
                np.c_[np.zeros((len(att), 2)), att[:, [1, 3]]],
            ]
        )
        v = np.asarray(self.art.value("tracking_value_xy", pts), float)
        return float(np.nan if np.isnan(v).any() else v.max())


def exact_phi_safe(art):
    """φ_safe in closed form (`synth.workspace`: the TEB-inflated braking path misses every true box
    and stays in the map, speeds within the limits), on the DM state; the monitor of the study.

    The artifact's φ_safe tables are that closed form minus its per-node interpolation bound (a
    sound under-approximation for the DM); judging the flight on them would count states within the
    bound of the edge as exits (on the coarse shipped grid the bound is about 1 m), so the study
    judges the set itself. The tables answer first (microseconds; a state they call safe is in the
    set), the closed form only where they cannot. NaN or non-finite states are outside."""
    from synth.quad10d.checks import spec_from_artifact
    from synth.workspace import planar_margin, vertical_margin

    wmap, spec = spec_from_artifact(art.artifact)
    ix = [art.axes.index(a) for a in ("p_x", "p_y", "v_x", "v_y")]
    iz = [art.axes.index(a) for a in ("p_z", "v_z")]

    def phi_safe(s) -> bool:
        s = np.asarray(s, float)
        if not np.all(np.isfinite(s)):
            return False
        if art.phi_safe(s):  # the tables under-approximate the set: inside them is inside it
            return True
        return bool(
            planar_margin(s[ix][None, :], wmap, spec)[0] > 0
            and vertical_margin(s[iz][None, :], wmap, spec)[0] > 0
        )

    return phi_safe


def cp_name() -> str:
    """The continuous plant's name (the source of collision events)."""
    return "rotorpy"


def compare(
    study: Study,
    *,
    horizon: float = 120.0,
    start=(10.0, 10.0, 2.0),
    wind: Wind | None = None,
    fault: Fault | None = None,
    figures: str | Path | None = None,
) -> list[EpisodeResult]:
    """The paper's comparison: the mission flown by each stack from the same start. With
    `figures`, the RTA run's trace is stored there (``rta.mcap``) and drawn (Figure 8 and the
    tracking error against the TEB, `hjreach.plot.quad.write_figures`)."""
    out = []
    for stack in STACKS:
        spec = EpisodeSpec(
            stack=stack,
            start=tuple(start),
            horizon=horizon,
            wind=wind or Wind(),
            fault=fault or Fault(),
        )
        if stack == "rta" and figures is not None:
            from hjreach.plot.quad import write_figures

            d = Path(figures)
            d.mkdir(parents=True, exist_ok=True)
            res, trace = study.run(spec, mcap=d / "rta.mcap")
            for f in write_figures(trace, study.art, d):
                print(f"wrote {f}")
            out.append(res)
        else:
            out.append(study.run(spec)[0])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="quad10d on RotorPy: AC only, RTA, SC only")
    ap.add_argument("--artifact", default=None)
    ap.add_argument("--horizon", type=float, default=120.0)
    ap.add_argument("--wind", default="none", choices=("none", "constant", "sinusoid"))
    ap.add_argument("--wind-speed", type=float, default=1.0)
    ap.add_argument("--fault", default="none", choices=FAULT_KINDS)
    ap.add_argument("--fault-start", type=float, default=2.0)
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--figures", default=None, help="folder for the RTA run's trace (MCAP) and its two figures"
    )
    a = ap.parse_args(argv)
    study = Study(a.artifact)
    w = Wind() if a.wind == "none" else Wind(a.wind, (a.wind_speed, 0.0, 0.0))
    rows = compare(
        study, horizon=a.horizon, wind=w, fault=Fault(a.fault, a.fault_start), figures=a.figures
    )
    print(f"artifact {study.path}, waypoints {study.ac_cfg.waypoints}, wind {w}, fault {a.fault}")
    print(HEADER)
    for r in rows:
        print(r.row())
    if a.json:
        Path(a.json).write_text(json.dumps([asdict(r) for r in rows], indent=1))
    return 0


def demo_main(args) -> int:
    """`hjreach demo quad10d [--artifact F]`: the comparison table on the default horizon, and the
    RTA run's figures in ./quad10d_figures."""
    argv = ["--figures", "quad10d_figures"]
    if getattr(args, "artifact", None):
        argv += ["--artifact", args.artifact]
    return main(argv)


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["DEFAULT_ARTIFACT", "EpisodeResult", "EpisodeSpec", "Study", "compare"]
