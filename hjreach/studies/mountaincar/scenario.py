"""Mountain car with a cliff, end to end: SOTER appendix B.1 (Figures 9 and 10) on gymnasium.

Plant: gymnasium's MountainCarContinuous-v0 itself (not a re-implementation), stepped as a plant
node with period 1 (one plant step is the time unit, so Δ counts plant steps), started at a chosen
state through ``env.unwrapped.state``. The cliff is the project's: a state with x < cliff (the
artifact's ``params["cliff"]``; the model's default is -0.95) has fallen. The run ends at the goal (gymnasium's
``terminated``: x ≥ 0.45, v ≥ 0), at a fall, or after ``max_steps`` steps (gymnasium's 999).

Stacks, all through the same topics and the same output contract (``action`` ∈ the artifact's
input box; a refused publish keeps the old value):

- ``"rta"``: an RTA module (Figure 7) whose AC is the learned policy (possibly wrapped by a fault),
  whose SC is the artifact's optimal-control table, with Δ, TTF2D, PhiSafer and φ_safe from the
  artifact (``hjreach.rta.load_artifact``), run by the discrete-event executor;
- ``"ac"``: the (faulty) AC alone as a plain node (an exception publishes nothing);
- ``"sc"``: the SC alone as a plain node.

Timing per instant k (the executor's same-instant order): the env steps with the command
published at k-1, publishes x_k; the DM (every Δ) decides on x_k; AC and SC compute from x_k and
the enabled one publishes. φ_safe is checked on every plant state x_0 … x_K (gymnasium's own
float32 state), so ``violations`` counts plant steps, not DM samples.

Entry points: :func:`rollout` (one run), :func:`compare` (the comparison table over fixed starts),
:func:`figure10`, :func:`run_demo` (both, for ``hjreach demo mountaincar``), :func:`make_scenario`
(the campaign scenario for ``hjreach campaign mountaincar``) and :func:`main` (the CLI verb).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.resources import data_file
from hjreach.sets import Box
from hjreach.studies.campaign import EpisodeResult, EpisodeSpec, check_stack
from hjreach.studies.faults import (
    FAULT_KINDS,
    FaultContext,
    FaultSpec,
    allows_progress,
    inject,
    sample_fault,
)
from hjreach.studies.mountaincar.policy import DEFAULT_WEIGHTS, MountainCarPolicy

MODULE = "mountaincar"
STATE = "state"
MAX_STEPS = 999  # gymnasium's TimeLimit for MountainCarContinuous-v0
NS = 1_000_000_000
GOAL_X, GOAL_V = 0.45, 0.0
STACKS = ("ac", "sc", "rta")

#: A bias of at most 0.4 (of the half-range 1) still lets the RTA reach the goal. Measured with the
#: cliff at -0.95, Δ = 1 (RTA, 150 starts drawn in φ_safe, onsets 0..50): bias -0.40 -> goal from
#: 150/150 on both the 301×300 and the 601×600 grid; -0.45 -> 149/150 and 98/150; -0.50 -> 81/150
#: and 85/150 (time-outs: the AC cannot push right hard enough and the module alternates).
PROGRESS_BIAS = 0.4


# ---- artifact ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Setup:
    """What a mountain-car run needs from the artifact: lookups, Δ, cliff, input box, tables."""

    path: Path
    art: Any  # hjreach.rta.lookup.LoadedArtifact
    delta: float  # plant steps
    cliff: float
    power: float
    input_box: Box
    action: str  # the actuator topic's name
    domain_lo: tuple[float, float]
    domain_hi: tuple[float, float]
    ttf2d_table: str  # name of the V_2Δ table (for the adversary)
    ttf2d_spacing: tuple[float, float]
    digest: str  # content_digest(art)


def load_setup(artifact: str | Path | None = None) -> Setup:
    """Load the mountain-car artifact (default artifacts/mountaincar_default.h5) for runs."""
    from hjreach.rta import load_artifact

    path = Path(artifact) if artifact is not None else data_file("mountaincar_default.h5")
    if not path.is_file():
        raise ConfigError(
            "artifact",
            "file not found (make it with `hjreach synth mountaincar --delta D --out ...`)",
            source=path,
        )
    art = load_artifact(path)
    if art.model != "mountaincar":
        raise ConfigError("artifact", f"is for model {art.model!r}, not 'mountaincar'", source=path)
    if tuple(art.axes) != ("x", "v"):
        raise ConfigError("artifact", f"state axes must be ('x', 'v'), got {art.axes}", source=path)
    ttf = [name for name, t in art.tables.items() if "ttf2d" in t.sets]
    safe = [t for t in art.tables.values() if "phi_safe" in t.sets]
    if not ttf or not safe:
        raise ConfigError(
            "artifact", "needs tables encoding the sets 'ttf2d' and 'phi_safe'", source=path
        )
    if not isinstance(art.input_set, Box) or art.input_set.ndim != 1:
        raise ConfigError(
            "artifact.input_set", f"expected a 1-D box, got {art.input_set!r}", source=path
        )
    if "cliff" not in art.params:
        raise ConfigError(
            "artifact.params",
            "missing 'cliff' (the edge must come from the file that the sets were made for)",
            source=path,
        )
    g, tg = safe[0].grid, art.tables[ttf[0]].grid
    return Setup(
        path,
        art,
        float(art.delta),
        float(art.params["cliff"]),
        float(art.params.get("power", 0.0015)),
        art.input_set,
        str(art.input_topic or "action"),
        (float(g.lo[0]), float(g.lo[1])),
        (float(g.hi[0]), float(g.hi[1])),
        ttf[0],
        tuple(float(d) for d in tg.spacing),
        content_digest(art),
    )


def content_digest(art: Any) -> str:
    """SHA-256 over what a run depends on (Δ, periods, input set, params, each table's checksum),
    not over the file: a re-synthesis with the same content keeps a campaign resumable."""
    doc = {
        "delta": art.delta,
        "ac_period": art.ac_period,
        "sc_period": art.sc_period,
        "input_set": art.input_set.to_dict(),
        "params": art.params,
        "tables": {n: t.checksum for n, t in sorted(art.tables.items())},
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


# ---- one run ----------------------------------------------------------------------------------


class _StartedEnv:
    """gymnasium's MountainCarContinuous-v0, reset to a given state, recording every plant state."""

    def __init__(self, start: Sequence[float], max_steps: int):
        try:
            import gymnasium as gym
        except ImportError as exc:  # pragma: no cover - gymnasium is a core dependency
            raise ConfigError("gymnasium", "not installed: pip install 'gymnasium>=1.0'") from exc
        self.env = gym.make("MountainCarContinuous-v0", max_episode_steps=max_steps)
        self.action_space = self.env.action_space
        self.start = np.array(start, dtype=np.float32)
        self.states: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: Any = None):
        _, info = self.env.reset(seed=seed)
        self.env.unwrapped.state = self.start.copy()
        obs = np.array(self.env.unwrapped.state, dtype=np.float32)
        self.states = [obs.astype(float)]
        return obs, info

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.states.append(np.asarray(obs, dtype=float))
        return obs, reward, terminated, truncated, info


@dataclass
class Rollout:
    """One run: plant states x_0..x_K, whether the AC's command drove step k (k < K), switch steps."""

    stack: str
    start: tuple[float, float]
    states: np.ndarray  # (K+1, 2)
    in_ac: np.ndarray  # (K,) bool: the command applied at step k+1 came from the AC
    switch_steps: list[tuple[int, str, str]]  # (step, to-mode, reason)
    outcome: str
    violations: int
    first_violation: int | None
    contained: int
    trace: Any = field(default=None, repr=False)

    @property
    def steps(self) -> int:
        return len(self.states) - 1

    def result(self) -> EpisodeResult:
        return EpisodeResult(
            self.stack,
            self.outcome,
            self.steps,
            self.violations,
            self.first_violation,
            int(self.in_ac.sum()),
            len(self.switch_steps),
            self.contained,
        )


def _ac_node(policy: Any, action: str, topics: dict, *, plain: bool):
    from hjreach.rta import node

    def step(k: int, inputs: Any):
        if plain:  # the AC alone: a crash publishes nothing (the actuator holds the last command)
            try:
                return k + 1, {action: policy(inputs[STATE])}
            except Exception:  # noqa: BLE001 - any crash of an unprotected AC, injected or not
                return k + 1, {}
        return k + 1, {action: policy(inputs[STATE])}

    return node(
        period=1.0,
        subscribes=[topics[STATE]],
        publishes=[topics[action]],
        init=0,
        name="AC",
        role="controller",
    )(step)


def _sc_node(setup: Setup, topics: dict):
    from hjreach.rta import node

    art, action = setup.art, setup.action

    def step(k: int, inputs: Any):
        return k + 1, {action: np.asarray(art.control(inputs[STATE]), dtype=float).reshape(-1)}

    return node(
        period=1.0,
        subscribes=[topics[STATE]],
        publishes=[topics[action]],
        init=0,
        name="SC",
        role="controller",
    )(step)


def fault_context(setup: Setup) -> FaultContext:
    """Faults for the mountain car: bang-bang toward the cliff (u = lo), the adversary on V_2Δ
    (the DM's TTF2D table: it heads for {V_2Δ ≤ 0}).

    G = ∂(x', v')/∂u = (power, power): gymnasium's semi-implicit step adds power·u to v and then
    v to x.
    """
    art, table = setup.art, setup.ttf2d_table
    G = np.array([[setup.power], [setup.power]])
    return FaultContext(
        setup.input_box,
        toward=(-1.0,),
        value=lambda s: float(np.asarray(art.value(table, s)).reshape(-1)[0]),
        control_matrix=lambda s: G,
        spacing=setup.ttf2d_spacing,
        level=float(art.tables[table].sets["ttf2d"].level),
        progress_bias=PROGRESS_BIAS,
    )


def rollout(
    setup: Setup,
    policy: Any,
    start: Sequence[float],
    stack: str,
    *,
    fault: FaultSpec | None = None,
    max_steps: int = MAX_STEPS,
    record: bool = False,
) -> Rollout:
    """Run one episode of `stack` ("ac" | "sc" | "rta") from `start` with the executor.

    The AC is `policy` wrapped by `fault` (a fresh injector per run). With `record`, the trace
    keeps every topic sample (needed for MCAP export).
    """
    from hjreach.rta import RTASystem, Topic, gym_node, rta
    from hjreach.rta.executor import Executor
    from hjreach.rta.trace import CONTAINED_FAULT

    if stack not in STACKS:
        raise ConfigError("stack", f"must be one of {STACKS}, got {stack!r}")
    start = (float(np.float32(start[0])), float(np.float32(start[1])))
    env = _StartedEnv(start, max_steps)
    topics = {
        STATE: Topic(STATE, default=list(start)),
        setup.action: Topic(setup.action, default=[0.0], assumes=setup.input_box),
    }
    plant = gym_node(env, action_topic=setup.action, obs_topic=STATE, name="env", period=1.0)
    ac = inject(fault or FaultSpec("none"), policy, fault_context(setup))
    modules, nodes = [], [plant]
    if stack == "rta":
        art = setup.art
        modules.append(
            rta(
                MODULE,
                _ac_node(ac, setup.action, topics, plain=False),
                _sc_node(setup, topics),
                artifact=art,
                phi_safe=art.phi_safe,
            )
        )
    elif stack == "ac":
        nodes.append(_ac_node(ac, setup.action, topics, plain=True))
    else:
        nodes.append(_sc_node(setup, topics))
    system = RTASystem(modules, nodes=nodes, topics=list(topics.values()))
    cliff = setup.cliff

    def stop(t: Any) -> bool:
        x, v = float(t[STATE][0]), float(t[STATE][1])
        return x < cliff or (x >= GOAL_X and v >= GOAL_V)

    trace = Executor(system, record_topics=record).run(max_steps + 0.5, stop_when=stop)
    states = np.array(env.states, dtype=float)
    K = len(states) - 1
    x, v = states[-1]
    outcome = "fall" if x < cliff else ("goal" if (x >= GOAL_X and v >= GOAL_V) else "timeout")
    safe = np.asarray(setup.art.phi_safe(states), dtype=bool).reshape(-1)
    bad = np.flatnonzero(~safe)
    switches = [
        (int(e.time_ns // NS), e.data["to"], e.data["reason"]) for e in trace.switches(MODULE)
    ]
    if stack == "ac":
        in_ac = np.ones(K, dtype=bool)
    elif stack == "sc":
        in_ac = np.zeros(K, dtype=bool)
    else:
        in_ac = np.zeros(K, dtype=bool)
        cur, t = False, 0
        for k, to, _ in switches:
            in_ac[t:k] = cur
            cur, t = to == "AC", k
        in_ac[t:] = cur
    return Rollout(
        stack,
        start,
        states,
        in_ac,
        switches,
        outcome,
        int(bad.size),
        int(bad[0]) if bad.size else None,
        len(trace.of(CONTAINED_FAULT)),
        trace,
    )


# ---- comparison ---------------------------------------------------------------------------------


def comparison_starts(setup: Setup) -> list[tuple[float, float]]:
    """The fixed starts of the comparison: gymnasium's reset range (x ∈ {-0.6..-0.4}, v = 0) and a
    7 × 5 grid over x ∈ [-0.9, 0.3], v ∈ [-0.04, 0.04], keeping those in φ_safe and not at the goal."""
    cand = [(x, 0.0) for x in np.linspace(-0.6, -0.4, 5)]
    cand += [(x, v) for x in np.linspace(-0.9, 0.3, 7) for v in np.linspace(-0.04, 0.04, 5)]
    out = []
    for x, v in cand:
        s = (float(np.float32(x)), float(np.float32(v)))
        if bool(np.asarray(setup.art.phi_safe(np.array(s))).reshape(())) and not (
            x >= GOAL_X and v >= GOAL_V
        ):
            out.append(s)
    return out


@dataclass(frozen=True)
class ComparisonRow:
    """AC alone / SC alone / RTA over the same starts ("to goal": mean plant steps of the runs that
    reached it; "left safe": runs with a plant state outside φ_safe; AC share: steps under the AC)."""

    stack: str
    starts: int
    goals: int
    falls: int
    timeouts: int
    violation_runs: int
    mean_steps_to_goal: float | None
    ac_share: float
    switches: int

    def line(self) -> str:
        ms = "-" if self.mean_steps_to_goal is None else f"{self.mean_steps_to_goal:.1f}"
        return (
            f"{self.stack:<9} {self.starts:>6} {self.goals:>6} {self.falls:>6} {self.timeouts:>8} "
            f"{self.violation_runs:>10} {ms:>10} {100 * self.ac_share:>8.1f}% {self.switches:>8}"
        )


TABLE_HEAD = (
    f"{'stack':<9} {'starts':>6} {'goals':>6} {'falls':>6} {'timeouts':>8} "
    f"{'left safe':>10} {'to goal':>10} {'AC share':>9} {'switches':>8}"
)


def compare(
    setup: Setup, policy: Any, starts: Sequence[tuple[float, float]], max_steps: int = MAX_STEPS
) -> tuple[list[ComparisonRow], dict[str, list[Rollout]]]:
    """Run AC alone, SC alone and RTA from every start; returns the rows and the rollouts."""
    rows, runs = [], {}
    labels = {"ac": "AC alone", "sc": "SC alone", "rta": "RTA"}
    for stack in STACKS:
        rs = [rollout(setup, policy, s, stack, max_steps=max_steps) for s in starts]
        runs[stack] = rs
        goal = [r.steps for r in rs if r.outcome == "goal"]
        total = sum(r.steps for r in rs)
        rows.append(
            ComparisonRow(
                labels[stack],
                len(rs),
                len(goal),
                sum(r.outcome == "fall" for r in rs),
                sum(r.outcome == "timeout" for r in rs),
                sum(r.violations > 0 for r in rs),
                float(np.mean(goal)) if goal else None,
                sum(int(r.in_ac.sum()) for r in rs) / max(1, total),
                sum(len(r.switch_steps) for r in rs),
            )
        )
    return rows, runs


# ---- Figure 10 ----------------------------------------------------------------------------------


def region_masks(setup: Setup, nx: int = 361, nv: int = 201) -> dict[str, np.ndarray]:
    """φ_safe, TTF2D and PhiSafer on an nx × nv mesh over x ∈ [-1.2, 0.6], v ∈ [-0.07, 0.07]
    (`hjreach.plot.region_slice` with the runtime's interpolated predicates; indexed [v, x])."""
    from hjreach.plot.regions import region_slice

    sl = region_slice(
        setup.art,
        ("x", "v"),
        method="interpolate",
        resolution=(nx, nv),
        lims={"x": (-1.2, 0.6), "v": (-0.07, 0.07)},
    )
    return {"x": sl.x, "v": sl.y, **{k: sl.masks[k].T for k in ("phi_safe", "ttf2d", "phi_safer")}}


def pick_s0(
    setup: Setup, policy: Any, candidates: Sequence[tuple[float, float]]
) -> tuple[float, float]:
    """Figure 10's start: the first candidate from which the AC alone falls while the RTA reaches
    the goal with at least two switches (hand-back at t = 0 and one take-over)."""
    for s in candidates:
        if rollout(setup, policy, s, "ac").outcome != "fall":
            continue
        r = rollout(setup, policy, s, "rta")
        if r.outcome == "goal" and len(r.switch_steps) >= 2:
            return s
    raise ConfigError(
        "figure",
        "no start where the AC alone falls and the RTA reaches the goal with "
        "switches: nothing to show",
        source=setup.path,
    )


def figure10(
    setup: Setup,
    unprotected: Rollout,
    protected: Rollout,
    out_png: str | Path,
    masks: dict[str, np.ndarray] | None = None,
) -> Path:
    """Figure 10: regions in (x, v) with the unprotected and the RTA trajectories; and x(t).
    (`masks` is accepted for old callers; the regions are drawn by `hjreach.plot.plot_regions`.)"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from hjreach.plot.regions import plot_regions

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8.0, 8.2), gridspec_kw={"height_ratios": [3, 1.3]})
    # the regions of Figure 6 from the shared plot functions (the runtime's own predicates)
    plot_regions(
        setup.art,
        ("x", "v"),
        method="interpolate",
        resolution=(361, 201),
        lims={"x": (-1.2, 0.6), "v": (-0.07, 0.07)},
        legend=False,
        contours=False,
        ax=ax,
    )
    ax.axvspan(-1.2, setup.cliff, color="#555555", alpha=0.55, lw=0)
    ax.axvline(setup.cliff, color="k", lw=1.2)
    ax.text(setup.cliff - 0.01, 0.064, "cliff", ha="right", va="top", fontsize=9, color="white")
    ax.axvspan(GOAL_X, 0.6, ymin=0.5, color="#2ca02c", alpha=0.18, lw=0)
    ax.text(0.525, 0.064, "goal", ha="center", va="top", fontsize=9)

    u = unprotected.states
    ax.plot(u[:, 0], u[:, 1], "--", color="k", lw=1.4)
    if unprotected.outcome == "fall":
        ax.plot(u[-1, 0], u[-1, 1], "x", color="#d62728", ms=11, mew=2.5)
    p, in_ac = protected.states, protected.in_ac
    for k in range(len(in_ac)):
        ax.plot(
            p[k : k + 2, 0],
            p[k : k + 2, 1],
            "-",
            color="#1f77b4" if in_ac[k] else "#00703c",
            lw=2.4 if not in_ac[k] else 1.8,
            solid_capstyle="round",
        )
    sw = [k for k, _, _ in protected.switch_steps]
    ax.plot(p[sw, 0], p[sw, 1], "o", color="#7b2cbf", ms=7, mec="white", mew=1, zorder=5)
    ax.plot(*p[0], "s", color="k", ms=7, zorder=6)
    ax.annotate("$s_0$", p[0], textcoords="offset points", xytext=(6, 6), fontsize=11)
    if protected.outcome == "goal":
        ax.plot(*p[-1], "*", color="#ffbf00", ms=15, mec="k", zorder=6)
    ax.set_xlim(-1.2, 0.6)
    ax.set_ylim(-0.07, 0.07)
    ax.set_xlabel("position x")
    ax.set_ylabel("velocity v (per step)")
    ax.set_title(
        f"RTA-protected mountain car (Δ = {setup.delta:g} steps, cliff at x = {setup.cliff:g})"
    )
    from hjreach.plot.regions import REGION_COLORS

    handles = [
        Patch(color=REGION_COLORS[0], label="outside φ_safe (will fall)"),
        Patch(color=REGION_COLORS[1], label="TTF2D: may leave φ_safe in 2Δ → SC"),
        Patch(color=REGION_COLORS[2], label="φ_safe, AC keeps control"),
        Patch(color=REGION_COLORS[3], label="hand-back set φ_safer → AC"),
        Line2D([], [], ls="--", color="k", label=f"AC alone ({unprotected.outcome})"),
        Line2D([], [], color="#1f77b4", lw=2, label="RTA, AC in control"),
        Line2D([], [], color="#00703c", lw=2.4, label="RTA, SC in control"),
        Line2D([], [], ls="", marker="o", color="#7b2cbf", label="switch"),
    ]
    ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.92)

    bx.axhspan(-1.25, setup.cliff, color="#555555", alpha=0.55, lw=0)
    bx.axhline(GOAL_X, color="#2ca02c", lw=1, ls=":")
    bx.plot(np.arange(len(u)), u[:, 0], "--", color="k", lw=1.3)
    t = np.arange(len(p))
    for k in range(len(in_ac)):
        bx.plot(
            t[k : k + 2], p[k : k + 2, 0], "-", color="#1f77b4" if in_ac[k] else "#00703c", lw=2
        )
    bx.plot(t[sw], p[sw, 0], "o", color="#7b2cbf", ms=5, zorder=5)
    bx.set_ylim(-1.25, 0.62)
    bx.set_xlim(0, max(len(p), len(u)) + 2)
    bx.set_xlabel("plant step")
    bx.set_ylabel("position x")
    bx.text(1, setup.cliff - 0.04, "fallen", va="top", fontsize=8, color="white")
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


# ---- the demo -------------------------------------------------------------------------------


def run_demo(
    artifact: str | Path | None = None,
    out_png: str | Path = "mountaincar_rta.png",
    *,
    weights: str | Path | None = None,
    max_steps: int = MAX_STEPS,
    verbose: bool = True,
) -> dict:
    """Comparison table (AC alone, SC alone, RTA over the fixed starts) and Figure 10 as a PNG.

    Returns {"rows": [ComparisonRow as dict], "starts": [...], "s0": (x, v), "figure": path,
    "rta_s0": {...}, "ac_s0": {...}}.
    """
    setup = load_setup(artifact)
    policy = MountainCarPolicy.load(weights or DEFAULT_WEIGHTS)
    starts = comparison_starts(setup)
    rows, _ = compare(setup, policy, starts, max_steps)
    s0 = pick_s0(setup, policy, starts)
    unprot = rollout(setup, policy, s0, "ac", max_steps=max_steps)
    prot = rollout(setup, policy, s0, "rta", max_steps=max_steps)
    fig = figure10(setup, unprot, prot, out_png)
    if verbose:
        print(
            f"mountain car, artifact {setup.path} (Δ = {setup.delta:g} steps, cliff x = {setup.cliff:g}), "
            f"{len(starts)} starts in φ_safe"
        )
        print(TABLE_HEAD)
        for r in rows:
            print(r.line())
        print(
            f"Figure 10: s0 = ({s0[0]:.3f}, {s0[1]:.4f}): AC alone {unprot.outcome} after {unprot.steps} "
            f"steps; RTA {prot.outcome} after {prot.steps} steps, switches at steps "
            f"{[k for k, _, _ in prot.switch_steps]} -> {fig}"
        )
    return {
        "rows": [r.__dict__ for r in rows],
        "starts": starts,
        "s0": s0,
        "figure": str(fig),
        "rta_s0": prot.result().to_dict(),
        "ac_s0": unprot.result().to_dict(),
    }


# ---- campaign scenario ----------------------------------------------------------------------


class MountainCarScenario:
    """The campaign scenario (hjreach.studies.campaign.Scenario): starts uniform in φ_safe, one fault each.

    A start is drawn uniformly over the φ_safe table's domain and kept if φ_safe holds and it is not
    already at the goal (rejection sampling, rounded to float32 as gymnasium stores it).
    """

    name = "mountaincar"
    fault_kinds: tuple[str, ...] = FAULT_KINDS

    def __init__(
        self,
        artifact: str | Path | None = None,
        weights: str | Path | None = None,
        max_steps: int = MAX_STEPS,
        onset_max: int = 50,
    ):
        self.setup = load_setup(artifact)
        self.weights_path = Path(weights or DEFAULT_WEIGHTS)
        self.policy = MountainCarPolicy.load(self.weights_path)
        self.max_steps, self.onset_max = int(max_steps), int(onset_max)
        self.ctx = fault_context(self.setup)

    def identity(self) -> dict[str, Any]:
        return {
            "artifact_digest": self.setup.digest,
            "delta": self.setup.delta,
            "weights": list(self.policy.weights),
            "max_steps": self.max_steps,
            "onset_max": self.onset_max,
        }

    def sample_start(self, rng: np.random.Generator) -> tuple[float, float]:
        lo, hi = np.array(self.setup.domain_lo), np.array(self.setup.domain_hi)
        for _ in range(10_000):
            s = rng.uniform(lo, hi).astype(np.float32).astype(float)
            if (s[0] >= GOAL_X and s[1] >= GOAL_V) or s[0] < self.setup.cliff:
                continue
            if bool(np.asarray(self.setup.art.phi_safe(s)).reshape(())):
                return float(s[0]), float(s[1])
        raise ConfigError(
            "phi_safe", "no start found in φ_safe after 10000 draws", source=self.setup.path
        )

    def sample_episode(self, episode_id: int, seed: int, rng: np.random.Generator) -> EpisodeSpec:
        kind = self.fault_kinds[episode_id % len(self.fault_kinds)]
        start = self.sample_start(rng)
        fault = sample_fault(kind, rng, self.ctx, onset_max=self.onset_max)
        return EpisodeSpec(episode_id, seed, start, fault, allows_progress(fault, self.ctx))

    def run_episode(
        self, spec: EpisodeSpec, stack: str, *, mcap: Path | None = None
    ) -> EpisodeResult:
        check_stack(stack)
        r = rollout(
            self.setup,
            self.policy,
            spec.start,
            stack,
            fault=spec.fault,
            max_steps=self.max_steps,
            record=mcap is not None,
        )
        if mcap is not None:
            r.trace.to_mcap(mcap)
        return r.result()


def make_scenario(
    artifact: str | Path | None = None,
    weights: str | Path | None = None,
    max_steps: int = MAX_STEPS,
    onset_max: int = 50,
) -> MountainCarScenario:
    """Factory for hjreach.studies.campaign (registry name "mountaincar")."""
    return MountainCarScenario(artifact, weights, max_steps, onset_max)


def main(args: argparse.Namespace) -> int:
    """`hjreach demo mountaincar [--artifact F] [--out fig.png]`."""
    run_demo(getattr(args, "artifact", None), getattr(args, "out", "mountaincar_rta.png"))
    return 0
