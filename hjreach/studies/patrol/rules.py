"""The battery rules side by side (SOTER §5.2): the paper's constant reserve against the reserve by altitude.

    python -m hjreach.studies.patrol.rules --episodes 20 --figure rules.png
    python -m hjreach.studies.patrol.rules --episodes 24 --charge-seconds 1 45   # both thresholds

Each episode (drawn as the battery campaign draws them, `hjreach.studies.patrol.campaign`, with a
wider charge band: the start charge is the altitude rule's threshold plus ``charge_seconds`` of
nominal hover drain) is flown twice with the full RTA stack, once per rule:

- ``paper``: TTF2D ⇔ b − cost* < T_max(h_max) (+ the landing delay's charge), the constant reserve;
- ``altitude``: TTF2D ⇔ b − cost* < T_max(h) (+ the same), the reserve by altitude.

The table gives, per rule, the mean patrol time before the landing starts, the mission time the
altitude rule gains on the same episodes, the charge at touchdown (mean and minimum; it must be
> 0 in every episode), landings, φ_safe exits of either module, and the share of episodes in which
the constant rule lands *needlessly early*: its take-over state (or the start, when it starts below
its threshold and lands at once) is outside the altitude rule's TTF2D, i.e. the drone had charge
to fly on at that altitude. The figure draws charge against time for both rules on one episode,
with φ_safe's floor T_max(h(t)) of each flight.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from hjreach.studies.campaign import episode_spec
from hjreach.studies.patrol.battery import RULES
from hjreach.studies.patrol.campaign import PatrolScenario, Settings
from hjreach.studies.patrol.stack import BATTERY, PatrolResult


@dataclass(frozen=True)
class RuleRow:
    """One rule over the episodes (s, charge fractions, shares)."""

    rule: str
    episodes: int
    patrol_s: float
    gained_s: float
    touchdown_mean: float | None
    touchdown_min: float | None
    landed: int
    exits: int
    needless_early: float | None

    def line(self) -> str:
        def f(v, fmt):
            return "-" if v is None else format(v, fmt)

        return (
            f"{self.rule:<9} {self.episodes:>4} {self.patrol_s:>9.1f} {self.gained_s:>8.1f} "
            f"{f(self.touchdown_mean, '.5f'):>9} {f(self.touchdown_min, '.5f'):>9} "
            f"{self.landed:>6} {self.exits:>5} {f(None if self.needless_early is None else 100 * self.needless_early, '.1f'):>9}"
        )


HEADER = "rule        eps  patrol_s gained_s touch_mean touch_min landed exits needless%"


def _patrol_s(r: dict) -> float:
    """Seconds flown before the landing starts (the whole run when it never does)."""
    ls = r["landing_start"]
    return float(r["duration"] if ls is None else min(r["duration"], ls))


def _needless(scen: PatrolScenario, r: PatrolResult, trace, b0: float, h0: float) -> bool:
    """The constant rule's take-over state lies outside the altitude rule's TTF2D."""
    take = [e for e in trace.switches(BATTERY) if e.data["to"] == "SC"]
    s = np.asarray(take[0].state, float) if take else np.array([b0, h0])
    return not bool(scen.study.batt.holds(RULES["altitude"], s))


def compare_rules(
    episodes: int = 10,
    *,
    seed: int = 0,
    horizon: float = 40.0,
    charge_seconds: tuple[float, float] = (1.0, 25.0),
    artifact: str | Path | None = None,
    battery_artifact: str | Path | None = None,
    figure: str | Path | None = None,
) -> tuple[list[RuleRow], list[dict]]:
    """(one row per rule, per-episode records); with `figure`, the charge plot of episode 0."""
    scen = PatrolScenario(
        artifact,
        battery_artifact,
        Settings(
            scenario="battery",
            horizon=horizon,
            charge_seconds=charge_seconds,
        ),
    )
    kinds = tuple(k for k in scen.fault_kinds if k != "drain_beyond")
    records, traces = [], {}
    for i in range(episodes):
        spec = episode_spec(scen, seed, i)
        if spec.fault.kind not in kinds:
            continue
        rec = {"id": i, "kind": spec.fault.kind, "b0": spec.start[6], "h0": spec.start[2]}
        for rule in RULES:
            ps = replace(scen.patrol_spec(spec, "rta"), rule=rule)
            r, trace = scen.study.run(ps, record=figure is not None and not traces.get(rule))
            rec[rule] = asdict(r)
            if rule == "paper":
                rec["needless_early"] = _needless(scen, r, trace, ps.b0, ps.start[2])
            if figure is not None and rule not in traces:
                traces[rule] = trace
        records.append(rec)
    rows = []
    for rule in RULES:
        rs = [rec[rule] for rec in records]
        patrol = [_patrol_s(r) for r in rs]
        base = [_patrol_s(rec["paper"]) for rec in records]
        td = [r["touchdown_charge"] for r in rs if r["touchdown_charge"] is not None]
        rows.append(
            RuleRow(
                rule,
                len(rs),
                float(np.mean(patrol)) if rs else 0.0,
                float(np.mean(np.subtract(patrol, base))) if rs else 0.0,
                float(np.mean(td)) if td else None,
                float(np.min(td)) if td else None,
                sum(r["landed"] for r in rs),
                sum(r["battery_exits"] + r["motion_exits"] for r in rs),
                float(np.mean([rec["needless_early"] for rec in records]))
                if rule == "paper" and records
                else None,
            )
        )
    if figure is not None and traces:
        from hjreach.plot.patrol import charge_plot

        charge_plot(traces, scen.study.batt, figure)
    return rows, records


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="the battery rules compared on the same episodes")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--horizon", type=float, default=40.0)
    ap.add_argument(
        "--charge-seconds",
        type=float,
        nargs=2,
        default=(1.0, 25.0),
        metavar=("LO", "HI"),
        help="start charge: the altitude rule's threshold plus LO..HI s of hover drain (default "
        "1 25; the constant rule's threshold lies about 20 s of hover above it at street altitudes, "
        "so a band reaching above that lets the constant rule fly in some episodes)",
    )
    ap.add_argument("--artifact", default=None, help="motion-primitive (quad10d) artifact")
    ap.add_argument("--battery-artifact", default=None)
    ap.add_argument("--figure", default="battery_rules.png", help="charge against time (PNG)")
    ap.add_argument("--json", default=None, help="per-episode records")
    a = ap.parse_args(argv)
    rows, records = compare_rules(
        a.episodes,
        seed=a.seed,
        horizon=a.horizon,
        charge_seconds=tuple(a.charge_seconds),
        artifact=a.artifact,
        battery_artifact=a.battery_artifact,
        figure=a.figure,
    )
    print(HEADER)
    for r in rows:
        print(r.line())
    print(
        "patrol_s: mean time before the landing starts; gained_s: against the paper's rule on the "
        "same episodes; touch_*: charge at touchdown (b at the spot - T_max(spot)); needless%: the "
        "paper's rule took over where the altitude rule would have flown on"
    )
    if a.figure:
        print(f"wrote {a.figure}")
    if a.json:
        Path(a.json).write_text(json.dumps(records, indent=1))
    return 0 if all(r.exits == 0 for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
