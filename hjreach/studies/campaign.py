"""Fault-injection campaigns: randomized, seeded, resumable, parallel episodes of an RTA scenario.

A campaign runs N episodes of a :class:`Scenario` (the mountain car; the quadrotor, quad10d). Each
episode is drawn by the scenario from its own generator,
``default_rng(SeedSequence([campaign seed, episode id]))``: a start state in φ_safe and one fault
(the mountain car cycles the kinds by ``id mod len(fault_kinds)``, so they are balanced, and draws
the parameters with :func:`hjreach.studies.faults.sample_fault`). The same episode is run twice,
once with the RTA stack (AC + SC + DM) and once with the AC alone, so the two are compared on the
same starts and the same faults; a scenario that declares ``stacks`` with "sc" also runs its SC
alone (``CampaignConfig.stacks``, ``--stacks``), the mission's safe baseline, and adding a stack to
a finished file runs only that stack on its episodes. Per run the scenario reports the outcome (goal / fall / timeout),
the number of plant steps outside φ_safe (checked at every plant step), the steps under the AC and
the DM's switches.

Results are JSON lines, one per episode, appended (and flushed) as episodes finish, so a killed
campaign loses at most the episodes in flight; re-running with the same file skips the ids already
there (resume) and refuses a file written for another scenario, seed or artifact. Episodes run in
``workers`` processes (``concurrent.futures.ProcessPoolExecutor``), each building the scenario
once. Any episode can be re-run from (seed, id) by :func:`replay`, with its trace saved to MCAP.

    config = CampaignConfig("mountaincar", episodes=1000, workers=2, seed=0, out=Path("mc.jsonl"))
    summary = run_campaign(config);  print(summary.table())
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hjreach.errors import ConfigError, HjreachError
from hjreach.studies.faults import FaultSpec

OUTCOMES: tuple[str, ...] = ("goal", "fall", "timeout")
STACKS: tuple[str, ...] = ("rta", "ac")
#: Every stack a campaign can run: the pair above, and "sc" (the SC alone, PhiSafer ≡ False: the
#: mission's safe baseline) where a scenario declares it in its ``stacks`` attribute.
ALL_STACKS: tuple[str, ...] = ("rta", "ac", "sc")

#: Scenario registry: name -> "module:factory"; factory(**scenario_kwargs) -> Scenario.
SCENARIOS: dict[str, str] = {
    "mountaincar": "hjreach.studies.mountaincar.scenario:make_scenario",
    "quad10d": "hjreach.studies.quad10d.campaign:make_scenario",
    "battery": "hjreach.studies.patrol.campaign:make_battery_scenario",
    "patrol": "hjreach.studies.patrol.campaign:make_patrol_scenario",
    "planner": "hjreach.studies.patrol.planning:make_planner_scenario",
    "exploration": "hjreach.studies.patrol.exploration:make_scenario",
}


#: Scenarios whose only artifact is their model's own, so `hjreach tune-delta MODEL` can run them on
#: each Δ's artifact. The battery scenario also flies the motion primitives' artifact, whose Δ must
#: equal the battery's (`PatrolStudy` refuses a mismatch), so its Δ is not swept alone.
TUNABLE: frozenset[str] = frozenset({"mountaincar", "quad10d"})


@runtime_checkable
class Injected(Protocol):
    """What an episode injects (a fault in the AC or in its environment): a kind, a JSON form."""

    kind: str

    def to_dict(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode: its id, its seed, the start state (in φ_safe) and the fault injected.

    fault: the mountain car's `FaultSpec`, or any scenario's own (`Injected`: a kind, a JSON form);
    its kind names the summary row. assumptions: False for an episode run on purpose outside what the
    artifact assumes (e.g. wind beyond the fitted disturbance bound): reported in its own row, left
    out of "all" and of the verdict. extra: scenario-specific JSON-able facts of the episode (e.g.
    the waypoint order), carried into the record.
    """

    episode_id: int
    seed: int
    start: tuple[float, ...]
    fault: Injected
    progress_expected: bool  # the fault lets the AC (or the SC, once the AC stops) reach the goal
    # (hjreach.studies.faults.allows_progress)
    assumptions: bool = True
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = {
            "id": self.episode_id,
            "seed": self.seed,
            "start": list(self.start),
            "fault": self.fault.to_dict(),
            "progress_expected": self.progress_expected,
            "assumptions": self.assumptions,
        }
        if self.extra:
            d["extra"] = dict(self.extra)
        return d

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], fault_from: Callable[[Any], Injected] = FaultSpec.from_dict
    ) -> EpisodeSpec:
        return cls(
            int(d["id"]),
            int(d["seed"]),
            tuple(float(x) for x in d["start"]),
            fault_from(d["fault"]),
            bool(d["progress_expected"]),
            bool(d.get("assumptions", True)),
            dict(d.get("extra", {})),
        )


@dataclass(frozen=True)
class EpisodeResult:
    """What one run of one stack did.

    outcome: "goal" | "fall" (entered the failure set) | "timeout" (step limit reached).
    steps: plant steps taken. violations: plant steps at which the state was outside φ_safe;
    first_violation: the first such step (None if none). steps_in_ac: plant steps during which the
    AC's command drove the plant. switches: DM mode switches. contained: AC publishes refused by the
    output contract plus AC exceptions the module contained. extra: scenario-specific JSON-able
    figures (e.g. the closest approach), kept in the record.
    """

    stack: str
    outcome: str
    steps: int
    violations: int
    first_violation: int | None
    steps_in_ac: int
    switches: int
    contained: int = 0
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ConfigError(
                "EpisodeResult.outcome", f"must be one of {OUTCOMES}, got {self.outcome!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("stack")
        if not self.extra:
            d.pop("extra")
        else:
            d["extra"] = dict(self.extra)
        return d

    @classmethod
    def from_dict(cls, stack: str, d: Mapping[str, Any]) -> EpisodeResult:
        fv = d.get("first_violation")
        return cls(
            stack,
            str(d["outcome"]),
            int(d["steps"]),
            int(d["violations"]),
            None if fv is None else int(fv),
            int(d["steps_in_ac"]),
            int(d["switches"]),
            int(d.get("contained", 0)),
            dict(d.get("extra", {})),
        )


def record_value(v: Any) -> Any:
    """A value as a campaign record keeps it: NaN/inf as None, floats to 9 significant digits,
    numpy scalars as Python ones, tuples and lists as lists (so a replay's line equals the stored
    one read back from JSON)."""
    if isinstance(v, (tuple, list)):
        return [record_value(x) for x in v]
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return None if not math.isfinite(f) else float(f"{f:.9g}")
    if isinstance(v, (int, np.integer, bool, np.bool_)):
        return v.item() if hasattr(v, "item") else v
    return v


def check_stack(stack: str, supported: Sequence[str] = STACKS) -> None:
    """Refuse a stack the scenario does not run (`supported`: its ``stacks``, default `STACKS`)."""
    if stack not in supported:
        raise ConfigError(
            "stack",
            f"this scenario runs the stacks {', '.join(map(repr, supported))}, got {stack!r}",
        )


def result_from_trace(
    stack: str,
    outcome: str,
    trace: Any,
    *,
    sources: Iterable[str],
    step_s: float,
    duration_s: float,
    ac_share: float,
    switches: int,
    contained: int | None = None,
    extra: Mapping[str, Any] | None = None,
    collisions: int = 0,
    collision_time: float | None = None,
) -> EpisodeResult:
    """One stack's campaign record from its run's trace (`hjreach.rta.trace.Trace`).

    violations: the trace's φ_safe exits of the modules in `sources`, or `collisions` if more (a
    collision the plant saw that no module's φ_safe check did); first_violation: the first exit's
    plant step, else the collision's. steps and steps_in_ac from the run's duration and the AC's
    share of it, in plant steps of `step_s`. contained: the trace's contained faults unless given.
    extra: the scenario's figures, made JSON-able by `record_value`.
    """
    from hjreach.rta.trace import CONTAINED_FAULT

    src = set(sources)
    exits = [e for e in trace.violations if e.source in src]
    first = round(exits[0].time / step_s) if exits else None
    if first is None and collisions:
        first = round((duration_s if collision_time is None else collision_time) / step_s)
    return EpisodeResult(
        stack,
        outcome,
        round(duration_s / step_s),
        max(len(exits), collisions),
        first,
        round(ac_share * duration_s / step_s),
        switches,
        len(trace.of(CONTAINED_FAULT)) if contained is None else contained,
        {k: record_value(v) for k, v in (extra or {}).items()},
    )


@runtime_checkable
class Scenario(Protocol):
    """A case study the campaign can drive: how to draw an episode and how to run it on a stack.

    name: registry name. fault_kinds: the kinds drawn, cycled by episode id. A scenario whose plant
    step is not the artifact's time unit also has ``step_seconds`` (the quadrotor: 0.01 s).
    identity(): JSON-able facts a results file must agree on to be resumed (e.g. the artifact's
    checksum and Δ, the AC weights, the step limit).
    sample_episode(id, seed, rng): an EpisodeSpec with a start in φ_safe and a fault, from rng only.
    run_episode(spec, stack, mcap=None): run "rta" (AC+SC+DM) or "ac" (the faulty AC alone, through
    the same output contract) and return an EpisodeResult; with mcap, write the run's trace there.
    """

    name: str
    fault_kinds: tuple[str, ...]

    def identity(self) -> dict[str, Any]: ...

    def sample_episode(
        self, episode_id: int, seed: int, rng: np.random.Generator
    ) -> EpisodeSpec: ...

    def run_episode(
        self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None
    ) -> EpisodeResult: ...


@dataclass(frozen=True)
class CampaignConfig:
    """A campaign: which scenario (registry name or "module:factory") with which factory arguments,
    how many episodes (ids 0..episodes-1), processes, seed, results file, progress bar."""

    scenario: str
    episodes: int
    workers: int = 1
    seed: int = 0
    out: Path = Path("campaign.jsonl")
    scenario_kwargs: Mapping[str, Any] = field(default_factory=dict)
    progress: bool = True
    stacks: tuple[str, ...] = STACKS

    def __post_init__(self) -> None:
        if int(self.episodes) != self.episodes or self.episodes < 1:
            raise ConfigError("--episodes", f"must be a positive integer, got {self.episodes!r}")
        if int(self.workers) != self.workers or self.workers < 1:
            raise ConfigError("--workers", f"must be a positive integer, got {self.workers!r}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ConfigError("--seed", f"must be a non-negative integer, got {self.seed!r}")
        stacks = tuple(dict.fromkeys(self.stacks))
        bad = [st for st in stacks if st not in ALL_STACKS]
        if not stacks or bad:
            raise ConfigError(
                "--stacks",
                f"must name some of {', '.join(ALL_STACKS)}, got {','.join(self.stacks)!r}",
            )
        object.__setattr__(self, "stacks", stacks)
        object.__setattr__(self, "out", Path(self.out))


def make_scenario(ref: str, kwargs: Mapping[str, Any] | None = None) -> Scenario:
    """Build a scenario from a registry name or "package.module:factory"."""
    target = SCENARIOS.get(ref, ref)
    if ":" not in target:
        raise ConfigError(
            "scenario",
            f"unknown scenario {ref!r}; known: {sorted(SCENARIOS)} "
            "(or give 'package.module:factory')",
        )
    mod, fn = target.split(":", 1)
    factory = getattr(importlib.import_module(mod), fn)
    scen = factory(**dict(kwargs or {}))
    if not isinstance(scen, Scenario):
        raise ConfigError(
            "scenario",
            f"{target} did not return a Scenario (needs name, fault_kinds, "
            "identity, sample_episode, run_episode)",
        )
    return scen


@dataclass(frozen=True)
class Mission:
    """A stack's mission time over a set of episodes, and what it measures.

    steps: plant steps (None when no episode made the progress it counts); how: one line for tables.
    """

    steps: float | None
    how: str


def mission_time(scenario: str, results: Sequence[EpisodeResult]) -> Mission:
    """The mission time of `results` (one stack's episodes). A scenario module may define its own
    ``mission_time(results) -> Mission`` (the quadrotor's ten-second episodes rarely close the loop,
    so it extrapolates a loop from the waypoint rate); otherwise it is the mean steps to the goal
    over the episodes that reached it."""
    target = SCENARIOS.get(scenario, scenario)
    own = getattr(importlib.import_module(target.split(":", 1)[0]), "mission_time", None)
    if own is not None:
        return own(results)
    return Mission(
        StackStats.of(list(results)).mean_steps_to_goal,
        "mean steps to the goal over the episodes that reached it",
    )


def episode_seed(campaign_seed: int, episode_id: int) -> int:
    """The episode's own seed: the first word of SeedSequence([campaign_seed, episode_id])."""
    return int(np.random.SeedSequence([int(campaign_seed), int(episode_id)]).generate_state(1)[0])


def episode_spec(scenario: Scenario, campaign_seed: int, episode_id: int) -> EpisodeSpec:
    """Draw episode `episode_id` of a campaign deterministically from (campaign_seed, episode_id)."""
    seed = episode_seed(campaign_seed, episode_id)
    return scenario.sample_episode(episode_id, seed, np.random.default_rng(seed))


def check_stored_draw(spec: EpisodeSpec, stored: Mapping[str, Any]) -> None:
    """Refuse an episode's stored line whose draw (start, fault, extra, ...) is not the one this
    code makes from the same seed: results from another version of the scenario's sampling."""
    line = spec.to_dict()
    if {k: stored.get(k) for k in line} != json.loads(json.dumps(line)):
        raise HjreachError(
            f"episode {spec.episode_id}: its stored draw differs from the one this code makes "
            "(the scenario's sampling changed; use another --out)"
        )


def run_one(
    scenario: Scenario,
    campaign_seed: int,
    episode_id: int,
    stacks: Iterable[str] = STACKS,
    base: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Run one episode on each of `stacks`; returns its JSON line (as a dict). With `base` (the
    episode's stored line, without these stacks), the line is `base` with them added."""
    t0 = time.perf_counter()
    spec = episode_spec(scenario, campaign_seed, episode_id)
    line = spec.to_dict()
    if base is not None:
        check_stored_draw(spec, base)
        line = {k: v for k, v in base.items() if k not in ("campaign", "wall_s")}
    for stack in stacks:
        line[stack] = scenario.run_episode(spec, stack).to_dict()
    line["wall_s"] = round((base or {}).get("wall_s", 0.0) + time.perf_counter() - t0, 4)
    return line


# ---- worker processes -------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(ref: str, kwargs: Mapping[str, Any], campaign_seed: int) -> None:
    _WORKER["scenario"] = make_scenario(ref, kwargs)
    _WORKER["seed"] = campaign_seed


def _worker_run(
    episode_id: int, stacks: tuple[str, ...], base: Mapping[str, Any] | None
) -> dict[str, Any]:
    return run_one(_WORKER["scenario"], _WORKER["seed"], episode_id, stacks, base)


# ---- results file -----------------------------------------------------------------------------


def _header(scenario: Scenario, config: CampaignConfig) -> dict[str, Any]:
    return {"scenario": scenario.name, "seed": int(config.seed), "identity": scenario.identity()}


def read_results(path: Path, header: dict[str, Any] | None = None) -> dict[int, dict[str, Any]]:
    """Episode id -> line of a results file. With `header`, refuse lines from another campaign.

    A final line without its newline (a campaign killed mid-write) is ignored; any other line that
    is not valid JSON is an error naming the file and the line number.
    """
    path = Path(path)
    if not path.exists():
        return {}
    text = path.read_text()
    lines = text.split("\n")
    complete, tail = lines[:-1], lines[-1]
    done: dict[int, dict[str, Any]] = {}
    for no, raw in enumerate(complete, start=1):
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw)
            eid = int(rec["id"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                "results", f"line {no} is not an episode record ({exc})", source=path
            ) from exc
        if header is not None and rec.get("campaign") != header:
            raise ConfigError(
                "results",
                f"line {no} belongs to another campaign {rec.get('campaign')}; "
                f"this one is {header} (use another --out)",
                source=path,
            )
        done[eid] = rec
    del tail  # an unterminated last line is an interrupted write: dropped and overwritten
    return done


def _truncate_partial_line(path: Path) -> None:
    if path.exists():
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            path.write_bytes(data[: data.rfind(b"\n") + 1])


def _compact(path: Path, done: Mapping[int, dict[str, Any]]) -> None:
    """Rewrite a results file as `done` (its episodes' last lines: a line that added stacks to an
    episode supersedes the one before it), one line per episode, atomically; a file with no
    superseded line is kept."""
    if not path.exists():
        return
    with open(path) as fh:
        if sum(1 for ln in fh if ln.strip()) == len(done):
            return
    tmp = path.with_name(path.name + ".compact")
    tmp.write_text("".join(json.dumps(done[i], separators=(",", ":")) + "\n" for i in sorted(done)))
    tmp.replace(path)


# ---- summary ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StackStats:
    """Aggregate over episodes of one stack: counts per outcome, φ_safe exits, time in AC, switches."""

    episodes: int
    goal: int
    fall: int
    timeout: int
    violation_episodes: int  # episodes with at least one plant step outside φ_safe
    violation_steps: int
    mean_steps_to_goal: float | None
    ac_share: float | None  # steps under the AC / all steps
    mean_switches: float
    contained: int

    @classmethod
    def of(cls, results: list[EpisodeResult]) -> StackStats:
        n = len(results)
        goal_steps = [r.steps for r in results if r.outcome == "goal"]
        steps = sum(r.steps for r in results)
        return cls(
            n,
            sum(r.outcome == "goal" for r in results),
            sum(r.outcome == "fall" for r in results),
            sum(r.outcome == "timeout" for r in results),
            sum(r.violations > 0 for r in results),
            sum(r.violations for r in results),
            float(np.mean(goal_steps)) if goal_steps else None,
            (sum(r.steps_in_ac for r in results) / steps) if steps else None,
            float(np.mean([r.switches for r in results])) if n else 0.0,
            sum(r.contained for r in results),
        )


@dataclass(frozen=True)
class Summary:
    """Campaign figures per fault kind and overall ("all"), per stack, plus the headline checks."""

    scenario: str
    seed: int
    episodes: int
    rows: dict[str, dict[str, StackStats]]  # fault kind | "all" -> stack -> stats
    progress_episodes: int  # episodes whose fault allows progress
    progress_goal: int  # of those, reached the goal with the RTA stack
    wall_s: float = 0.0
    outside: tuple[str, ...] = ()  # kinds whose episodes were all run outside the assumptions
    outside_episodes: int = 0  # episodes outside the assumptions (not in "all", not in the verdict)
    report: str = ""  # the scenario's own lines on these records (its `report`, if it has one)

    @property
    def rta_safe(self) -> bool:
        """0 falls and 0 exits from φ_safe for the RTA stack."""
        a = self.rows.get("all", {}).get("rta")
        return a is not None and a.fall == 0 and a.violation_episodes == 0

    @property
    def protected_safe(self) -> bool:
        """0 falls and 0 exits from φ_safe for each protected stack run (the RTA stack, the SC
        alone), and at least one of them run."""
        a = self.rows.get("all", {})
        run = [a[st] for st in ("rta", "sc") if st in a]
        return bool(run) and all(s.fall == 0 and s.violation_episodes == 0 for s in run)

    @property
    def passed(self) -> bool:
        """The protected stacks safe, and the RTA stack (where run) at the goal in every episode
        whose fault allows progress."""
        a = self.rows.get("all", {})
        reached = "rta" not in a or self.progress_goal == self.progress_episodes
        return self.protected_safe and reached

    def table(self) -> str:
        """A fixed-width table: one row per (fault kind, stack). exits: episodes with a plant state
        outside φ_safe; to goal: mean steps of the episodes that reached it; AC share: steps under
        the AC over all steps; switches: mean DM switches per episode. Kinds run outside the
        assumptions come after "all", marked '*', and count in neither "all" nor the verdict."""
        names = [f"{k}*" if k in self.outside else k for k in self.rows]
        w = max([10, *(len(n) for n in names)])
        head = (
            f"{'fault':<{w}} {'stack':<5} {'eps':>5} {'goal':>5} {'fall':>5} {'tmout':>5} "
            f"{'exits':>5} {'to goal':>10} {'AC share':>8} {'switches':>8}"
        )
        out = [
            f"campaign {self.scenario} seed {self.seed}: {self.episodes} episodes",
            head,
            "-" * len(head),
        ]
        first_out = next((k for k in self.rows if k in self.outside), None)
        for (kind, per), name in zip(self.rows.items(), names):
            if kind in ("all", first_out):
                out.append("-" * len(head))
            for stack, s in per.items():
                msg = "-" if s.mean_steps_to_goal is None else f"{s.mean_steps_to_goal:.1f}"
                share = "-" if s.ac_share is None else f"{100 * s.ac_share:.1f}%"
                out.append(
                    f"{name:<{w}} {stack:<5} {s.episodes:>5} {s.goal:>5} {s.fall:>5} {s.timeout:>5} "
                    f"{s.violation_episodes:>5} {msg:>10} {share:>8} {s.mean_switches:>8.2f}"
                )
        a = self.rows.get("all", {})
        lines = (
            [
                (
                    f"RTA: {a['rta'].fall} falls, {a['rta'].violation_episodes} episodes leaving phi_safe "
                    f"({a['rta'].violation_steps} steps); goal in {self.progress_goal}/{self.progress_episodes} "
                    "episodes whose fault allows progress"
                )
            ]
            if "rta" in a
            else []
        )
        if "ac" in a:
            lines.append(
                f"AC alone: {a['ac'].fall}/{a['ac'].episodes} falls "
                f"({100 * a['ac'].fall / max(1, a['ac'].episodes):.1f}%), "
                f"{a['ac'].violation_episodes} episodes leaving phi_safe"
            )
        if "sc" in a:
            lines.append(
                f"SC alone: {a['sc'].fall} falls, {a['sc'].violation_episodes} episodes leaving "
                f"phi_safe ({a['sc'].violation_steps} steps)"
            )
        if self.outside_episodes:
            lines.append(
                f"* outside the assumptions: {self.outside_episodes} episodes "
                f"({', '.join(self.outside)}), not in 'all' nor in the verdict"
            )
        lines.append(f"verdict: {'PASS' if self.passed else 'FAIL'}")
        return "\n".join(out + lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "episodes": self.episodes,
            "progress_episodes": self.progress_episodes,
            "progress_goal": self.progress_goal,
            "rta_safe": self.rta_safe,
            "protected_safe": self.protected_safe,
            "passed": self.passed,
            "wall_s": self.wall_s,
            "outside": list(self.outside),
            "outside_episodes": self.outside_episodes,
            "report": self.report,
            "rows": {k: {s: asdict(v) for s, v in per.items()} for k, per in self.rows.items()},
        }


def summarize(
    records: Iterable[Mapping[str, Any]],
    *,
    scenario: str = "",
    seed: int = 0,
    kinds: Iterable[str] = (),
    wall_s: float = 0.0,
) -> Summary:
    """Aggregate episode records (lines of a results file) into a Summary.

    "all" and the progress counts take only the episodes within the assumptions (a record's
    "assumptions", default True); kinds with no episode within them follow "all" as their own rows.
    """
    recs = sorted(records, key=lambda r: int(r["id"]))
    order = list(kinds) or sorted({r["fault"]["kind"] for r in recs})
    order += sorted({r["fault"]["kind"] for r in recs} - set(order))
    inside = [r for r in recs if r.get("assumptions", True)]
    seen_in = {r["fault"]["kind"] for r in inside}
    outside = tuple(
        k for k in order if k not in seen_in and any(r["fault"]["kind"] == k for r in recs)
    )
    rows: dict[str, dict[str, StackStats]] = {}
    for kind in [*(k for k in order if k not in outside), "all", *outside]:
        sel = [
            r
            for r in (inside if kind == "all" else recs)
            if kind == "all" or r["fault"]["kind"] == kind
        ]
        if not sel:
            continue
        rows[kind] = {
            st: StackStats.of([EpisodeResult.from_dict(st, r[st]) for r in sel if st in r])
            for st in ALL_STACKS
            if any(st in r for r in sel)
        }
    prog = [r for r in inside if r.get("progress_expected")]
    return Summary(
        scenario,
        seed,
        len(recs),
        rows,
        len(prog),
        sum(1 for r in prog if r.get("rta", {}).get("outcome") == "goal"),
        wall_s,
        outside,
        len(recs) - len(inside),
    )


# ---- entry points -----------------------------------------------------------------------------


def run_campaign(config: CampaignConfig) -> Summary:
    """Run (or resume) a campaign; returns the summary over episode ids 0..episodes-1.

    Lines are appended to `config.out` as episodes finish; ids already in the file are skipped.
    """
    scenario = make_scenario(config.scenario, config.scenario_kwargs)
    header = _header(scenario, config)
    out = config.out
    supported = tuple(getattr(scenario, "stacks", STACKS))
    for st in config.stacks:
        check_stack(st, supported)
    done = read_results(out, header)
    # per id: the stacks its stored line lacks (all of them when it has none)
    missing = {
        i: tuple(st for st in config.stacks if st not in done.get(i, {}))
        for i in range(config.episodes)
    }
    todo = [i for i in range(config.episodes) if missing[i]]
    out.parent.mkdir(parents=True, exist_ok=True)
    _truncate_partial_line(out)
    t0 = time.perf_counter()
    from hjreach.progress import Bar, say

    if done and config.progress:
        say(
            f"campaign {scenario.name}: resumed {len(done)} of {config.episodes} episodes from {out}; "
            f"{len(todo)} to run ({', '.join(config.stacks)})"
        )
    bar = Bar(len(todo), f"campaign {scenario.name}", unit="ep", enabled=config.progress)
    with open(out, "a") as fh:

        def emit(line: dict[str, Any]) -> None:
            rec = {"campaign": header, **line}
            fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
            fh.flush()
            done[int(line["id"])] = rec
            bar.update(1)

        def failed(i: int, exc: BaseException) -> HjreachError:
            return HjreachError(
                f"episode {i} of campaign {header['scenario']} seed {config.seed} failed: "
                f"{type(exc).__name__}: {exc} (finished episodes are in {out}; re-run "
                f"this one alone with --replay {i})"
            )

        try:
            if config.workers == 1 or len(todo) <= 1:
                for i in todo:
                    try:
                        line = run_one(scenario, config.seed, i, missing[i], done.get(i))
                    except Exception as exc:
                        raise failed(i, exc) from exc
                    emit(line)
            else:
                # fork is fast, but unsafe once jax (multithreaded) is loaded in this process
                ctx = multiprocessing.get_context("spawn" if "jax" in sys.modules else "fork")
                with ProcessPoolExecutor(
                    max_workers=config.workers,
                    mp_context=ctx,
                    initializer=_init_worker,
                    initargs=(config.scenario, dict(config.scenario_kwargs), config.seed),
                ) as pool:
                    futures = {
                        pool.submit(_worker_run, i, missing[i], done.get(i)): i for i in todo
                    }
                    try:
                        for fut in as_completed(futures):
                            try:
                                line = fut.result()
                            except Exception as exc:
                                raise failed(futures[fut], exc) from exc
                            emit(line)
                    except BaseException:  # an episode failed or Ctrl-C: drop what has not started
                        pool.shutdown(wait=True, cancel_futures=True)
                        raise
        finally:
            bar.close()
    _compact(out, done)
    sel = [done[i] for i in range(config.episodes) if i in done]
    summary = summarize(
        sel,
        scenario=scenario.name,
        seed=config.seed,
        kinds=scenario.fault_kinds,
        wall_s=time.perf_counter() - t0,
    )
    if hasattr(scenario, "report"):  # a scenario's own figures (e.g. the quadrotor's P2b, AC share)
        summary = replace(summary, report=scenario.report(sel))
    return summary


def replay(
    config: CampaignConfig,
    episode_id: int,
    *,
    mcap: Path | None = None,
    stacks: Iterable[str] = STACKS,
) -> dict[str, Any]:
    """Re-run episode `episode_id` of the campaign (from its seed and id) on each stack.

    With `mcap`, the RTA run's trace is written there (the AC-alone run's to `<stem>_ac.mcap`).
    Returns the episode's line, plus "matches_record": whether it equals the line stored in
    `config.out` for that id (None when the file has no such line).
    """
    scenario = make_scenario(config.scenario, config.scenario_kwargs)
    spec = episode_spec(scenario, config.seed, episode_id)
    line: dict[str, Any] = spec.to_dict()
    for stack in stacks:
        path = None
        if mcap is not None:
            mcap = Path(mcap)
            path = mcap if stack == "rta" else mcap.with_name(f"{mcap.stem}_{stack}{mcap.suffix}")
        line[stack] = scenario.run_episode(spec, stack, mcap=path).to_dict()
    stored = (
        read_results(config.out, _header(scenario, config)).get(episode_id)
        if config.out.exists()
        else None
    )
    line["matches_record"] = (
        None if stored is None else all(stored.get(s) == line[s] for s in stacks)
    )
    return line


def main(args: argparse.Namespace) -> int:
    """`hjreach campaign <model> --episodes N [--workers K] [--seed S] [--out F] [--replay ID --mcap FILE]`.

    Prints the summary table and writes it as JSON to `<out>.summary.json`. Exit status 0 when the
    RTA stack was safe and reached the goal wherever the fault allows progress, 1 otherwise (so a
    CI job fails on a breach).
    """
    kwargs: dict[str, Any] = {}
    if getattr(args, "artifact", None):
        kwargs["artifact"] = args.artifact
    config = CampaignConfig(
        args.model,
        episodes=int(args.episodes),
        workers=int(args.workers),
        seed=int(args.seed),
        out=Path(args.out),
        scenario_kwargs=kwargs,
        progress=not getattr(args, "quiet", False),
        stacks=STACKS if getattr(args, "stacks", None) is None else args.stacks,
    )
    if getattr(args, "replay", None) is not None:
        line = replay(
            config,
            int(args.replay),
            mcap=Path(args.mcap) if args.mcap else None,
            stacks=config.stacks,
        )
        print(json.dumps(line, indent=1))
        if args.mcap:
            print(f"wrote trace to {args.mcap}")
        guarded = [line[st] for st in ("rta", "sc") if st in line]
        return 0 if all(r["violations"] == 0 and r["outcome"] != "fall" for r in guarded) else 1
    if getattr(args, "mcap", None):
        raise ConfigError("--mcap", "only with --replay EPISODE")
    summary = run_campaign(config)
    print(summary.table())
    if summary.report:
        print(summary.report)
    side = config.out.with_name(config.out.name + ".summary.json")
    side.write_text(json.dumps(summary.to_dict(), indent=1) + "\n")
    print(
        f"results in {config.out} ({summary.episodes} episodes, {summary.wall_s:.1f} s this run, "
        f"{config.workers} worker(s)); summary in {side}"
    )
    return 0 if summary.passed else 1
