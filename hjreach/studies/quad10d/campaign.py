"""The quadrotor's fault-injection campaign: `hjreach campaign quad10d` (hjreach.studies.campaign).

Each episode flies ``horizon`` seconds (default 10) of the surveillance mission on RotorPy twice, with
the RTA stack and with the AC alone (the study's "ac" stack), from the same start, with the same
waypoint order and the same injected fault. The episode is drawn from its own generator:

- **start**: a position on the map's free streets (uniform over the map's horizontal bounds, z in
  ``z_range``; at least ``street_margin`` from every true box, and with the straight line to the
  first waypoint clear of the boxes inflated by that margin, so that the unfaulted AC's first leg
  does not start behind a house), kept where φ_safe and PhiSafer hold at rest; then a velocity of
  random heading and speed up to ``start_speed_max``, kept where φ_safe and PhiSafer still hold
  (else a fresh heading and speed). The DM state is built by the artifact's axis names (p, v; 0 on
  any other axis, i.e. level and at rest);
- **waypoint order**: a random permutation of the study's waypoints;
- **fault**: the kind cycles with the episode id over `fault_kinds` (balanced rows): the AC faults of
  `hjreach.studies.quad10d.ac.FAULT_KINDS` from an onset drawn in ``onset`` (s), lasting to the end
  of the episode in a share ``permanent`` of them and for a duration drawn in ``fault_duration`` (s)
  in the rest (a transient glitch, after which the AC may be handed control back), and two environment
  rows with an unfaulted AC: "wind" (RotorPy constant or sinusoid wind of speed at most
  ``wind_within`` m/s, below the winds the model fit was sized on: constant 2 m/s and a 1.5 m/s
  sinusoid, `fit.WINDS`) and "wind_beyond" (speed drawn in ``wind_beyond``, 4-6 m/s: outside the
  assumptions, so its episodes carry ``assumptions=False`` and the summary keeps them out of "all"
  and of the verdict).

Per stack the record holds the generic figures (outcome "fall" on a collision with a true box or
the ground, "goal" when every waypoint was visited in order, else "timeout"; violations = exits from
φ_safe; plant steps and steps under the AC at the plant period; DM switches; contained = the AC
faults the module contained, a refused publish counting once) and, under "extra", the study's:
waypoints visited, closest approach, SC episodes and hand-backs (P2b), the largest tracking error
against the TEB, the largest tracking value at take-over against the hand-over level, the refused
publishes. No episode is expected to finish the mission (4 arms through the crossroads' centre take
longer than 10 s), so ``progress_expected`` is False and the verdict is the RTA's safety alone.

    scen = make_scenario(horizon=10.0)
    spec = hjreach.studies.campaign.episode_spec(scen, 0, 7);  scen.run_episode(spec, "rta")
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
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
from hjreach.studies.quad10d import ac as ac_mod
from hjreach.studies.quad10d import scenario as study_mod
from hjreach.studies.quad10d.ac import FAULT_KINDS, Fault
from hjreach.studies.quad10d.plant import Wind, clearance, segment_hits_boxes

NAME = "quad10d"
ENV_KINDS: tuple[str, ...] = ("wind", "wind_beyond")
KINDS: tuple[str, ...] = (*FAULT_KINDS, *ENV_KINDS)
OUTSIDE_KINDS = frozenset({"wind_beyond"})  # run outside the artifact's assumptions on purpose


@dataclass(frozen=True)
class Injection:
    """What one episode injects: its row's ``kind``, the AC fault and the wind (JSON-able)."""

    kind: str
    ac: Fault
    wind: Wind

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "ac": self.ac.to_dict(), "wind": self.wind.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Injection:
        return cls(str(d["kind"]), Fault.from_dict(d["ac"]), Wind.from_dict(d.get("wind")))


@dataclass(frozen=True)
class Settings:
    """How episodes are drawn and flown (s, m, m/s); see the module docstring."""

    horizon: float = 10.0
    kinds: tuple[str, ...] = KINDS
    onset: tuple[float, float] = (0.5, 4.0)
    z_range: tuple[float, float] = (1.5, 2.5)
    street_margin: float = 0.5
    start_speed_max: float = 0.5
    wind_within: float = 1.0
    wind_beyond: tuple[float, float] = (4.0, 6.0)
    lag: tuple[int, int] = (5, 40)  # 'delay': AC periods
    bias: tuple[float, float] = (0.25, 0.75)  # 'bias': fraction of the bound per axis
    fault_duration: tuple[float, float] = (1.0, 3.0)  # a transient AC fault lasts this long (s)
    permanent: float = 0.25  # the share of AC-fault episodes whose fault never ends
    #: an RTA run whose SC is in control at the horizon goes on up to this long to see that episode
    #: end (P2b); the mission figures stay those of the horizon (`scenario.EpisodeSpec.overtime`)
    overtime: float = 60.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", tuple(self.kinds))
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise ConfigError("kinds", f"unknown {bad} (choose from {list(KINDS)})")
        if not self.horizon > 0:
            raise ConfigError("horizon", f"must be > 0 s, got {self.horizon}")
        if not 0 <= self.onset[0] <= self.onset[1] < self.horizon:
            raise ConfigError("onset", f"need 0 <= lo <= hi < horizon, got {self.onset}")
        if not 0 <= self.wind_within < self.wind_beyond[0] <= self.wind_beyond[1]:
            raise ConfigError("wind", "need 0 <= wind_within < wind_beyond lo <= hi")
        if not 1 <= self.lag[0] <= self.lag[1]:
            raise ConfigError("lag", f"need 1 <= lo <= hi periods, got {self.lag}")
        if not 0 < self.fault_duration[0] <= self.fault_duration[1]:
            raise ConfigError("fault_duration", f"need 0 < lo <= hi s, got {self.fault_duration}")
        if not 0.0 <= self.permanent <= 1.0:
            raise ConfigError("permanent", f"must be a share in [0, 1], got {self.permanent}")
        if not self.overtime >= 0:
            raise ConfigError("overtime", f"must be >= 0 s, got {self.overtime}")


def content_digest(art: Any) -> str:
    """SHA-256 over what a run depends on (axes, Δ, periods, input set, params, scalars, table
    checksums, map), not over the file: a re-synthesis with the same content stays resumable.
    Time-to-failure tables are left out: no run reads them (TTF2D is decided by the reach tables'
    sets), so a change to how T is bounded does not orphan a campaign whose DM is unchanged."""
    return content_digest_plain(art, map=art.artifact.meta.get("map"))


def content_digest_plain(art: Any, **more: Any) -> str:
    """`content_digest` without the map (an artifact that has none, e.g. the battery's)."""
    doc = {
        "axes": list(art.axes),
        "delta": art.delta,
        "ac_period": art.ac_period,
        "sc_period": art.sc_period,
        "input_set": art.input_set.to_dict(),
        "input_topic": art.input_topic,
        "params": art.params,
        "scalars": art.scalars,
        "tables": {
            n: t.checksum for n, t in sorted(art.tables.items()) if t.kind != "time_to_failure"
        },
        **more,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def dm_state(axes: Sequence[str], p: Sequence[float], v: Sequence[float]) -> np.ndarray:
    """The artifact's state vector by axis name: p_x.. and v_x.. placed, 0 on every other axis."""
    src = dict(zip(("p_x", "p_y", "p_z", "v_x", "v_y", "v_z"), [*p, *v], strict=True))
    return np.array([float(src.get(a, 0.0)) for a in axes], float)


class QuadScenario:
    """The campaign scenario (`hjreach.studies.campaign.Scenario`) of the quadrotor study."""

    name = NAME

    def __init__(self, artifact: str | Path | None = None, settings: Settings | None = None):
        self.settings = settings or Settings()
        self.fault_kinds: tuple[str, ...] = self.settings.kinds
        self.study = study_mod.Study(artifact)
        self.art = self.study.art
        self.digest = content_digest(self.art)
        self.waypoints = tuple(tuple(float(c) for c in w) for w in self.study.ac_cfg.waypoints)
        self.step_seconds = float(self.study.plant_cfg.period)
        self._lo, self._hi = self.study.map.box_lo, self.study.map.box_hi

    def identity(self) -> dict[str, Any]:
        s = self.settings
        return {
            "artifact_digest": self.digest,
            "horizon": s.horizon,
            "kinds": list(s.kinds),
            "onset": list(s.onset),
            "z_range": list(s.z_range),
            "street_margin": s.street_margin,
            "start_speed_max": s.start_speed_max,
            "wind_within": s.wind_within,
            "wind_beyond": list(s.wind_beyond),
            "lag": list(s.lag),
            "bias": list(s.bias),
            "fault_duration": list(s.fault_duration),
            "permanent": s.permanent,
            "overtime": s.overtime,
            "waypoints": [list(w) for w in self.waypoints],
        }

    # ---- drawing an episode

    def _safe(self, p: np.ndarray, v: np.ndarray) -> bool:
        s = dm_state(self.art.axes, p, v)
        return bool(self.art.phi_safe(s)) and bool(self.art.phi_safer(s))

    def sample_start(
        self, rng: np.random.Generator, first: Sequence[float]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(p, v): a street position in φ_safe ∩ PhiSafer at rest, then a velocity that keeps both."""
        s, m = self.settings, self.settings.street_margin
        lo, hi = np.array(self.study.map.lo), np.array(self.study.map.hi)
        first = np.asarray(first, float)
        for _ in range(20_000):
            p = np.array(
                [rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1]), rng.uniform(*s.z_range)]
            )
            if clearance(p, self._lo, self._hi) < m:
                continue
            if self._lo.shape[0] and segment_hits_boxes(p, first, self._lo - m, self._hi + m).any():
                continue
            if not self._safe(p, np.zeros(3)):
                continue
            for _ in range(20):
                speed, heading = rng.uniform(0.0, s.start_speed_max), rng.uniform(0.0, 2 * math.pi)
                v = np.array([speed * math.cos(heading), speed * math.sin(heading), 0.0])
                if self._safe(p, v):
                    return p, v
        raise ConfigError(
            "start",
            "no street start in phi_safe and PhiSafer after 20000 draws",
            source=self.art.path,
        )

    def _wind(self, rng: np.random.Generator, speed: float) -> Wind:
        """Constant or sinusoid horizontal wind whose largest speed is `speed` (m/s)."""
        a = rng.uniform(0.0, 2 * math.pi)
        vec = (speed * math.cos(a), speed * math.sin(a), 0.0)
        if rng.random() < 0.5:
            return Wind("constant", vec)
        f = rng.uniform(0.1, 1.0)
        ph = rng.uniform(0.0, 2 * math.pi)
        return Wind("sinusoid", vec, (f, f, f), (ph, ph, ph))  # in phase: |w(t)| <= speed

    def sample_injection(self, kind: str, rng: np.random.Generator) -> Injection:
        """The fault of a `kind` row, its parameters drawn from rng."""
        s = self.settings
        if kind == "wind":
            return Injection(kind, Fault(), self._wind(rng, rng.uniform(0.2, 1.0) * s.wind_within))
        if kind == "wind_beyond":
            return Injection(kind, Fault(), self._wind(rng, rng.uniform(*s.wind_beyond)))
        start = round(float(rng.uniform(*s.onset)), 2)
        if kind == "none":
            return Injection(kind, Fault(), Wind())
        extra: dict[str, Any] = {}
        if kind == "bias":
            bound = np.asarray(self.study.box.hi[:2], float)
            sign = rng.choice([-1.0, 1.0], size=2)
            extra["bias"] = tuple(float(b) for b in sign * rng.uniform(*s.bias, size=2) * bound)
        elif kind == "delay":
            extra["lag"] = int(rng.integers(s.lag[0], s.lag[1] + 1))
        if rng.random() >= s.permanent:
            extra["duration"] = round(float(rng.uniform(*s.fault_duration)), 2)
        return Injection(kind, Fault(kind, start, **extra), Wind())

    def sample_episode(self, episode_id: int, seed: int, rng: np.random.Generator) -> EpisodeSpec:
        kind = self.fault_kinds[episode_id % len(self.fault_kinds)]
        order = [self.waypoints[i] for i in rng.permutation(len(self.waypoints))]
        p, v = self.sample_start(rng, order[0])
        inj = self.sample_injection(kind, rng)
        return EpisodeSpec(
            episode_id,
            seed,
            tuple(float(x) for x in (*p, *v)),
            inj,
            False,
            assumptions=kind not in OUTSIDE_KINDS,
            extra={"waypoints": [list(w) for w in order]},
        )

    # ---- running it

    def study_spec(self, spec: EpisodeSpec, stack: str) -> study_mod.EpisodeSpec:
        """The quad study's EpisodeSpec for one stack of a campaign episode (whole horizon flown)."""
        inj = spec.fault
        if not isinstance(inj, Injection):
            inj = Injection.from_dict(inj.to_dict())
        wps = tuple(tuple(float(c) for c in w) for w in spec.extra["waypoints"])
        return study_mod.EpisodeSpec(
            stack=stack,
            start=tuple(spec.start[:3]),
            velocity=tuple(spec.start[3:6]),
            horizon=self.settings.horizon,
            wind=inj.wind,
            fault=inj.ac,
            waypoints=wps,
            stop_when_visited=False,
            overtime=self.settings.overtime,
        )

    def run(self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None):
        """(campaign EpisodeResult, the study's EpisodeResult, trace) of one stack."""
        from hjreach.rta.trace import DROPPED_PUBLISH

        check_stack(stack)
        qs = self.study_spec(spec, stack)
        r, trace = self.study.run(qs, mcap=mcap)
        outcome = (
            "fall" if r.collisions else ("goal" if r.visited == len(qs.waypoints) else "timeout")
        )
        extra = {
            "visited": r.visited,
            "collision_time": r.collision_time,
            "closest_approach": r.closest_approach,
            "sc_episodes": r.sc_episodes,
            "handed_back": r.handed_back,
            "open_at_end": r.open_at_end,
            "open_in_phi_safer": r.open_in_phi_safer,
            "withheld": trace.withheld_handbacks.get(study_mod.MODULE, 0),
            "handed_back_late": r.handed_back_late,
            "overtime": r.overtime,
            "max_err_xy": r.max_err_xy,
            "teb_xy": r.teb_xy,
            "max_err_z": r.max_err_z,
            "teb_z": r.teb_z,
            "max_handover_value": r.max_handover_value,
            "handover_level": r.handover_level,
            "dropped": len(trace.of(DROPPED_PUBLISH)),
        }
        res = result_from_trace(
            stack,
            outcome,
            trace,
            sources=(study_mod.MODULE,),
            step_s=self.study.plant_cfg.period,
            duration_s=r.duration,
            ac_share=r.ac_share,
            switches=r.switches,
            extra=extra,
        )
        return res, r, trace

    def report(self, records: Sequence[Mapping[str, Any]]) -> str:
        """The study's lines under the campaign table (`report`)."""
        return report(records)

    def run_episode(
        self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None
    ) -> EpisodeResult:
        return self.run(spec, stack, mcap=mcap)[0]


def report(records: Sequence[Mapping[str, Any]]) -> str:
    """The study's own lines under the campaign table, over the episodes within the assumptions:
    P2b (SC episodes handed back, within the horizon or in the overtime, or in PhiSafer at the end
    with the hand-back withheld from a faulted AC, or still on the way), the RTA's AC share by fault
    duration, the largest tracking error against the TEB and take-over tracking value against c,
    the closest approach."""
    inside = [r for r in records if r.get("assumptions", True) and "rta" in r]
    if not inside:
        return "no episode within the assumptions yet"
    rx = [r["rta"]["extra"] for r in inside]
    n_sc = sum(x["sc_episodes"] for x in rx)
    back = sum(x["handed_back"] for x in rx)
    opened = sum(x["open_at_end"] for x in rx)
    safer = sum(x.get("open_in_phi_safer", 0) for x in rx)
    late = sum(x.get("handed_back_late", 0) for x in rx)
    over = max((x.get("overtime", 0.0) for x in rx if x.get("handed_back_late")), default=0.0)

    def share(rs):
        steps = sum(r["rta"]["steps"] for r in rs)
        return (
            f"{100 * sum(r['rta']['steps_in_ac'] for r in rs) / steps:.1f} % ({len(rs)} ep)"
            if steps
            else "-"
        )

    def permanent(r):
        f = r["fault"]["ac"]
        return f["kind"] != "none" and f.get("duration") is None

    perm = [r for r in inside if permanent(r)]
    rest = [r for r in inside if not permanent(r)]
    ex = max(rx, key=lambda x: x["max_err_xy"])
    ez = max(rx, key=lambda x: x["max_err_z"])
    hv = max(rx, key=lambda x: x["max_handover_value"])
    clear_ac = min(r["ac"]["extra"]["closest_approach"] for r in inside)
    p2b = (
        f"P2b (RTA): {n_sc} SC episodes, {back} handed back ({late} of them after the horizon, "
        f"the latest {over:.1f} s after it); not handed back {opened}: {safer} in PhiSafer with the "
        f"hand-back withheld (the AC still faulted), {opened - safer} still on the way"
    )
    ac = (
        f"AC share (RTA): all {share(inside)}; no fault, wind or a transient fault "
        f"{share(rest)}; a permanent fault {share(perm)}"
    )
    err = (
        f"largest tracking error (RTA): x/y {ex['max_err_xy']:.3f} m against TEB "
        f"{ex['teb_xy']:.3f} m, z {ez['max_err_z']:.3f} m against {ez['teb_z']:.3f} m"
    )
    take = (
        f"largest take-over tracking value: {hv['max_handover_value']:.4f} m^2 against the "
        f"hand-over level c = {hv['handover_level']:.4f} m^2"
    )
    clear = (
        f"closest approach to a true box: RTA "
        f"{min(x['closest_approach'] for x in rx):.2f} m, AC alone {clear_ac:.2f} m"
    )
    return f"{p2b}\n{ac}\n{err}\n{take}\n{clear}"


def mission_time(results: Sequence[EpisodeResult]) -> Mission:
    """A loop's time in plant steps, extrapolated from the waypoint rate: all steps flown over all
    waypoints visited, times the loop's length. A ten-second episode rarely closes the four-waypoint
    loop, so the mean time to the goal would count almost no episode."""
    visited = sum(int(r.extra.get("visited", 0)) for r in results)
    steps = sum(r.steps for r in results)
    n = len(ac_mod.DEFAULT_WAYPOINTS)
    how = (
        f"{n} x time flown per waypoint visited (all episodes; the {n}-waypoint loop extrapolated)"
    )
    return Mission(n * steps / visited if visited else None, how)


def make_scenario(
    artifact: str | Path | None = None,
    horizon: float = 10.0,
    kinds: Sequence[str] | None = None,
    onset: tuple[float, float] | None = None,
    **settings: Any,
) -> QuadScenario:
    """Factory for hjreach.studies.campaign (registry name "quad10d"); `settings` as in Settings."""
    h = float(horizon)
    if onset is None:  # (0.5, 4) s on the default 10 s horizon, within shorter ones
        onset = (min(0.5, 0.25 * h), min(4.0, 0.5 * h))
    cfg = Settings(horizon=h, onset=(float(onset[0]), float(onset[1])), **settings)
    if kinds is not None:
        cfg = replace(cfg, kinds=tuple(kinds))
    return QuadScenario(artifact, cfg)


__all__ = ["KINDS", "Injection", "QuadScenario", "Settings", "make_scenario"]
