"""The safe motion planner study (SOTER §5.3): `hjreach campaign planner` and its table and figure.

The patrol stack (`hjreach.studies.patrol.stack`) with the RRT* sampling planner
(`hjreach.studies.patrol.sampling`) in place of the waypoint planner, on RotorPy, twice per episode:
the RTA stack (the segment topic's contract, every module with its DM) and the unprotected one (no
plan contract, every module's AC alone), same start, same injection. Kinds, cycled by episode id:
the planner bugs (`PLANNER_BUGS`: "through_obstacle", "through_padding", "too_fast"; each from an
onset drawn in ``onset``, each plan bad with a probability drawn in ``rate``, "too_fast" at a factor
drawn in ``speed_factor`` over the reference speed bound), the motion AC's faults of the patrol
campaign, "wind" within the motion artifact's fitted bound, and "none". The charge starts
``charge_seconds`` of hover above the altitude rule's threshold, so the battery module seldom lands
within the horizon (the battery is the patrol campaigns' subject).

Per stack the record holds the patrol campaign's figures and under ``extra["plans"]`` the plan
counts (`PlanCounts`: produced, dropped by reason, injected by bug, failed solves) and
``extra["all_injected_dropped"]`` (the dropped plans are exactly the injected ones, by reason).

    python -m hjreach.studies.patrol.planning --episodes 14 --figure planner.png

prints per kind the plans produced / dropped by reason / injected and the violations of both stacks,
and draws one RTA episode's flight with its dropped plans (`hjreach.plot.planner.plan_map`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.studies.campaign import STACKS, EpisodeResult, EpisodeSpec, episode_spec
from hjreach.studies.patrol.battery import NOMINAL_DRAIN
from hjreach.studies.patrol.campaign import (
    PATROL_KINDS,
    STACK_NAMES,
    Injection,
    PatrolScenario,
    Settings,
    mission_time,
)
from hjreach.studies.patrol.sampling import (
    PLANNER_BUGS,
    REASONS,
    PlannerFault,
    plan_counts,
    quiet_exit,
)
from hjreach.studies.patrol.stack import PatrolSpec
from hjreach.studies.quad10d.ac import Fault
from hjreach.studies.quad10d.plant import Wind

PLANNER_KINDS: tuple[str, ...] = (*PLANNER_BUGS, *(k for k in PATROL_KINDS if k != "drain_fast"))


@dataclass(frozen=True)
class PlannerInjection(Injection):
    """The patrol campaign's injection plus the planner's bug ("none" outside the bug rows)."""

    planner: PlannerFault = field(default_factory=PlannerFault)

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "planner": self.planner.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PlannerInjection:
        base = Injection.from_dict(d)
        return cls(base.kind, base.ac, base.wind, base.drain, PlannerFault.from_dict(d["planner"]))


@dataclass(frozen=True)
class PlanSettings:
    """How planner episodes are drawn (s, probabilities, factors); see the module docstring."""

    horizon: float = 20.0
    charge_seconds: tuple[float, float] = (40.0, 80.0)
    onset: tuple[float, float] = (0.5, 4.0)
    rate: tuple[float, float] = (0.3, 1.0)
    speed_factor: tuple[float, float] = (3.0, 5.0)

    def __post_init__(self) -> None:
        for name in ("charge_seconds", "onset", "rate", "speed_factor"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ConfigError(name, f"need 0 <= lo <= hi, got {(lo, hi)}")
        if not self.rate[1] <= 1 or not self.speed_factor[0] > 1:
            raise ConfigError("rate / speed_factor", "need rate <= 1 and speed_factor > 1")


class PlannerScenario(PatrolScenario):
    """The campaign scenario (`hjreach.studies.campaign.Scenario`) of the sampling planner."""

    stacks = STACKS  # the RTA and unprotected stacks only: the SC alone never asks for a plan

    def __init__(
        self,
        artifact: str | Path | None = None,
        battery_artifact: str | Path | None = None,
        settings: PlanSettings | None = None,
    ):
        self.plan_settings = ps = settings or PlanSettings()
        base = Settings("patrol", ps.horizon, charge_seconds=ps.charge_seconds)
        super().__init__(artifact, battery_artifact, base)
        self.name, self.fault_kinds = "planner", PLANNER_KINDS

    def identity(self) -> dict[str, Any]:
        plain = {
            k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.plan_settings).items()
        }
        sampling = {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in asdict(self.study.sampling).items()
        }
        return {**super().identity(), "planner": plain, "sampling": sampling}

    def sample_episode(self, episode_id: int, seed: int, rng: np.random.Generator) -> EpisodeSpec:
        ps = self.plan_settings
        kind = self.fault_kinds[episode_id % len(self.fault_kinds)]
        wps = self.study.waypoints
        order = [wps[i] for i in rng.permutation(len(wps))]
        p, v = self.flight.sample_start(rng, order[0])
        planner_seed = int(rng.integers(2**31 - 1))
        if kind in PLANNER_BUGS:
            planner = PlannerFault(
                kind,
                round(float(rng.uniform(*ps.onset)), 2),
                float(rng.uniform(*ps.rate)),
                float(rng.uniform(*ps.speed_factor)),
                planner_seed,
            )
            ac, wind = Fault(), Wind()
        else:
            q = self.flight.sample_injection(kind, rng)
            planner, ac, wind = PlannerFault(seed=planner_seed), q.ac, q.wind
        b0 = self.reserve(float(p[2])) + self.hover_rate * float(rng.uniform(*ps.charge_seconds))
        return EpisodeSpec(
            episode_id,
            seed,
            tuple(float(x) for x in (*p, *v, b0)),
            PlannerInjection(kind, ac, wind, NOMINAL_DRAIN, planner),
            False,
            extra={"waypoints": [list(w) for w in order]},
        )

    def patrol_spec(self, spec: EpisodeSpec, stack: str) -> PatrolSpec:
        inj = (
            spec.fault
            if isinstance(spec.fault, PlannerInjection)
            else PlannerInjection.from_dict(spec.fault.to_dict())
        )
        base = super().patrol_spec(spec, stack)
        return replace(base, planner=inj.planner, contracts=stack == "rta")

    def run(self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None):
        """(campaign EpisodeResult with the plan counts, PatrolResult, trace) of one stack."""
        res, r, trace = super().run(spec, stack, mcap=mcap)
        c = plan_counts(trace, self.study.padding)
        extra = {**res.extra, "plans": c.to_dict(), "all_injected_dropped": c.all_injected_dropped}
        return replace(res, extra=extra), r, trace

    def report(self, records: Sequence[Mapping[str, Any]]) -> str:
        """The plans under the campaign table (`plans_report`), then the patrol stack's lines."""
        return f"{plans_report(records)}\n{super().report(records)}"


def plans_report(records: Sequence[Mapping[str, Any]]) -> str:
    """Plans over all episodes: per stack produced, injected by bug, dropped by reason and failed
    solves; for the RTA stack the episodes whose dropped plans are exactly the injected ones (the
    contract drops every bad plan and no good one), for the unprotected one the bad plans flown."""
    out = []
    for st in STACKS:
        name = STACK_NAMES[st]
        ps = [r[st]["extra"]["plans"] for r in records if st in r]
        if not ps:
            continue
        inj = {b: sum(p["injected"].get(b, 0) for p in ps) for b in PLANNER_BUGS}
        drop = {q: sum(p["dropped"].get(q, 0) for p in ps) for q in REASONS}
        line = (
            f"plans ({name}, {len(ps)} ep): {sum(p['produced'] for p in ps)} produced, "
            f"{sum(inj.values())} injected ({', '.join(f'{b} {c}' for b, c in inj.items())}), "
            f"{sum(drop.values())} dropped ({', '.join(f'{q} {c}' for q, c in drop.items() if c) or 'none'}), "
            f"{sum(p['failed'] for p in ps)} failed solves"
        )
        if st == "rta":
            exact = sum(
                bool(r["rta"]["extra"]["all_injected_dropped"]) for r in records if "rta" in r
            )
            line += f"; dropped exactly the injected ones in {exact}/{len(ps)} episodes"
        else:
            line += f"; {sum(inj.values()) - sum(drop.values())} bad plans passed on unchecked"
        out.append(line)
    return "\n".join(out)


def make_planner_scenario(
    artifact: str | Path | None = None,
    battery_artifact: str | Path | None = None,
    horizon: float = 20.0,
    **settings: Any,
) -> PlannerScenario:
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    return PlannerScenario(artifact, battery_artifact, PlanSettings(horizon=float(horizon), **kw))


# ---------------------------------------------------------------------- the study's table


@dataclass(frozen=True)
class KindRow:
    """One kind's totals over its episodes: plans (RTA stack) and violations (both stacks)."""

    kind: str
    episodes: int
    produced: int
    injected: int
    dropped: Mapping[str, int]
    all_dropped: int  # episodes whose dropped plans are exactly the injected ones
    rta_violating: int  # episodes with a violation
    ac_violating: int

    def line(self) -> str:
        d = " ".join(f"{self.dropped.get(r, 0):>7}" for r in REASONS)
        return (
            f"{self.kind:<22} {self.episodes:>3} {self.produced:>5} {self.injected:>5} {d} "
            f"{self.all_dropped:>4}/{self.episodes:<3} {self.rta_violating:>4} {self.ac_violating:>4}"
        )


HEADER = (
    f"{'kind':<22} {'ep':>3} {'plans':>5} {'inj':>5} "
    + " ".join(f"{r[:7]:>7}" for r in REASONS)
    + "  exact  rta+  ac+"
)


def table(records: Sequence[Mapping[str, Any]]) -> list[KindRow]:
    """Per kind (and "all") the totals of campaign records (`run_campaign`'s lines)."""
    rows = []
    kinds = [k for k in PLANNER_KINDS if any(r["fault"]["kind"] == k for r in records)]
    for kind in [*kinds, "all"]:
        rs = [r for r in records if kind == "all" or r["fault"]["kind"] == kind]
        plans = [r["rta"]["extra"]["plans"] for r in rs]
        rows.append(
            KindRow(
                kind,
                len(rs),
                sum(p["produced"] for p in plans),
                sum(sum(p["injected"].values()) for p in plans),
                {q: sum(p["dropped"][q] for p in plans) for q in REASONS},
                sum(bool(r["rta"]["extra"]["all_injected_dropped"]) for r in rs),
                sum(r["rta"]["violations"] > 0 for r in rs),
                sum(r["ac"]["violations"] > 0 for r in rs),
            )
        )
    return rows


def _record(spec: EpisodeSpec, results: Mapping[str, EpisodeResult]) -> dict[str, Any]:
    return {**spec.to_dict(), **{k: v.to_dict() for k, v in results.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="RRT* behind the plan contract: plans and violations")
    ap.add_argument("--artifact", default=None, help="motion-primitive (quad10d) artifact")
    ap.add_argument("--episodes", type=int, default=len(PLANNER_KINDS))
    ap.add_argument("--horizon", type=float, default=12.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--figure", default=None, help="the map of one RTA episode's dropped plans")
    ap.add_argument("--json", default=None, help="write the episode records here")
    a = ap.parse_args(argv)
    scen = make_planner_scenario(a.artifact, horizon=a.horizon)
    records, shown = [], None
    for i in range(a.episodes):
        spec = episode_spec(scen, a.seed, i)
        res = {stack: scen.run_episode(spec, stack) for stack in ("rta", "ac")}
        records.append(_record(spec, res))
        dropped = sum(res["rta"].extra["plans"]["dropped"].values())
        if shown is None and dropped and spec.fault.kind in PLANNER_BUGS:
            shown = spec
    print(
        f"motion artifact {scen.study.quad.path}: padding {scen.study.padding.pad:.3f} m, "
        f"reference speed bound {scen.study.padding.speed:g} m/s, horizon {a.horizon:g} s, "
        f"seed {a.seed}; dropped plans by reason (RTA stack), episodes with a violation (rta+, ac+)"
    )
    print(HEADER)
    for row in table(records):
        print(row.line())
    if a.json:
        Path(a.json).write_text(json.dumps(records, indent=1))
    if a.figure and shown is not None:
        from hjreach.plot.planner import plan_map

        _, trace = scen.study.run(scen.patrol_spec(shown, "rta"), record=True)
        path = plan_map(trace, scen.study, a.figure)
        print(f"wrote {path} (episode {shown.episode_id}, {shown.fault.kind})")
    return 0


__all__ = [
    "PLANNER_KINDS",
    "PlanSettings",
    "PlannerInjection",
    "PlannerScenario",
    "make_planner_scenario",
    "mission_time",
]

if __name__ == "__main__":
    quiet_exit(main())
