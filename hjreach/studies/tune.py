"""`hjreach tune-delta MODEL --deltas LIST`: choosing Δ from evidence (SOTER Remark 4.3 leaves it open).

Per Δ (in the model's time unit, `PipelineSpec.time_unit`, which the artifact states as its
`time_unit`):

1. **Artifact.** Validated by the pipeline's own rule (`synth.pipeline.validate_run`; a Δ outside
   the admissible range is *refused* and reported, never solved), then synthesized with
   `make_artifact`, or reused from ``--cache DIR`` where a file with the same key exists (key:
   model, Δ, resolution, the merged parameters, the periods, the map's bytes, the hjreach version).
2. **Well-formedness.** The pipeline's `check` plus the CLI's useless-artifact rule
   (`hjreach.cli.assess`: every check passes, φ_safe and PhiSafer above the model's minimum shares).
   Well-formedness alone decides whether a Δ may be recommended.
3. **Campaign.** A short fault-injection campaign with that artifact (`hjreach.studies.campaign`,
   the model's scenario when it is in `hjreach.studies.campaign.TUNABLE`, episodes drawn from
   (seed, id) exactly as `hjreach campaign` draws them). Other models get the synthesis columns
   only (battery: its campaign also flies the motion artifact, whose Δ must be the same).

The table: Δ, P3 margin, PhiSafer share of φ_safe, AC share of mission time, mission time under RTA
(the scenario's `mission_time`: the mean time to the goal, or for the quadrotor a loop's time from
its waypoint rate), DM switches per minute, violations (RTA episodes leaving
φ_safe or falling). The recommendation is the well-formed Δ with the largest AC share among those
whose campaign saw no violation. A violation of a well-formed artifact is a *bug* (the artifact's
guarantee or the runtime is wrong): it is reported with the episode to replay, the Δ is not
recommended, and the command exits 1; it is never traded against AC share.

**P3 margin.** Where the checks report a slack (`CheckResult.worst_slack`, the audits of quad10d:
the smallest φ_safe margin a counterexample search met, m), the smallest one. Otherwise (mountain
car: the cell DP is exact and its checks are pass/fail) the *share gap*: the share of φ_safe that is
outside TTF2D but not in PhiSafer, i.e. {2Δ < T ≤ kΔ}, the states that keep the AC but are not
handed back. P3 holds with room (k - 2)Δ steps there; the gap is how much of φ_safe that costs.

Parallelism: every solve, check and campaign shard is a task on Dask (`distributed`): a local
process cluster by default, a user's cluster with ``--scheduler ADDRESS`` (workers need hjreach
installed; artifacts travel as bytes, so no shared file system is assumed), or none with
``--serial``. The serial path runs the same task functions in this process, so the tables agree.
This module imports neither dask nor jax nor matplotlib at import time (`add_arguments` is cheap).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shlex
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hjreach.errors import ConfigError, HjreachError

#: campaign episodes per Dask task (a shard); episodes are drawn from (seed, id), so the sharding
#: does not change any episode
DEFAULT_SHARD = 8
DEFAULT_EPISODES = 32


# ---------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class TuneConfig:
    """A sweep: the model, the Δ values (model time unit), the synthesis settings shared by every Δ,
    and the campaign's size. episodes = 0 skips the campaigns. cache: directory of reusable
    artifacts (None: artifacts are not kept)."""

    model: str
    deltas: tuple[float, ...]
    resolution: str = "coarse"
    params: Mapping[str, Any] = field(default_factory=dict)
    ac_period: float | None = None
    sc_period: float | None = None
    map_file: str | None = None
    episodes: int = DEFAULT_EPISODES
    shard: int = DEFAULT_SHARD
    seed: int = 0
    cache: Path | None = None
    command: str = ""

    def __post_init__(self) -> None:
        if not self.deltas:
            raise ConfigError("--deltas", "give at least one delta")
        if len(set(self.deltas)) != len(self.deltas):
            raise ConfigError("--deltas", f"repeated values in {list(self.deltas)}")
        for name, v, lo in (
            ("--episodes", self.episodes, 0),
            ("--shard", self.shard, 1),
            ("--seed", self.seed, 0),
        ):
            if int(v) != v or v < lo:
                raise ConfigError(name, f"must be a whole number >= {lo}, got {v!r}")
        if self.cache is not None:
            object.__setattr__(self, "cache", Path(self.cache))
        object.__setattr__(self, "deltas", tuple(float(d) for d in self.deltas))
        object.__setattr__(self, "params", dict(self.params))


def parse_deltas(text: str) -> tuple[float, ...]:
    """'1,2,4' or '1 2 4' -> (1.0, 2.0, 4.0); anything that is not a finite number is refused."""
    items = [t for t in text.replace(",", " ").split() if t]
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise ConfigError(
                "--deltas", f"{t!r} is not a number (give e.g. --deltas 1,2,4)"
            ) from None
        if not math.isfinite(v):
            raise ConfigError("--deltas", f"{t!r} is not finite")
        out.append(v)
    if not out:
        raise ConfigError("--deltas", "give at least one delta, e.g. --deltas 1,2,4")
    return tuple(out)


# ------------------------------------------------------------------------------- worker tasks
# Module-level functions (Dask pickles them by reference: workers import hjreach.studies.tune).
# Artifacts move as the .h5 file's bytes.


#: glibc mallopt parameters (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MALLOPT_DONE: list[bool] = []  # once per process


def _numpy_friendly_malloc() -> None:
    """Undo Dask's `MALLOC_TRIM_THRESHOLD_=65536` in a worker process (distributed sets it for every
    nanny-spawned worker). The fixed threshold switches off glibc's dynamic mmap threshold, so each
    of the DPs' grid-sized temporaries is a fresh mmap with page faults: measured 4x slower (mountain
    car Δ = 2 at coarse: solve 12.4 s in a default Dask worker, 3.2 s without the setting, 2.8 s in
    this process). Raising both thresholds at run time (mallopt) restores the speed, also on a
    user's cluster; nothing happens where the variable is not set or libc is not glibc."""
    import ctypes
    import ctypes.util
    import os

    if not os.environ.get("MALLOC_TRIM_THRESHOLD_") or _MALLOPT_DONE:
        return
    _MALLOPT_DONE.append(True)
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt(_M_MMAP_THRESHOLD, 32 * 2**20)
        libc.mallopt(_M_TRIM_THRESHOLD, 128 * 2**20)
    except (OSError, AttributeError):  # not glibc: leave the allocator alone
        pass


def _to_bytes(art: Any) -> bytes:
    from hjreach.artifact import write_artifact

    with tempfile.TemporaryDirectory(prefix="hjreach-tune-") as tmp:
        path = write_artifact(Path(tmp) / "a.h5", art)
        return Path(path).read_bytes()


def _from_bytes(data: bytes) -> Any:
    from hjreach.artifact import read_artifact

    with tempfile.TemporaryDirectory(prefix="hjreach-tune-") as tmp:
        path = Path(tmp) / "a.h5"
        path.write_bytes(data)
        return read_artifact(path)


def solve_task(
    model: str,
    delta: float,
    resolution: str,
    params: Mapping[str, Any],
    ac_period: float,
    sc_period: float,
    map_bytes: bytes | None,
    command: str,
) -> dict[str, Any]:
    """Synthesize one artifact; returns {"bytes": the .h5 file, "seconds": wall time}, or
    {"refused": why} when the pipeline refuses the run (an HjreachError naming its rule)."""
    _numpy_friendly_malloc()
    from synth.pipeline import get

    pipe = get(model)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hjreach-tune-map-") as tmp:
        map_file = None
        if map_bytes is not None:
            map_file = str(Path(tmp) / "map.json")
            Path(map_file).write_bytes(map_bytes)
        try:
            art = pipe.make_artifact(
                delta=delta,
                resolution=resolution,
                params=dict(params),
                ac_period=ac_period,
                sc_period=sc_period,
                map_file=map_file,
                progress=False,
                command=command,
            )
        except (
            HjreachError
        ) as exc:  # the pipeline refused (its own rule, named): a result, not a crash
            return {"refused": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0}
    return {"bytes": _to_bytes(art), "seconds": time.perf_counter() - t0}


def evaluate_task(
    model: str, solved: Mapping[str, Any], ac_period: float, sc_period: float
) -> dict[str, Any] | None:
    """Well-formedness of one artifact: the pipeline's checks, region shares, the CLI's assess rule
    (None when the synthesis was refused)."""
    if "refused" in solved:
        return None
    _numpy_friendly_malloc()
    from hjreach.cli import assess
    from hjreach.rta.lookup import LoadedArtifact
    from synth.pipeline import get

    pipe = get(model)
    art = _from_bytes(solved["bytes"])
    t0 = time.perf_counter()
    checks = pipe.check(art, ac_period=ac_period, sc_period=sc_period)
    shares = LoadedArtifact(art).region_shares()
    problems = assess(art, pipe.SPEC, checks, shares)
    return {
        "model": art.model,
        "delta": float(art.delta),
        "time_unit": art.time_unit,
        "plant_step": art.plant_step,
        "checks": [
            {
                "name": c.name,
                "passed": bool(c.passed),
                "detail": c.detail,
                "worst_slack": c.worst_slack,
            }
            for c in checks
        ],
        "problems": list(problems),
        "shares": {k: v for k, v in shares.items() if k != "samples"},
        "seconds": time.perf_counter() - t0,
    }


def campaign_shard_task(
    scenario: str, solved: Mapping[str, Any], seed: int, ids: Sequence[int]
) -> dict[str, Any] | None:
    """Episodes `ids` of the campaign (scenario, seed) with this artifact: their JSON lines and the
    campaign header (`hjreach.studies.campaign` results-file format)."""
    if "refused" in solved:
        return None
    _numpy_friendly_malloc()
    from hjreach.studies.campaign import make_scenario, run_one

    with tempfile.TemporaryDirectory(prefix="hjreach-tune-") as tmp:
        path = Path(tmp) / "artifact.h5"
        path.write_bytes(solved["bytes"])
        scen = make_scenario(scenario, {"artifact": str(path)})
        header = {"scenario": scen.name, "seed": int(seed), "identity": scen.identity()}
        lines = [run_one(scen, seed, int(i)) for i in ids]
    return {
        "header": header,
        "lines": lines,
        "kinds": list(scen.fault_kinds),
        "step_seconds": getattr(scen, "step_seconds", None),
    }


# ---------------------------------------------------------------------------------- executors


class _Done:
    """A finished serial task (its value or its exception), standing in for a Dask future."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]):
        self.value: Any = None
        self.error: BaseException | None = None
        try:
            self.value = fn(*(a.result() if isinstance(a, _Done) else a for a in args))
        except Exception as exc:  # noqa: BLE001 - kept and re-raised by result(), like a future
            self.error = exc

    def result(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.value


class SerialExecutor:
    """Runs each task at submission, in this process (the reference path for the Dask one)."""

    def submit(self, fn: Callable[..., Any], *args: Any) -> _Done:
        return _Done(fn, args)

    def watch(self, future: Any, label: str, note: Callable[[str], None]) -> None:
        """Serial tasks are done at submission: `_collect` reports them in order."""


class DaskExecutor:
    """Submits tasks to a `distributed.Client` (futures as arguments are resolved by Dask)."""

    def __init__(self, client: Any):
        self.client = client

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self.client.submit(fn, *args, pure=False)

    def watch(self, future: Any, label: str, note: Callable[[str], None]) -> None:
        """Say when `future` finishes (in completion order; the rows are collected in Δ order)."""
        future.add_done_callback(lambda f: note(f"{label}: {f.status}"))


# --------------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class DeltaRow:
    """One Δ of the sweep. status: "ok" (well-formed), "ill-formed", "refused" (not admissible, or
    the pipeline refused the solve by one of its rules, e.g. a convergence order too low to bound
    the discretization error; no artifact) or "failed" (a solve, check or campaign crashed: a bug). Campaign fields are None when no
    campaign ran. ac_share: RTA steps under the AC / all RTA steps; mission: the RTA's mission time
    in the time unit, as `mission_how` says (the scenario's `mission_time`: mean time to the goal,
    or the quadrotor's loop time from its waypoint rate); switches_per_min: DM switches per minute of RTA run time; violation_episodes:
    RTA episodes with a plant state outside φ_safe; falls: RTA episodes that fell (the model's
    failure set)."""

    delta: float
    status: str
    reasons: tuple[str, ...] = ()
    cached: bool = False
    p3_margin: float | None = None
    p3_margin_kind: str = ""  # "slack" (m, from the checks) | "share gap" (of φ_safe)
    phi_safe_share: float | None = None
    phi_safer_share: float | None = None
    ac_share: float | None = None
    mission: float | None = None
    mission_how: str | None = None
    switches_per_min: float | None = None
    episodes: int = 0
    violation_episodes: int | None = None
    violation_steps: int | None = None
    falls: int | None = None
    goal: int | None = None
    progress_goal: str | None = None  # "reached/expected" over episodes whose fault allows progress
    violating_ids: tuple[int, ...] = ()
    artifact: str | None = None  # cached file
    campaign_file: str | None = None
    wall: dict[str, float] = field(default_factory=dict, compare=False)

    @property
    def well_formed(self) -> bool:
        return self.status == "ok"

    @property
    def violated(self) -> bool:
        return bool(self.violation_episodes) or bool(self.falls)


@dataclass(frozen=True)
class TuneResult:
    """The sweep's rows (in the order given), the recommended Δ (None if none qualifies) and why."""

    model: str
    time_unit: str
    rows: tuple[DeltaRow, ...]
    recommended: float | None
    reason: str
    campaign: str | None  # the scenario name, None when the model has none
    seed: int
    wall_s: float = field(default=0.0, compare=False)

    @property
    def bugs(self) -> list[DeltaRow]:
        """Well-formed Δ whose campaign saw the RTA leave φ_safe or fall."""
        return [r for r in self.rows if r.well_formed and r.violated]

    def table(self) -> str:
        return format_table(self)

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "time_unit": self.time_unit,
            "recommended": self.recommended,
            "reason": self.reason,
            "campaign": self.campaign,
            "seed": self.seed,
            "wall_s": self.wall_s,
            "rows": [asdict(r) for r in self.rows],
        }


def recommend(rows: Sequence[DeltaRow]) -> tuple[float | None, str]:
    """The well-formed, violation-free Δ with the largest AC share (ties: larger PhiSafer share,
    then the smaller Δ). Ill-formed, refused or failed Δ and Δ with violations never qualify."""
    ok = [r for r in rows if r.well_formed]
    if not ok:
        return None, "no delta is well-formed"
    measured = [r for r in ok if r.ac_share is not None]
    if not measured:
        return None, (
            "no campaign ran, so no AC share was measured; well-formed: "
            + ", ".join(f"{r.delta:g}" for r in ok)
        )
    clean = [r for r in measured if not r.violated]
    if not clean:
        return None, "every well-formed delta had violations in its campaign (bugs, see above)"
    best = max(clean, key=lambda r: (r.ac_share, r.phi_safer_share or 0.0, -r.delta))
    return best.delta, (
        f"largest AC share ({100 * best.ac_share:.1f} %) among the {len(clean)} well-formed, "
        "violation-free deltas"
    )


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def format_table(res: TuneResult) -> str:
    """Fixed-width table, one row per Δ, then the reasons of the rows that are not ok and the
    recommendation."""
    u = res.time_unit
    head = (
        f"{'delta':>7} {'status':<13} {'P3 margin':>12} {'PhiSafer':>8} {'AC share':>8} "
        f"{'mission':>9} {'goal':>7} {'sw/min':>7} {'violations':>10}"
    )
    out = [
        f"tune-delta {res.model}: delta in {u}; campaign "
        + (
            f"{res.campaign} seed {res.seed}"
            if res.campaign
            else "none (no campaign scenario for this model)"
        ),
        head,
        "-" * len(head),
    ]
    notes = []
    for r in res.rows:
        if r.p3_margin is None:
            margin = "-"
        elif r.p3_margin_kind == "slack":
            margin = f"{r.p3_margin:.3g} m"
        else:
            margin = f"gap {100 * r.p3_margin:.1f}%"
        mission = "-" if r.mission is None else f"{r.mission:.1f}"
        goal = "-" if r.goal is None else f"{r.goal}/{r.episodes}"
        sw = "-" if r.switches_per_min is None else f"{r.switches_per_min:.2f}"
        if r.violation_episodes is None:
            viol = "-"
        else:
            viol = f"{r.violation_episodes}" + (f" +{r.falls}f" if r.falls else "")
        mark = "*" if res.recommended is not None and r.delta == res.recommended else " "
        status = r.status + ("(c)" if r.cached else "")
        out.append(
            f"{r.delta:>6g}{mark} {status:<13} {margin:>12} {_pct(r.phi_safer_share):>8} "
            f"{_pct(r.ac_share):>8} {mission:>9} {goal:>7} {sw:>7} {viol:>10}"
        )
        for why in r.reasons:
            notes.append(f"  delta {r.delta:g} {r.status}: {why}")
    out.append("-" * len(head))
    unit = "steps" if u == "step" else "s"
    how = next((r.mission_how for r in res.rows if r.mission_how), "mean to the goal")
    out.append(
        f"PhiSafer: share of phi_safe; AC share: RTA time under the AC; mission: RTA, {unit}, {how}; goal: RTA episodes reaching it; sw/min: DM switches per minute; violations: RTA episodes leaving phi_safe (+falls); "
        "(c): artifact from the cache"
    )
    out += notes
    for r in res.bugs:
        out.append(
            f"  BUG delta {r.delta:g}: a well-formed artifact, yet the RTA left phi_safe in "
            f"{r.violation_episodes} episode(s) ({r.violation_steps} steps), {r.falls} fall(s); "
            f"episodes {list(r.violating_ids)[:10]}"
            + (
                f"; replay: hjreach campaign {res.model} --artifact {shlex.quote(r.artifact)} --out "
                f"{shlex.quote(r.campaign_file)} --seed {res.seed} --replay {r.violating_ids[0]} "
                "--mcap bug.mcap"
                if r.artifact and r.campaign_file and r.violating_ids
                else " (rerun with --cache DIR to keep the artifact and the episodes for replay)"
            )
        )
    out.append(
        f"recommended delta: {res.recommended:g} {u} ({res.reason})"
        if res.recommended is not None
        else f"no recommendation: {res.reason}"
    )
    return "\n".join(out)


# ------------------------------------------------------------------------------------------ cache


def cache_key(
    model: str,
    delta: float,
    resolution: str,
    params: Mapping[str, Any],
    ac_period: float,
    sc_period: float,
    map_bytes: bytes | None,
) -> str:
    """SHA-256 over what the artifact depends on (the parameters merged with the model's defaults,
    so `--set k=3` and the default k = 3 share a file) and the hjreach version."""
    from hjreach import __version__

    doc = {
        "model": model,
        "delta": float(delta),
        "resolution": resolution,
        "params": {k: params[k] for k in sorted(params)},
        "ac_period": float(ac_period),
        "sc_period": float(sc_period),
        "map": None if map_bytes is None else hashlib.sha256(map_bytes).hexdigest(),
        "hjreach": __version__,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _cache_path(cache: Path, model: str, delta: float, resolution: str, key: str) -> Path:
    return cache / f"{model}_delta{delta:g}_{resolution}_{key[:12]}.h5"


def _read_cached(path: Path, model: str, delta: float) -> bytes | None:
    """The cached file's bytes if it reads as a verified artifact for (model, Δ); None otherwise."""
    from hjreach.artifact import read_artifact
    from hjreach.errors import ArtifactError

    if not path.is_file():
        return None
    try:
        art = read_artifact(path)
    except ArtifactError:
        return None
    if art.model != model or not math.isclose(float(art.delta), delta, rel_tol=1e-12):
        return None
    return path.read_bytes()


# ------------------------------------------------------------------------------------------ sweep


def _campaign_scenario(model: str) -> str | None:
    from hjreach.studies.campaign import TUNABLE

    return model if model in TUNABLE else None


def _p3_margin(ev: Mapping[str, Any]) -> tuple[float | None, str]:
    slacks = [c["worst_slack"] for c in ev["checks"] if c.get("worst_slack") is not None]
    if slacks:
        return float(min(slacks)), "slack"
    s = ev["shares"]
    if s.get("ac_keeps") is None or s.get("phi_safer") is None:
        return None, ""
    return float(s["ac_keeps"] - s["phi_safer"]), "share gap"


def tune(config: TuneConfig, executor: Any | None = None, *, progress: bool = False) -> TuneResult:
    """Run the sweep on `executor` (SerialExecutor when None; DaskExecutor(client) for Dask)."""
    from hjreach.progress import say
    from synth._params import merge_params
    from synth.pipeline import get, validate_run

    t_start = time.perf_counter()
    ex = executor or SerialExecutor()
    pipe = get(config.model)
    spec = pipe.SPEC
    params = merge_params(config.model, spec.defaults, config.params)
    map_bytes = Path(config.map_file).read_bytes() if config.map_file else None
    scenario = _campaign_scenario(config.model) if config.episodes > 0 else None
    if config.cache is not None:
        if config.cache.exists() and not config.cache.is_dir():
            raise ConfigError("--cache", "is not a directory", source=config.cache)
        config.cache.mkdir(parents=True, exist_ok=True)

    def note(msg: str) -> None:
        if progress:
            say(f"tune-delta {config.model}: {msg}")

    # submit everything first (solves, checks and shards of different deltas run side by side)
    plan: list[dict[str, Any]] = []
    for d in config.deltas:
        entry: dict[str, Any] = {"delta": d}
        plan.append(entry)
        try:
            run = validate_run(
                spec,
                delta=d,
                ac_period=config.ac_period,
                sc_period=config.sc_period,
                resolution=config.resolution,
                map_file=config.map_file,
            )
        except ConfigError as exc:
            entry["refused"] = str(exc)
            continue
        entry["run"] = run
        key = cache_key(
            config.model, run.delta, run.resolution, params, run.ac_period, run.sc_period, map_bytes
        )
        path = (
            _cache_path(config.cache, config.model, run.delta, run.resolution, key)
            if config.cache
            else None
        )
        entry["path"] = path
        data = _read_cached(path, config.model, run.delta) if path is not None else None
        if data is not None:
            entry["cached"] = True
            solved = {"bytes": data, "seconds": 0.0}
        else:
            entry["cached"] = False
            solved = ex.submit(
                solve_task,
                config.model,
                run.delta,
                run.resolution,
                params,
                run.ac_period,
                run.sc_period,
                map_bytes,
                config.command,
            )
        entry["solved"] = solved
        entry["evaluated"] = ex.submit(
            evaluate_task, config.model, solved, run.ac_period, run.sc_period
        )
        if progress and hasattr(ex, "watch"):
            if not entry["cached"]:
                ex.watch(solved, f"delta {run.delta:g} synthesis", note)
            ex.watch(entry["evaluated"], f"delta {run.delta:g} checks", note)
        if scenario is not None:
            ids = list(range(config.episodes))
            entry["shards"] = [
                ex.submit(
                    campaign_shard_task, scenario, solved, config.seed, ids[i : i + config.shard]
                )
                for i in range(0, len(ids), config.shard)
            ]
    note(f"{len(config.deltas)} deltas submitted ({sum('run' in e for e in plan)} admissible)")

    rows = [_collect(e, config, scenario, spec.time_unit, note) for e in plan]
    rec, why = recommend(rows)
    return TuneResult(
        config.model,
        spec.time_unit,
        tuple(rows),
        rec,
        why,
        scenario,
        config.seed,
        time.perf_counter() - t_start,
    )


def _result(x: Any) -> Any:
    return x if isinstance(x, dict) else x.result()


def _collect(
    entry: dict[str, Any],
    config: TuneConfig,
    scenario: str | None,
    time_unit: str,
    note: Callable[[str], None],
) -> DeltaRow:
    """Wait for one Δ's tasks and make its row (errors of this Δ become its row, not the sweep's)."""
    from hjreach.studies.campaign import EpisodeResult, mission_time, summarize

    d = entry["delta"]
    if "refused" in entry:
        note(f"delta {d:g} refused: {entry['refused']}")
        return DeltaRow(d, "refused", (entry["refused"],))
    run, wall = entry["run"], {}
    try:
        solved = _result(entry["solved"])
    except Exception as exc:  # noqa: BLE001 - this delta's failure is reported in its row
        note(f"delta {d:g} synthesis failed: {type(exc).__name__}: {exc}")
        return DeltaRow(run.delta, "failed", (f"synthesis: {type(exc).__name__}: {exc}",))
    wall["synth_s"] = round(float(solved["seconds"]), 2)
    if "refused" in solved:
        note(f"delta {d:g} refused by the pipeline: {solved['refused']}")
        return DeltaRow(run.delta, "refused", (f"synthesis: {solved['refused']}",), wall=wall)
    artifact = None
    if entry["path"] is not None:
        artifact = str(entry["path"])
        if not entry["cached"]:
            tmp = entry["path"].with_name(entry["path"].name + ".part")
            tmp.write_bytes(solved["bytes"])
            tmp.replace(entry["path"])
    try:
        ev = _result(entry["evaluated"])
    except Exception as exc:  # noqa: BLE001
        note(f"delta {d:g} checks failed to run: {type(exc).__name__}: {exc}")
        return DeltaRow(
            run.delta,
            "failed",
            (f"checks: {type(exc).__name__}: {exc}",),
            entry["cached"],
            artifact=artifact,
            wall=wall,
        )
    wall["check_s"] = round(float(ev["seconds"]), 2)
    if ev["time_unit"] != time_unit or not math.isclose(ev["delta"], run.delta, rel_tol=1e-12):
        raise HjreachError(
            f"the {config.model} artifact states delta {ev['delta']:g} {ev['time_unit']}, the sweep "
            f"asked for {run.delta:g} {time_unit}: the deltas would be misread"
        )
    problems = tuple(ev["problems"])
    status = "ok" if not problems else "ill-formed"
    margin, kind = _p3_margin(ev)
    note(
        f"delta {d:g} {'synthesized' if not entry['cached'] else 'from the cache'} "
        f"({wall['synth_s']:.1f} s), checks {wall['check_s']:.1f} s: {status}"
    )
    base = {
        "delta": run.delta,
        "status": status,
        "reasons": problems,
        "cached": entry["cached"],
        "p3_margin": margin,
        "p3_margin_kind": kind,
        "phi_safe_share": ev["shares"].get("phi_safe"),
        "phi_safer_share": ev["shares"].get("phi_safer"),
        "artifact": artifact,
        "wall": wall,
    }
    if scenario is None:
        return DeltaRow(**base)
    t0 = time.perf_counter()
    try:
        shards = [_result(f) for f in entry["shards"]]
    except Exception as exc:  # noqa: BLE001
        note(f"delta {d:g} campaign failed: {type(exc).__name__}: {exc}")
        return DeltaRow(
            **{
                **base,
                # an ill-formed artifact (e.g. an empty PhiSafer: no start to draw) stays ill-formed;
                # a campaign that crashes on a well-formed one is a failure (a bug)
                "status": "failed" if status == "ok" else status,
                "reasons": problems + (f"campaign: {type(exc).__name__}: {exc}",),
            }
        )
    wall["campaign_wait_s"] = round(time.perf_counter() - t0, 2)
    header = shards[0]["header"]
    lines = [ln for s in shards for ln in s["lines"]]
    summary = summarize(
        lines, scenario=header["scenario"], seed=config.seed, kinds=shards[0]["kinds"]
    )
    rta = summary.rows["all"]["rta"]
    rta_runs = [EpisodeResult.from_dict("rta", ln["rta"]) for ln in lines]
    # seconds per artifact time unit (its plant step for a "step" artifact); a campaign step is a
    # plant step, whose length the scenario states (quadrotor 0.01 s) or else is that unit
    unit_s = float(ev["plant_step"]) if time_unit == "step" and ev.get("plant_step") else 1.0
    step_s = shards[0].get("step_seconds") or unit_s
    run_minutes = sum(r.steps for r in rta_runs) * step_s / 60.0
    m = mission_time(scenario, rta_runs)  # in plant steps; the row holds the artifact's unit
    mission = None if m.steps is None else m.steps * step_s / unit_s
    bad = tuple(
        sorted(
            int(ln["id"])
            for ln in lines
            if ln["rta"]["violations"] > 0 or ln["rta"]["outcome"] == "fall"
        )
    )
    campaign_file = None
    if entry["path"] is not None:
        cf = entry["path"].with_name(f"{entry['path'].stem}.campaign_seed{config.seed}.jsonl")
        cf.write_text(
            "".join(
                json.dumps({"campaign": header, **ln}, separators=(",", ":")) + "\n"
                for ln in sorted(lines, key=lambda ln: int(ln["id"]))
            )
        )
        campaign_file = str(cf)
    note(
        f"delta {d:g} campaign: {summary.episodes} episodes, AC share {_pct(rta.ac_share)}, "
        f"{rta.violation_episodes} leaving phi_safe, {rta.fall} falls"
    )
    return DeltaRow(
        **{
            **base,
            "ac_share": rta.ac_share,
            "mission": mission,
            "mission_how": m.how,
            "switches_per_min": (sum(r.switches for r in rta_runs) / run_minutes)
            if run_minutes
            else None,
            "episodes": summary.episodes,
            "violation_episodes": rta.violation_episodes,
            "violation_steps": rta.violation_steps,
            "falls": rta.fall,
            "goal": rta.goal,
            "progress_goal": f"{summary.progress_goal}/{summary.progress_episodes}",
            "violating_ids": bad,
            "campaign_file": campaign_file,
        }
    )


# ------------------------------------------------------------------------------------------- plot


def plot(result: TuneResult, out: str | Path) -> Path:
    """AC share and mission time against Δ: well-formed Δ as dots, the recommended one as a star,
    ill-formed ones as red crosses (their campaign, if any, is evidence only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result.rows if r.ac_share is not None]
    if not rows:
        raise ConfigError(
            "--plot", "no delta has campaign figures to plot (no campaign ran or all failed)"
        )
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    for panel, get, label in (
        (ax, lambda r: 100 * r.ac_share, "AC share of mission time (%)"),
        (
            bx,
            lambda r: r.mission,
            f"mission time ({'steps' if result.time_unit == 'step' else 's'})",
        ),
    ):
        ok = [r for r in rows if r.well_formed and get(r) is not None]
        panel.plot(
            [r.delta for r in ok], [get(r) for r in ok], "o-", color="#1f77b4", label="well-formed"
        )
        bad = [r for r in rows if not r.well_formed and get(r) is not None]
        if bad:
            panel.plot(
                [r.delta for r in bad],
                [get(r) for r in bad],
                "x",
                color="#d62728",
                ms=9,
                mew=2,
                label="ill-formed (not eligible)",
            )
        viol = [r for r in ok if r.violated]
        if viol:
            panel.plot(
                [r.delta for r in viol],
                [get(r) for r in viol],
                "s",
                mfc="none",
                color="#d62728",
                ms=11,
                label="violations (bug)",
            )
        rec = [r for r in ok if r.delta == result.recommended]
        if rec:
            panel.plot(
                [rec[0].delta],
                [get(rec[0])],
                "*",
                color="#ffbf00",
                mec="k",
                ms=16,
                label="recommended",
            )
        panel.set_ylabel(label)
        panel.grid(alpha=0.3)
    ax.legend(fontsize=8)
    bx.set_xlabel(f"delta ({result.time_unit})")
    ax.set_title(f"tune-delta {result.model} ({result.campaign} campaign, seed {result.seed})")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# -------------------------------------------------------------------------------------------- CLI


def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The verb's options (no dask, jax or matplotlib is imported here)."""
    ap.add_argument("model", help="which pipeline (quad10d, battery, mountaincar)")
    ap.add_argument(
        "--deltas",
        required=True,
        type=str,
        help="the DM periods to compare, comma- or space-separated, in the model's time unit "
        "(plant steps for mountaincar, seconds otherwise), e.g. 1,2,4",
    )
    ap.add_argument(
        "--resolution", default="coarse", help="grid preset for every delta (default: coarse)"
    )
    ap.add_argument(
        "--preset",
        default=None,
        metavar="NAME",
        help="a named parameter set of the model for every delta, as in `hjreach synth --preset` "
        "(quad10d: rotorpy, the model the RotorPy campaign flies); --set overrides it",
    )
    ap.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        default=[],
        help="override a model parameter for every delta (repeatable)",
    )
    ap.add_argument(
        "--ac-period", type=float, default=None, help="AC period (default: the model's)"
    )
    ap.add_argument(
        "--sc-period", type=float, default=None, help="SC period (default: the model's)"
    )
    ap.add_argument("--map", default=None, help="workspace map JSON (quad10d only)")
    ap.add_argument(
        "--episodes",
        type=int,
        default=DEFAULT_EPISODES,
        help=f"campaign episodes per delta, 0 to skip (default {DEFAULT_EPISODES})",
    )
    ap.add_argument(
        "--shard",
        type=int,
        default=DEFAULT_SHARD,
        help=f"campaign episodes per Dask task (default {DEFAULT_SHARD})",
    )
    ap.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    ap.add_argument(
        "--cache",
        default=None,
        help="directory of reusable artifacts (and each delta's campaign episodes, for replay); "
        "default: artifacts are not kept",
    )
    ap.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler (tcp://host:8786); default: a local process cluster",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=2,
        help="processes of the local Dask cluster (default 2; ignored with --scheduler)",
    )
    ap.add_argument("--serial", action="store_true", help="no Dask: run every task in this process")
    ap.add_argument(
        "--plot", default=None, metavar="PNG", help="plot AC share and mission time against delta"
    )
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the table as JSON")
    ap.add_argument(
        "--quiet", action="store_true", help="no progress output (default: progress on stderr)"
    )
    return ap


def _sets(model: str, items: Sequence[str], preset: str | None = None) -> dict[str, Any]:
    """The parameters every delta is solved with: the preset's values, then the ``--set`` items."""
    from synth._params import merge_params
    from synth.pipeline import get

    spec = get(model).SPEC
    given: dict[str, Any] = spec.preset_values(preset)
    for item in items:
        if "=" not in item:
            raise ConfigError("--set", f"expected name=value, got {item!r}")
        name, text = item.split("=", 1)
        given[name.strip()] = text.strip()
    merged = merge_params(model, spec.defaults, given)
    return {k: merged[k] for k in given}


def _dask_client(scheduler: str | None, workers: int) -> tuple[Any, Any]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "--scheduler", "Dask is not installed: pip install 'hjreach[tune]' (or pass --serial)"
        ) from None
    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except OSError as exc:
            raise ConfigError(
                "--scheduler", f"cannot reach the Dask scheduler at {scheduler!r}: {exc}"
            ) from None
    if workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    cluster = LocalCluster(
        processes=True, n_workers=workers, threads_per_worker=1, dashboard_address=":0"
    )
    return Client(cluster), cluster


def run(args: argparse.Namespace) -> int:
    """The verb: prints the table; exit 0 with a recommendation, 1 when no Δ qualifies or a
    well-formed Δ showed violations (a bug), 2 on a usage error (raised as ConfigError)."""
    from hjreach.progress import heartbeat, say
    from synth.pipeline import get

    get(args.model)  # an unknown model is refused before any cluster starts
    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ConfigError(
            "--plot", "the figure must end in .png, .pdf or .svg", source=Path(args.plot)
        )
    argv = sys.argv[1:]
    argv = argv[1:] if argv[:1] == ["tune-delta"] else argv
    command = "hjreach tune-delta " + " ".join(shlex.quote(a) for a in argv)
    config = TuneConfig(
        args.model,
        parse_deltas(args.deltas),
        resolution=args.resolution,
        params=_sets(args.model, args.set or [], getattr(args, "preset", None)),
        ac_period=args.ac_period,
        sc_period=args.sc_period,
        map_file=args.map,
        episodes=args.episodes,
        shard=args.shard,
        seed=args.seed,
        cache=Path(args.cache) if args.cache else None,
        command=command,
    )
    show = not args.quiet
    client = cluster = None
    try:
        if not args.serial:
            client, cluster = _dask_client(args.scheduler, args.workers)
            if show:
                say(
                    f"tune-delta {args.model}: Dask {'scheduler ' + args.scheduler if args.scheduler else 'local cluster'}"
                    f" with {len(client.scheduler_info().get('workers', {}))} worker(s)"
                )
        with heartbeat(f"tune-delta {args.model}", enabled=show):
            result = tune(
                config, DaskExecutor(client) if client is not None else None, progress=show
            )
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    print(result.table())
    print(f"wall time {result.wall_s:.1f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(result.to_dict(), indent=1, default=str) + "\n")
        print(f"table in {args.json}")
    if args.plot:
        try:
            print(f"plot in {plot(result, args.plot)}")
        except ConfigError as exc:
            print(f"no plot: {exc}", file=sys.stderr)
    return 0 if result.recommended is not None and not result.bugs else 1


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m hjreach.studies.tune MODEL --deltas ...` (the same as `hjreach tune-delta`)."""
    ap = add_arguments(
        argparse.ArgumentParser(prog="hjreach tune-delta", description=__doc__.split("\n\n")[0])
    )
    args = ap.parse_args(argv)
    try:
        return run(args)
    except HjreachError as exc:
        print(f"hjreach tune-delta: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
