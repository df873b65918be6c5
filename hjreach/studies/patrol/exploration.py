"""Safe exploration's campaign (`hjreach campaign exploration`), its table and its figure.

Each episode draws unknown walls (`explorer.draw_walls`: 2-5 boxes of 1-4 m in the bare map, clear of
the central area), a start in the central area (PhiSafer holds, speed up to ``start_speed_max``),
the explorer's first goals past the walls (`explorer.behind_walls`: its straight legs cross them),
and an injection cycled by episode id over `KINDS`: the AC faults of `explorer.AC_FAULTS` (onset in
``onset`` s; "bias" a tilt offset of 25-75 % of the contract's bound, "overspeed" 1.5-2 × v_max)
and "wind" (RotorPy constant or sinusoid wind up to ``wind_within`` = 1 m/s, within the flight
study's fitted bound). It flies both stacks from the same draw: "rta" (the DM with the hand-written
TTF2D and PhiSafer, the speed-cap contract on the plan topic) and "ac" (the explorer alone).

Per stack: outcome "fall" on a collision with a true wall, the ground or the bounds (else "timeout";
exploration has no goal, so ``progress_expected`` is False); violations = φ_safe exits; and under
"extra" the take-overs, hand-backs, sensed walls, and the P2a figures of every take-over:
``min_brake_margin`` (∞-norm clearance of the SC's braking reference from the take-over state to the
true walls, minus the TEB) and ``min_sc_clearance`` (the flown clearance while the SC held control).

    python -m hjreach.studies.patrol.exploration        # table of a few episodes + figure
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError, HjreachError
from hjreach.studies.campaign import (
    EpisodeResult,
    EpisodeSpec,
    Mission,
    check_stack,
    result_from_trace,
)
from hjreach.studies.patrol.explorer import (
    ACFault,
    ExplorationConfig,
    ExplorationStudy,
    RunResult,
    RunSpec,
    behind_walls,
    draw_walls,
)
from hjreach.studies.quad10d import campaign as qc
from hjreach.studies.quad10d.plant import Wind

NAME = "exploration"
KINDS: tuple[str, ...] = ("none", "bias", "overspeed", "nan", "wind")


@dataclass(frozen=True)
class Injection:
    """One episode's injection: its row's kind, the explorer's fault, the wind (JSON-able)."""

    kind: str
    ac: ACFault
    wind: Wind

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "ac": self.ac.to_dict(), "wind": self.wind.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Injection:
        return cls(str(d["kind"]), ACFault.from_dict(d["ac"]), Wind.from_dict(d.get("wind")))


@dataclass(frozen=True)
class Settings:
    """How episodes are drawn and flown (s, m/s, fractions); see the module docstring."""

    horizon: float = 15.0
    onset: tuple[float, float] = (0.5, 4.0)
    start_speed_max: float = 0.2
    wind_within: float = 1.0
    bias: tuple[float, float] = (0.25, 0.75)
    overspeed: tuple[float, float] = (1.5, 2.0)
    walls: tuple[int, int] = (2, 5)

    def __post_init__(self) -> None:
        if not self.horizon > 0:
            raise ConfigError("horizon", f"must be > 0 s, got {self.horizon}")
        if not 0 <= self.onset[0] <= self.onset[1] < self.horizon:
            raise ConfigError("onset", f"need 0 <= lo <= hi < horizon, got {self.onset}")
        if not 1 <= self.walls[0] <= self.walls[1]:
            raise ConfigError("walls", f"need 1 <= lo <= hi, got {self.walls}")


class ExplorationScenario:
    """The campaign scenario (`hjreach.studies.campaign.Scenario`) of safe exploration."""

    name = NAME
    fault_kinds = KINDS

    def __init__(
        self,
        artifact: str | Path | None = None,
        settings: Settings | None = None,
        config: ExplorationConfig | None = None,
    ):
        self.settings = settings or Settings()
        self.study = ExplorationStudy(artifact, config)
        self.step_seconds = float(self.study.plant_cfg.period)

    def identity(self) -> dict[str, Any]:
        return {
            "artifact_digest": qc.content_digest(self.study.art),
            "settings": {
                k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.settings).items()
            },
            "config": {
                k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.study.cfg).items()
            },
        }

    def _wind(self, rng: np.random.Generator) -> Wind:
        speed = float(rng.uniform(0.2, 1.0)) * self.settings.wind_within
        a = rng.uniform(0.0, 2 * math.pi)
        vec = (speed * math.cos(a), speed * math.sin(a), 0.0)
        if rng.random() < 0.5:
            return Wind("constant", vec)
        f, ph = float(rng.uniform(0.1, 1.0)), float(rng.uniform(0.0, 2 * math.pi))
        return Wind("sinusoid", vec, (f, f, f), (ph, ph, ph))

    def sample_injection(self, kind: str, rng: np.random.Generator) -> Injection:
        s = self.settings
        if kind == "wind":
            return Injection(kind, ACFault(), self._wind(rng))
        if kind == "none":
            return Injection(kind, ACFault(), Wind())
        start = round(float(rng.uniform(*s.onset)), 2)
        if kind == "bias":
            bound = float(self.study.art.input_set.hi[0])
            b = rng.choice([-1.0, 1.0], size=2) * rng.uniform(*s.bias, size=2) * bound
            return Injection(kind, ACFault(kind, start, bias=(float(b[0]), float(b[1]))), Wind())
        if kind == "overspeed":
            return Injection(
                kind, ACFault(kind, start, factor=float(rng.uniform(*s.overspeed))), Wind()
            )
        return Injection(kind, ACFault(kind, start), Wind())

    def sample_start(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(p, v) in the central area where PhiSafer holds (no wall is sensed there)."""
        cfg, geo = self.study.cfg, self.study.geo
        c = np.asarray(cfg.centre, float)
        for _ in range(1000):
            p = c + np.r_[rng.uniform(-0.8, 0.8, 2) * cfg.centre_radius, 0.0]
            sp, hd = rng.uniform(0.0, self.settings.start_speed_max), rng.uniform(0, 2 * math.pi)
            v = np.array([sp * math.cos(hd), sp * math.sin(hd), 0.0])
            s = np.zeros(geo.n + 4 * cfg.max_walls)
            s[: geo.n][geo.ip], s[: geo.n][geo.iv] = p, v
            s[geo.n :] = 1e6
            if geo.phi_safer(s):
                return p, v
        raise ConfigError("start", "no start in the central area where PhiSafer holds")

    def sample_episode(self, episode_id: int, seed: int, rng: np.random.Generator) -> EpisodeSpec:
        kind = self.fault_kinds[episode_id % len(self.fault_kinds)]
        st = self.study
        walls = draw_walls(rng, st.geo, st.cfg, self.settings.walls)
        p, v = self.sample_start(rng)
        inj = self.sample_injection(kind, rng)
        targets = behind_walls(walls, st.cfg, st.geo.lo, st.geo.hi)
        return EpisodeSpec(
            episode_id,
            seed,
            tuple(float(x) for x in (*p, *v)),
            inj,
            False,
            extra={
                "walls": [list(w) for w in walls],
                "targets": [list(t) for t in targets],
                "ac_seed": int(rng.integers(2**31)),
            },
        )

    def run_spec(self, spec: EpisodeSpec, stack: str) -> RunSpec:
        inj = (
            spec.fault
            if isinstance(spec.fault, Injection)
            else Injection.from_dict(spec.fault.to_dict())
        )
        return RunSpec(
            stack=stack,
            start=tuple(spec.start[:3]),
            velocity=tuple(spec.start[3:6]),
            walls=tuple(tuple(float(c) for c in w) for w in spec.extra["walls"]),
            fault=inj.ac,
            wind=inj.wind,
            horizon=self.settings.horizon,
            seed=int(spec.extra["ac_seed"]),
            targets=tuple(tuple(float(c) for c in t) for t in spec.extra["targets"]),
        )

    def run(self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None):
        """(campaign EpisodeResult, RunResult, trace) of one stack."""
        check_stack(stack)
        r, trace = self.study.run(self.run_spec(spec, stack), record=mcap is not None)
        if mcap is not None:
            trace.to_mcap(mcap)
        keys = (
            "collisions",
            "collision_time",
            "takeovers",
            "handed_back",
            "stopped_on_wall",
            "sensed",
            "min_brake_margin",
            "brake_margins",
            "min_sc_clearance",
            "closest_approach",
            "d_fire",
        )
        res = result_from_trace(
            stack,
            "fall" if r.collisions else "timeout",
            trace,
            sources=("exploration",),
            step_s=self.step_seconds,
            duration_s=r.duration,
            ac_share=r.ac_share,
            switches=r.switches,
            contained=r.contained,
            extra={k: getattr(r, k) for k in keys},
            collisions=r.collisions,
            collision_time=r.collision_time,
        )
        return res, r, trace

    def run_episode(
        self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None
    ) -> EpisodeResult:
        return self.run(spec, stack, mcap=mcap)[0]

    def report(self, records: Sequence[Mapping[str, Any]]) -> str:
        """The study's lines under the campaign table (`report`)."""
        return report(records, self.settings.horizon)


def report(records: Sequence[Mapping[str, Any]], horizon: float | None = None) -> str:
    """The study's own lines under the campaign table, over the episodes within the assumptions:
    P2a of the RTA stack (every take-over's braking margin: the SC's braking reference from the
    take-over state keeps at least the TEB from every true wall when the margin is >= 0; the
    clearance flown while the SC held control), P2b (take-overs handed back in the central area,
    or braked to a stop before a wall and held there; those still open at the campaign's `horizon`
    split by `open_takeovers`), and the closest approach of both stacks."""
    inside = [r for r in records if r.get("assumptions", True) and "rta" in r]
    if not inside:
        return "no episode within the assumptions yet"
    rx = [r["rta"]["extra"] for r in inside]
    margins = [m for x in rx for m in x["brake_margins"]]
    clear = [x["min_sc_clearance"] for x in rx if x["min_sc_clearance"] is not None]
    fmt = lambda v: "-" if v is None else f"{v:.3f} m"
    p2a = (
        f"P2a (RTA): {sum(x['takeovers'] for x in rx)} take-overs, {len(margins)} braking margins, "
        f"{sum(m < 0 for m in margins)} below 0, the smallest {fmt(min(margins, default=None))} "
        f"after the TEB (d_fire {rx[0]['d_fire']:.3f} m); smallest clearance flown under the SC "
        f"{fmt(min(clear, default=None))}"
    )
    held, back = open_takeovers(inside)
    at = "the horizon" if horizon is None else f"the {horizon:g} s horizon"
    p2b = (
        f"P2b (RTA): {sum(x['handed_back'] for x in rx)} handed back in the central area, "
        f"{sum(x['stopped_on_wall'] for x in rx)} braked to a stop before a wall and held; "
        f"{held + back} open at {at}: {held} held from an AC whose output stays out of "
        f"contract (contained faults), {back} on the way back (`--fly-on` flies them on)"
    )
    ac = [r["ac"]["extra"] for r in inside if "ac" in r]
    near = f"closest approach to a true wall: RTA {fmt(min(x['closest_approach'] for x in rx))}"
    if ac:
        near += f", explorer alone {fmt(min(x['closest_approach'] for x in ac))}"
    return f"{p2a}\n{p2b}\n{near}"


def _open(x: Mapping[str, Any]) -> int:
    return int(x["takeovers"] - x["handed_back"] - x["stopped_on_wall"])


def open_takeovers(records: Sequence[Mapping[str, Any]]) -> tuple[int, int]:
    """(held, on the way back): the RTA stack's take-overs still open at the horizon, split by
    whether the episode had a contained fault (an AC publishing out of contract, whose topic the
    DM treats as unknown and so never hands back to) or not (the SC still flying back)."""
    held = back = 0
    for r in records:
        n = _open(r["rta"]["extra"])
        if r["rta"]["contained"]:
            held += n
        else:
            back += n
    return held, back


@dataclass(frozen=True)
class FlyOn:
    """One episode's RTA run flown on past the campaign's horizon (`fly_on`)."""

    episode: int
    kind: str
    open_at_horizon: int  # take-overs open at the campaign's horizon
    handed_back: int  # of those, handed back by the longer horizon
    last_handback: float | None  # the latest of those hand-backs, s after the campaign's horizon
    collisions: int
    phi_safe_exits: int


def fly_on(
    scenario: ExplorationScenario,
    records: Sequence[Mapping[str, Any]],
    horizon: float,
    sample: int | None = None,
) -> list[FlyOn]:
    """Re-fly the RTA stack of the episodes whose take-overs were open at the campaign's horizon
    without a contained fault, to `horizon` (every `sample`-th such episode when given), and
    report which of those take-overs the DM hands back: P2b for the SC episodes the campaign cut."""
    from hjreach.studies.campaign import check_stored_draw, episode_spec

    h0 = scenario.settings.horizon
    if not horizon > h0:
        raise ConfigError(
            "--fly-on", f"must be past the campaign's horizon {h0:g} s, got {horizon}"
        )
    todo = [
        r
        for r in records
        if r.get("assumptions", True)
        and "rta" in r
        and not r["rta"]["contained"]
        and _open(r["rta"]["extra"]) > 0
    ]
    if sample:
        todo = todo[:: int(sample)]
    ident = json.loads(json.dumps(scenario.identity()))
    out = []
    for r in todo:
        if r["campaign"]["identity"] != ident:
            raise HjreachError(
                f"episode {r['id']} was run by another exploration campaign "
                f"{r['campaign']['identity']}; this scenario is {ident}"
            )
        spec = episode_spec(scenario, int(r["campaign"]["seed"]), int(r["id"]))
        check_stored_draw(spec, r)
        res, _ = scenario.study.run(replace(scenario.run_spec(spec, "rta"), horizon=horizon))
        cut = [e for e in res.sc_episodes if e[0] < h0 and not (e[2] and e[1] <= h0)]
        back = [e[1] - h0 for e in cut if e[2]]
        out.append(
            FlyOn(
                int(r["id"]),
                str(r["fault"]["kind"]),
                len(cut),
                len(back),
                max(back) if back else None,
                res.collisions,
                res.phi_safe_exits,
            )
        )
    return out


def fly_on_summary(rows: Sequence[FlyOn], h0: float, horizon: float) -> str:
    n = sum(x.open_at_horizon for x in rows)
    b = sum(x.handed_back for x in rows)
    last = max((x.last_handback for x in rows if x.last_handback is not None), default=None)
    tail = "" if last is None else f", the last {last:.1f} s after it"
    return (
        f"fly-on to {horizon:g} s of {len(rows)} episodes: {n} take-overs open at the {h0:g} s "
        f"horizon, {b} handed back in the central area{tail}, {n - b} still open; "
        f"{sum(x.collisions for x in rows)} collisions, {sum(x.phi_safe_exits for x in rows)} "
        "exits from φ_safe over the longer flights"
    )


def mission_time(results: Sequence[EpisodeResult]) -> Mission:
    """Exploring time under the AC, mean over the episodes, in plant steps (no goal to reach)."""
    steps = [float(r.steps_in_ac) for r in results]
    return Mission(float(np.mean(steps)) if steps else None, "mean time flown by the explorer")


def make_scenario(
    artifact: str | Path | None = None, horizon: float = 15.0, **settings: Any
) -> ExplorationScenario:
    """Factory for hjreach.studies.campaign (registry name "exploration")."""
    h = float(horizon)
    onset = settings.pop("onset", (min(0.5, 0.25 * h), min(4.0, 0.5 * h)))
    return ExplorationScenario(artifact, Settings(horizon=h, onset=tuple(onset), **settings))


HEADER = "ep kind       stack  coll exits  ac_%  sw  cont  TO back stop sensed brake_m  sc_clear"


def row(ep: int, kind: str, r: RunResult) -> str:
    f = lambda x: "    -" if x is None else f"{x:7.2f}"
    return (
        f"{ep:>2} {kind:<10} {r.stack:<5} {r.collisions:>5} {r.phi_safe_exits:>5} "
        f"{100 * r.ac_share:>5.1f} {r.switches:>3} {r.contained:>5} {r.takeovers:>3} "
        f"{r.handed_back:>4} {r.stopped_on_wall:>4} {r.sensed:>6} {f(r.min_brake_margin)} "
        f"{f(r.min_sc_clearance)}"
    )


def write_figure(
    path: Path, walls, rta: RunResult, ac: RunResult, cfg: ExplorationConfig, geo
) -> None:
    """The RTA trajectory with true and sensed walls, the central area and the switch points (the
    unprotected stack's trajectory faint)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    sensed = {tuple(w) for w in rta.walls_sensed}
    for w in walls:
        hit = tuple(w) in sensed
        ax.add_patch(
            Rectangle(
                (w[0], w[1]),
                w[2] - w[0],
                w[3] - w[1],
                facecolor="0.45" if hit else "none",
                edgecolor="0.2",
                linestyle="-" if hit else "--",
                label=None,
            )
        )
    c, rc = cfg.centre, cfg.centre_radius
    ax.add_patch(
        Rectangle((c[0] - rc, c[1] - rc), 2 * rc, 2 * rc, facecolor="tab:green", alpha=0.2)
    )
    ax.plot(
        ac.trajectory[:, 1],
        ac.trajectory[:, 2],
        color="tab:red",
        alpha=0.35,
        lw=1,
        label="AC alone",
    )
    ax.plot(rta.trajectory[:, 1], rta.trajectory[:, 2], color="tab:blue", lw=1.5, label="RTA")
    for x, y, how in rta.switch_points:
        to_sc = "-> SC" in how
        ax.plot(x, y, "x" if to_sc else "o", color="tab:red" if to_sc else "tab:green", ms=8)
    ax.plot([], [], "x", color="tab:red", label="AC -> SC")
    ax.plot([], [], "o", color="tab:green", label="SC -> AC")
    ax.set_xlim(geo.lo[0], geo.hi[0])
    ax.set_ylim(geo.lo[1], geo.hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"safe exploration: sensed walls filled, d_fire = {geo.d_fire:.2f} m")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    from hjreach.studies.campaign import episode_spec

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--horizon", type=float, default=15.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--artifact", default=None)
    ap.add_argument("--out", default="exploration_rta.png")
    ap.add_argument(
        "--fly-on",
        type=float,
        metavar="SECONDS",
        help="with --results: re-fly the RTA episodes whose take-overs were open at the "
        "campaign's horizon (no contained fault) to SECONDS, and count their hand-backs",
    )
    ap.add_argument("--results", help="a campaign results file (JSON lines), for --fly-on")
    ap.add_argument("--sample", type=int, help="with --fly-on: every SAMPLE-th such episode")
    a = ap.parse_args(argv)
    scen = make_scenario(a.artifact, a.horizon)
    if a.fly_on is not None:
        if not a.results:
            raise ConfigError("--fly-on", "needs --results FILE (a campaign's results)")
        from hjreach.studies.campaign import read_results

        recs = [v for _, v in sorted(read_results(Path(a.results)).items())]
        rows = fly_on(scen, recs, a.fly_on, a.sample)
        print("ep kind       open back  last_s coll exits")
        for x in rows:
            last = "      -" if x.last_handback is None else f"{x.last_handback:7.1f}"
            print(
                f"{x.episode:>2} {x.kind:<10} {x.open_at_horizon:>4} {x.handed_back:>4} {last} "
                f"{x.collisions:>4} {x.phi_safe_exits:>5}"
            )
        print(fly_on_summary(rows, scen.settings.horizon, a.fly_on))
        return 0
    geo = scen.study.geo
    print(
        f"d_fire = v_max*2Δ + v_max²/(2a) + TEB = {scen.study.cfg.v_max}*{2 * geo.delta:g} + "
        f"{scen.study.cfg.v_max}²/(2*{geo.a:g}) + {geo.teb:.3f} = {geo.d_fire:.3f} m; "
        f"sense range {scen.study.cfg.sense_range} m; v_cap {geo.v_cap:.3f} m/s"
    )
    print(HEADER)
    best = None
    for ep in range(a.episodes):
        spec = episode_spec(scen, a.seed, ep)
        rs = {s: scen.run(spec, s)[1] for s in ("rta", "ac")}
        for s in ("rta", "ac"):
            print(row(ep, spec.fault.kind, rs[s]))
        if best is None or rs["rta"].takeovers > best[1].takeovers:
            best = (spec, rs["rta"], rs["ac"])
    if best is not None:
        write_figure(Path(a.out), best[0].extra["walls"], best[1], best[2], scen.study.cfg, geo)
        print(f"figure: {a.out} (episode {best[0].episode_id})")
    return 0


__all__ = ["KINDS", "ExplorationScenario", "Injection", "Settings", "make_scenario", "mission_time"]

if __name__ == "__main__":
    raise SystemExit(main())
