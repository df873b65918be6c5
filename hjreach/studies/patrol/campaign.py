"""The composed stack's campaigns: `hjreach campaign battery` and `hjreach campaign patrol`.

Both fly the patrol stack (`hjreach.studies.patrol.stack`) on RotorPy twice per episode, the RTA
stack (every module with its DM) and the unprotected one (every module's AC alone), from the same
start with the same injection. Each episode resumes a mission mid-way with the battery near its
reserve (b0 = the altitude rule's threshold T_max(h0) + cost* plus ``charge_seconds`` of nominal
hover drain), so that the battery module has to act within the horizon: "Battery episodes may
start near the reserve", and a campaign fits.

- **battery**: battery faults with an unfaulted motion AC: "nominal" (drain factor 0.85, see
  `hjreach.studies.patrol.battery`), "drain_fast" (a faster drain than nominal, up to the
  artifact's model: factor in ``drain_fast``), "wind" (within the motion artifact's fitted bound)
  and "drain_beyond" (factor in ``drain_beyond``, above the model: outside the assumptions, its
  own row);
- **patrol**: the composed stack under everything at once: the motion AC faults of the flight study
  (`hjreach.studies.quad10d.ac.FAULT_KINDS` but "waypoint_in_building": this AC has no route, the
  planner has it), "wind", "drain_fast"; the start charge spans a wider band, so some episodes
  never reach the reserve.

Starts are the flight campaign's (`hjreach.studies.quad10d.campaign.QuadScenario.sample_start`: a
street point in φ_safe ∩ PhiSafer at rest, a small velocity). Per stack: outcome "fall" (a
collision, or the battery empty in flight), "goal" (touched down), "timeout"; violations = plant
steps at which some module's φ_safe was left (each exit counted once per module), the steps under
the motion AC, the switches of both modules, and under "extra" the per-module figures of
`PatrolResult` (touchdown charge, landing start and duration, AC shares, SC episodes and
hand-backs (P2b of the motion module)).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.studies.campaign import (
    EpisodeResult,
    EpisodeSpec,
    Mission,
    check_stack,
    result_from_trace,
)
from hjreach.studies.patrol.battery import NOMINAL_DRAIN, RULES, Drain
from hjreach.studies.patrol.stack import PatrolSpec, PatrolStudy
from hjreach.studies.quad10d import campaign as qc
from hjreach.studies.quad10d.ac import FAULT_KINDS, Fault
from hjreach.studies.quad10d.plant import Wind

BATTERY_KINDS: tuple[str, ...] = ("nominal", "drain_fast", "wind", "drain_beyond")
PATROL_KINDS: tuple[str, ...] = (
    *(k for k in FAULT_KINDS if k != "waypoint_in_building"),
    "wind",
    "drain_fast",
)
OUTSIDE = frozenset({"drain_beyond"})


@dataclass(frozen=True)
class Injection:
    """What one episode injects: its row's kind, the motion AC's fault, the wind, the drain."""

    kind: str
    ac: Fault
    wind: Wind
    drain: float

    def to_dict(self) -> dict[str, Any]:
        d = qc.Injection(self.kind, self.ac, self.wind).to_dict()
        d["drain"] = float(self.drain)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Injection:
        q = qc.Injection.from_dict(d)
        return cls(q.kind, q.ac, q.wind, float(d["drain"]))


@dataclass(frozen=True)
class Settings:
    """How episodes are drawn and flown (s, fractions); see the module docstring."""

    scenario: str = "battery"
    horizon: float = 20.0
    rule: str = "altitude"
    charge_seconds: tuple[float, float] = (1.0, 8.0)
    drain_fast: tuple[float, float] = (0.9, 1.0)
    drain_beyond: tuple[float, float] = (1.3, 1.6)

    def __post_init__(self) -> None:
        if self.scenario not in ("battery", "patrol"):
            raise ConfigError("scenario", f"'battery' or 'patrol', got {self.scenario!r}")
        if self.rule not in RULES:
            raise ConfigError("rule", f"must be one of {list(RULES)}, got {self.rule!r}")
        if not 0 <= self.charge_seconds[0] <= self.charge_seconds[1]:
            raise ConfigError("charge_seconds", f"need 0 <= lo <= hi, got {self.charge_seconds}")
        if not NOMINAL_DRAIN < self.drain_fast[0] <= self.drain_fast[1] <= 1.0:
            raise ConfigError(
                "drain_fast", f"need {NOMINAL_DRAIN} < lo <= hi <= 1, got {self.drain_fast}"
            )
        if not 1.0 < self.drain_beyond[0] <= self.drain_beyond[1]:
            raise ConfigError("drain_beyond", f"need 1 < lo <= hi, got {self.drain_beyond}")


class PatrolScenario:
    """The campaign scenario (`hjreach.studies.campaign.Scenario`) of the composed stack. Besides
    the RTA and unprotected stacks it runs the SC alone ("sc": every module's SC, PhiSafer ≡ False,
    so the battery module lands at once), the mission's safe baseline (``--stacks sc``)."""

    stacks: tuple[str, ...] = ("rta", "ac", "sc")

    def __init__(
        self,
        artifact: str | Path | None = None,
        battery_artifact: str | Path | None = None,
        settings: Settings | None = None,
    ):
        self.settings = s = settings or Settings()
        self.name = s.scenario
        self.fault_kinds = BATTERY_KINDS if s.scenario == "battery" else PATROL_KINDS
        self.study = PatrolStudy(artifact, battery_artifact)
        self.flight = qc.QuadScenario(
            artifact, qc.Settings(horizon=s.horizon, onset=(0.5, min(4.0, 0.5 * s.horizon)))
        )
        self.step_seconds = float(self.study.quad.plant_cfg.period)
        m = self.study.model
        self.hover_rate = NOMINAL_DRAIN * float(m.power(m.weight)) / m.energy  # 1/s

    def identity(self) -> dict[str, Any]:
        return {
            "artifact_digest": qc.content_digest(self.study.art),
            "battery_artifact_digest": qc.content_digest_plain(self.study.batt),
            "settings": {
                k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.settings).items()
            },
            "waypoints": [list(w) for w in self.study.waypoints],
        }

    def reserve(self, h: float) -> float:
        """The altitude rule's threshold at h: T_max(h) + cost* + the landing delay's charge."""
        t = self.study.batt.tables["t_max"]
        hs = np.linspace(t.grid.lo[0], t.grid.hi[0], t.grid.shape[0])
        sc = self.study.batt.scalars
        t_max = float(np.interp(h, hs, np.asarray(t.values, float).ravel()))
        return t_max + float(sc["cost_star"]) + float(sc.get("delay_charge", 0.0))

    def sample_injection(self, kind: str, rng: np.random.Generator) -> Injection:
        s = self.settings
        if kind == "nominal":
            return Injection(kind, Fault(), Wind(), NOMINAL_DRAIN)
        if kind == "drain_fast":
            return Injection(kind, Fault(), Wind(), float(rng.uniform(*s.drain_fast)))
        if kind == "drain_beyond":
            return Injection(kind, Fault(), Wind(), float(rng.uniform(*s.drain_beyond)))
        q = self.flight.sample_injection(kind if kind != "nominal" else "none", rng)
        return Injection(kind, q.ac, q.wind, NOMINAL_DRAIN)

    def sample_episode(self, episode_id: int, seed: int, rng: np.random.Generator) -> EpisodeSpec:
        s = self.settings
        kind = self.fault_kinds[episode_id % len(self.fault_kinds)]
        wps = self.study.waypoints
        order = [wps[i] for i in rng.permutation(len(wps))]
        p, v = self.flight.sample_start(rng, order[0])
        inj = self.sample_injection(kind, rng)
        lo, hi = (
            s.charge_seconds
            if s.scenario == "battery"
            else (s.charge_seconds[0], 3 * s.charge_seconds[1])
        )
        b0 = self.reserve(float(p[2])) + self.hover_rate * float(rng.uniform(lo, hi))
        return EpisodeSpec(
            episode_id,
            seed,
            tuple(float(x) for x in (*p, *v, b0)),
            inj,
            False,
            assumptions=kind not in OUTSIDE,
            extra={"waypoints": [list(w) for w in order]},
        )

    def patrol_spec(self, spec: EpisodeSpec, stack: str) -> PatrolSpec:
        inj = (
            spec.fault
            if isinstance(spec.fault, Injection)
            else Injection.from_dict(spec.fault.to_dict())
        )
        return PatrolSpec(
            battery=stack,
            motion=stack,
            rule=self.settings.rule,
            start=tuple(spec.start[:3]),
            velocity=tuple(spec.start[3:6]),
            b0=float(spec.start[6]),
            horizon=self.settings.horizon,
            wind=inj.wind,
            fault=inj.ac,
            drain=Drain(inj.drain),
            waypoints=tuple(tuple(float(c) for c in w) for w in spec.extra["waypoints"]),
        )

    def run(self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None):
        """(campaign EpisodeResult, PatrolResult, trace) of one stack."""
        check_stack(stack, self.stacks)
        r, trace = self.study.run(self.patrol_spec(spec, stack), record=mcap is not None)
        if mcap is not None:
            trace.to_mcap(mcap)
        dt = self.step_seconds
        fall = r.collisions > 0 or r.empty
        outcome = "fall" if fall else ("goal" if r.landed else "timeout")
        extra = {
            k: v for k, v in asdict(r).items() if k not in ("battery", "motion", "rule", "wall_s")
        }
        patrol = r.duration if r.landing_start is None else min(r.duration, r.landing_start)
        extra["patrol_steps"] = round(patrol / dt)
        res = result_from_trace(
            stack,
            outcome,
            trace,
            sources=("battery", "motion"),
            step_s=dt,
            duration_s=r.duration,
            ac_share=r.ac_share_motion,
            switches=r.switches_battery + r.switches_motion,
            extra=extra,
        )
        return res, r, trace

    def run_episode(
        self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None
    ) -> EpisodeResult:
        return self.run(spec, stack, mcap=mcap)[0]

    def report(self, records: Sequence[Mapping[str, Any]]) -> str:
        """The study's lines under the campaign table (`report`)."""
        return report(records, self.step_seconds, self.stacks)


STACK_NAMES = {"rta": "RTA", "ac": "AC alone", "sc": "SC alone"}


def report(
    records: Sequence[Mapping[str, Any]],
    step_s: float,
    stacks: Sequence[str] = ("rta", "ac", "sc"),
) -> str:
    """The study's own lines under the campaign table, over the episodes within the assumptions:
    per stack the mission (patrol time before the landing starts, waypoints visited), landings,
    touchdown charge, φ_safe exits per module and AC shares; then P2b per module of the RTA stack
    (the battery module's take-overs, each a landing flown to touchdown or still descending at the
    horizon; the motion module's SC episodes and hand-backs)."""
    inside = [r for r in records if r.get("assumptions", True)]
    if not inside:
        return "no episode within the assumptions yet"
    out = [f"mission and modules, {len(inside)} episodes within the assumptions:"]
    for st in stacks:
        name = STACK_NAMES[st]
        xs = [r[st]["extra"] for r in inside if st in r]
        if not xs:
            out.append(f"  {name:<9} not run (add it with --stacks {st} on the same --out)")
            continue
        patrol = np.mean([x["patrol_steps"] for x in xs]) * step_s
        touch = [x["touchdown_charge"] for x in xs if x["touchdown_charge"] is not None]
        tc = f"min {min(touch):.4f}" if touch else "-"
        out.append(
            f"  {name:<9} {len(xs)} ep: patrol before the landing {patrol:.2f} s, waypoints "
            f"visited {np.mean([x['visited'] for x in xs]):.2f}; landed {sum(x['landed'] for x in xs)}, "
            f"touchdown charge {tc}; falls {sum(bool(x['collisions'] or x['empty']) for x in xs)}; "
            f"phi_safe exits battery {sum(x['battery_exits'] > 0 for x in xs)} / motion "
            f"{sum(x['motion_exits'] > 0 for x in xs)}; AC share (episode mean) battery "
            f"{100 * np.mean([x['ac_share_battery'] for x in xs]):.1f} %, motion "
            f"{100 * np.mean([x['ac_share_motion'] for x in xs]):.1f} %"
        )
    rx = [r["rta"]["extra"] for r in inside if "rta" in r]
    if rx:
        took = [x for x in rx if x["landing_start"] is not None]
        down = sum(x["landed"] for x in took)
        out.append(
            f"P2b (RTA) battery module: {len(took)} take-overs, {down} flown to touchdown, "
            f"{len(took) - down} still descending at the horizon (its phi_safer, 85 % charge, is "
            "not reached in flight: a landing ends the episode)"
        )
        n_sc = sum(x["sc_episodes"] for x in rx)
        back = sum(x["handed_back"] for x in rx)
        out.append(
            f"P2b (RTA) motion module: {n_sc} SC episodes, {back} handed back, "
            f"{sum(x['open_at_end'] for x in rx)} open at the end (the landings it flies among them)"
        )
    return "\n".join(out)


def mission_time(results: Sequence[EpisodeResult]) -> Mission:
    """Patrol time before the battery module takes over (the landing start; the whole run when it
    never does), mean over the episodes, in plant steps."""
    steps = [float(r.extra.get("patrol_steps", r.steps)) for r in results]
    return Mission(
        float(np.mean(steps)) if steps else None, "mean patrol time before the landing starts"
    )


def make_battery_scenario(
    artifact: str | Path | None = None,
    motion_artifact: str | Path | None = None,
    horizon: float = 20.0,
    **settings: Any,
) -> PatrolScenario:
    """Registry "battery": ``artifact`` is the battery artifact (``hjreach campaign battery
    --artifact F``), ``motion_artifact`` the quad10d one (default: the shipped ones)."""
    return PatrolScenario(
        motion_artifact,
        artifact,
        Settings(scenario="battery", horizon=float(horizon), **settings),
    )


def make_patrol_scenario(
    artifact: str | Path | None = None,
    battery_artifact: str | Path | None = None,
    horizon: float = 20.0,
    **settings: Any,
) -> PatrolScenario:
    """Registry "patrol": ``artifact`` is the motion-primitive (quad10d) artifact."""
    return PatrolScenario(
        artifact,
        battery_artifact,
        Settings(scenario="patrol", horizon=float(horizon), **settings),
    )


__all__ = [
    "BATTERY_KINDS",
    "PATROL_KINDS",
    "PatrolScenario",
    "Settings",
    "make_battery_scenario",
    "make_patrol_scenario",
]
