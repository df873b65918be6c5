"""RTA modules (SOTER Definition 3.1, Figure 7) and their generated decision module (Figure 4).

    rta(name, ac, sc, delta, phi_safer, ttf2d, phi_safe=..., state_of=...)

declares the module (N_ac, N_sc, N_dm, Δ, φ_safe, φ_safer). The decision module N_dm is generated:
its local state is `mode ∈ {"AC", "SC"}` (initially "SC"), it reads I(N_dm) = I(N_ac) ∪ I(N_sc)
(plus any extra `subscribes`), publishes nothing, runs every Δ, and applies Figure 4 to the state
s = state_of(inputs)::

    if   mode == SC and phi_safer(s):  mode = AC      # hand back to the advanced controller
    elif mode == AC and ttf2d(s):      mode = SC      # Reach(s, *, 2Δ) ⊄ φ_safe: take over
    else: unchanged

**Hand-back guard** (beyond Figure 4, only ever more conservative): after an AC fault (it raised,
returned an undeclared topic, or published out of contract; the executor switches to SC at that
event) the DM hands back only once the AC has since made a *valid proposal*: a step, taken while
disabled (Figure 5 steps a disabled node too), whose outputs every contract on them admits. A
still-faulty AC is not handed control at every Δ only to fault again (the quadrotor campaign
measured 82-158 switches per 10 s after NaN, exception and just-outside faults without it). The
guard only withholds AC mode, and SC mode is safe by P2a, so Theorem 4.1 is untouched; P2b then
means "φ_safer is reached and the AC gets control back once it proposes valid commands". The Zenoh
AC proxy applies the same guard with a freshness test (`hjreach.rta.transport.zenoh`).

`phi_safer` and `ttf2d` are plain callables `state -> bool`: write them by hand (appendix B.2) or
take `LoadedArtifact.phi_safer` / `.ttf2d` from `hjreach.rta.load_artifact`. A state with a
non-finite entry, a `state_of` or predicate that raises, or a predicate answer that is not one
bool (several values, or a float: `bool(nan)` is True) counts as unsafe: the DM stays in /
switches to SC, and the executor traces the fault either way.

Well-formedness checked at construction (a violation raises `WellFormednessError` naming the
module): P1a  δ(N_ac) ≤ Δ and δ(N_sc) ≤ Δ (Δ = δ(N_dm)); P1b  O(N_ac) = O(N_sc) (non-empty).
With `artifact=` (the one way to build a module from an artifact): the artifact's Δ equals the module's Δ (exactly, in
ns); its recorded AC/SC periods are not shorter than the nodes' periods (its hold-drift margin
assumed at most that long a hold); and the declared set of the output topic lies inside the input
set the artifact's Reach(s, *, t) ranged over (checked once the output `Topic` is known: at
construction when the nodes were declared with Topic objects, else when the system is built).
P2 and P3 are properties of the SC and the tables: `hjreach check` verifies them, not the runtime.

What TTF2D has to cover (with T(s) the worst-case time to leave φ_safe under any command the
output contract admits): TTF2D ⊇ {T <= 2Δ}. The last DM step that kept the AC saw T > 2Δ; the
next, Δ later, sees T > Δ and switches; the plant holds the last admitted command (inside the
worst case) until the SC's first publish, at most δ(SC) <= Δ later (0 with the default order
when the SC's calendar meets the DM's instant), when T > Δ - δ(SC) >= 0. So no extra margin is
needed for the hand-over itself, but φ_safe must be invariant under the SC *with its command held
for δ(SC)* (P2a at the SC's period), and a TTF2D table's margin must cover interpolation and
solver error. A TTF2D with 1Δ look-ahead, or one built for a smaller Δ, is unsafe
(tests/test_rta_property.py finds the breach).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hjreach.errors import ConfigError, WellFormednessError
from hjreach.rta.node import Node, to_ns
from hjreach.rta.topics import Contract, Topic, truth
from hjreach.sets import Ball, Box, set_from_dict

AC = "AC"
SC = "SC"
StatePredicate = Callable[[np.ndarray], Any]
StateOf = Callable[[Mapping[str, np.ndarray]], Any]


@dataclass(frozen=True)
class Decision:
    """One DM step: the new mode, why it changed (None when unchanged), the state it saw, and the
    contained fault behind it (state_of or a predicate raised, non-finite state; None if none).
    A fault is reported even when the mode does not change (SC stays SC). ``withheld``: φ_safer
    held but the hand-back was withheld because the AC has not made a valid proposal since its
    last fault."""

    mode: str
    reason: str | None
    state: np.ndarray | None
    fault: str | None = None
    withheld: bool = False


@dataclass(frozen=True)
class RTAModule:
    """An RTA module (N_ac, N_sc, N_dm, Δ, φ_safe, φ_safer). Build it with `rta(...)`."""

    name: str
    ac: Node
    sc: Node
    delta: float
    phi_safer: StatePredicate
    ttf2d: StatePredicate
    phi_safe: StatePredicate | None
    state_of: StateOf
    subscribes: tuple[str, ...]
    artifact: Any = field(default=None, repr=False)
    delta_ns: int = field(default=0, compare=False)
    ac_contracts: Mapping[str, Contract] = field(default_factory=dict)

    @property
    def dm_name(self) -> str:
        """Name of the generated decision-module node."""
        return f"{self.name}.DM"

    @property
    def outputs(self) -> tuple[str, ...]:
        """O(M) = O(N_ac) = O(N_sc)."""
        return self.ac.publishes

    @property
    def nodes(self) -> tuple[str, str, str]:
        """Names of N_ac, N_sc, N_dm (composition refuses modules that share any of them)."""
        return (self.ac.name, self.sc.name, self.dm_name)

    def state(self, topics: Mapping[str, np.ndarray]) -> np.ndarray:
        """The DM's state vector s = state_of(Topics[I(N_dm)]) as a float 1-D array."""
        view = {t: topics[t] for t in self.subscribes}
        return np.asarray(self.state_of(view), dtype=float).ravel()

    def is_safe(self, topics: Mapping[str, np.ndarray]) -> bool | None:
        """φ_safe(state_of(topics)); None when the module has no φ_safe. Non-finite -> False."""
        if self.phi_safe is None:
            return None
        s = self.state(topics)
        if not np.all(np.isfinite(s)):
            return False
        return truth(self.phi_safe(s), f"{self.name}.phi_safe")

    def decide(
        self,
        mode: str,
        topics: Mapping[str, np.ndarray],
        unknown: Collection[str] = (),
        ac_ready: bool = True,
    ) -> Decision:
        """Figure 4 on s = state_of(topics). Errors and non-finite states count as unsafe (SC), and
        so does a state read from a topic in `unknown` (its latest observation was refused by the
        topic's contract, so the value there is stale: the true state is not known).
        ``ac_ready`` False (the AC faulted and has not proposed a valid command since) keeps SC
        even where φ_safer holds (the hand-back guard, module docstring)."""
        try:
            s = self.state(topics)
        except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
            return _unsafe(mode, None, f"state_of raised {type(exc).__name__}: {exc}")
        stale = [t for t in self.subscribes if t in unknown]
        if stale:
            return _unsafe(
                mode, s, f"observation on {stale} refused by its contract: state unknown"
            )
        if not np.all(np.isfinite(s)):
            return _unsafe(mode, s, "non-finite state")
        try:
            if mode == SC:
                if truth(self.phi_safer(s), f"{self.name}.phi_safer"):
                    if not ac_ready:
                        return Decision(SC, None, s, withheld=True)
                    return Decision(AC, "phi_safer", s)
                return Decision(SC, None, s)
            if truth(self.ttf2d(s), f"{self.name}.ttf2d"):
                return Decision(SC, "ttf2d", s)
            return Decision(AC, None, s)
        except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
            return _unsafe(mode, s, f"DM predicate raised {type(exc).__name__}: {exc}")

    def dm_node(self) -> Node:
        """N_dm as a plain Node (local state = mode, no outputs): Figure 4 as a transition."""
        return Node(
            self.dm_name,
            self.delta,
            self.subscribes,
            (),
            lambda mode, inputs: (self.decide(mode, inputs).mode, {}),
            SC,
            "controller",
        )

    def check_topics(self, topics: Mapping[str, Topic]) -> None:
        """Artifact check that needs the output Topic: declared set ⊆ artifact input set."""
        art = self.artifact
        if art is None:
            return
        input_set = getattr(art, "input_set", None)
        wanted = getattr(art, "input_topic", None)
        if isinstance(input_set, Mapping):  # a raw Artifact record: to_dict() form plus "topic"
            wanted = input_set.get("topic", wanted)
            input_set = set_from_dict({k: v for k, v in input_set.items() if k != "topic"})
        if not isinstance(input_set, (Box, Ball)):
            raise WellFormednessError(
                self.name,
                "artifact input set",
                "the artifact records no input set (Box/Ball) to check the "
                f"output against, got {input_set!r}",
            )
        outs = [wanted] if wanted in self.outputs else list(self.outputs)
        if len(outs) != 1:
            raise WellFormednessError(
                self.name,
                "artifact input set",
                f"module has outputs {list(self.outputs)}; the artifact must "
                "name which one its input set is about (input_topic)",
            )
        t = topics.get(outs[0])
        if t is None:
            raise WellFormednessError(
                self.name, "artifact input set", f"output topic '{outs[0]}' is not declared"
            )
        topic_set = t.declared_set
        own = self.ac_contracts.get(outs[0])
        declared = own.set if own is not None and own.set is not None else topic_set
        if declared is None:
            raise WellFormednessError(
                self.name,
                "artifact input set",
                f"output topic '{outs[0]}' has no declared set (assumes=Box/Ball)"
                f", so it cannot imply the artifact's input set {input_set}",
            )
        sc_set = getattr(art, "sc_input_set", None)
        if (
            own is not None
            and sc_set is not None
            and (topic_set is None or not topic_set.is_subset_of(sc_set))
        ):
            raise WellFormednessError(
                self.name,
                "artifact SC command set",
                f"output topic '{outs[0]}' admits "
                f"{None if topic_set is None else topic_set.to_dict()}, which is not inside "
                f"the SC command set {sc_set.to_dict()} the tracking tables were made for",
            )
        if not declared.is_subset_of(input_set):
            raise WellFormednessError(
                self.name,
                "artifact input set",
                f"the AC's commands on '{outs[0]}' may be {declared.to_dict()}, which is "
                f"not inside the artifact's input set {input_set.to_dict()}: "
                "Reach(s, *, t) did not range over every admissible command",
            )


def _unsafe(mode: str, state: np.ndarray | None, fault: str) -> Decision:
    """The DM's answer when it cannot decide: SC (a switch if the AC was in control)."""
    return Decision(SC, None if mode == SC else fault, state, fault)


def _check_artifact(name: str, art: Any, delta_ns: int, ac: Node, sc: Node) -> None:
    """The artifact's Δ and periods, converted from its time unit, against the module's nodes.

    An artifact in plant steps (`time_unit == "step"`) states how long a step lasts at run time
    (`plant_step`, seconds): Δ must be that many steps, and every controller period a whole number
    of steps no longer than the hold the margins assumed."""
    for attr in ("delta", "ac_period", "sc_period"):
        if getattr(art, attr, None) is None:
            raise WellFormednessError(name, "artifact", f"artifact has no '{attr}'")
    unit = getattr(art, "time_unit", "s")
    if unit == "s":
        scale, what = 1.0, "s"
    elif unit == "step":
        step = getattr(art, "plant_step", None)
        if step is None or not step > 0:
            raise WellFormednessError(
                name,
                "artifact time unit",
                "the artifact counts time in plant steps but states no plant_step",
            )
        scale, what = float(step), f"plant steps of {step:g} s"
    else:
        raise WellFormednessError(name, "artifact time unit", f"unknown time unit {unit!r}")
    if to_ns(art.delta * scale, "artifact.delta") != delta_ns:
        raise WellFormednessError(
            name,
            "artifact Δ",
            f"artifact was synthesized for Δ = {art.delta:g} {what} "
            f"but the module runs its DM every Δ = {delta_ns / 1e9} s",
        )
    for role, nd, rec in (("AC", ac, art.ac_period), ("SC", sc, art.sc_period)):
        if unit == "step":
            step_ns = to_ns(scale, "artifact.plant_step")
            if nd.period_ns % step_ns:
                raise WellFormednessError(
                    name,
                    f"artifact {role} period",
                    f"{role} '{nd.name}' runs every {nd.period} s, not a whole number "
                    f"of the artifact's plant steps ({scale:g} s)",
                )
        if nd.period_ns > to_ns(rec * scale, f"artifact.{role.lower()}_period"):
            raise WellFormednessError(
                name,
                f"artifact {role} period",
                f"{role} '{nd.name}' runs every {nd.period} s but the artifact's "
                f"margins assume a command is held at most {rec:g} {what}",
            )


def rta(
    name: str,
    ac: Node,
    sc: Node,
    delta: float | None = None,
    phi_safer: StatePredicate | None = None,
    ttf2d: StatePredicate | None = None,
    *,
    phi_safe: StatePredicate | None = None,
    state_of: StateOf | None = None,
    subscribes: Iterable[str | Topic] = (),
    artifact: Any = None,
    ac_assumes: Mapping[str, Box | Ball | Contract] | None = None,
) -> RTAModule:
    """Declare an RTA module (Figure 7: `rta M = {AC, SC, Δ, PhiSafer, TTF2D}`).

    Args:
        name: module name (the DM node is called f"{name}.DM").
        ac, sc: the advanced and safe controller nodes.
        delta: Δ = δ(N_dm) in seconds (default: the artifact's).
        phi_safer: SC -> AC predicate on the DM state (default: the artifact's).
        ttf2d: AC -> SC predicate, true when the state may leave φ_safe within 2Δ (default: artifact's).
        phi_safe: the safe set, used to refuse a start outside it and to check trajectories.
        state_of: maps the DM's input topic values to its state vector; may be left out when the DM
            reads exactly one topic (its value is the state).
        subscribes: extra topics for the DM beyond I(N_ac) ∪ I(N_sc).
        artifact: a `LoadedArtifact` (duck-typed: .delta, .ac_period, .sc_period, .input_set,
            .phi_safer, .ttf2d, .phi_safe) whose consistency with the module is checked.
        ac_assumes: per output topic, a contract the AC's publishes must meet *in addition to* the
            topic's own (which the SC's also meet): an SC may command more than the AC is trusted
            with (the quadrotor's tracker tilts ±20°, the AC ±10°). A refused AC publish is
            contained like one the topic refuses. With an artifact, the AC's set (this contract,
            else the topic's) must lie inside the artifact's input set, and the topic's declared
            set inside the artifact's SC command set when it records one.

    Raises:
        WellFormednessError: P1a, P1b or an artifact check fails.
    """
    if not isinstance(ac, Node) or not isinstance(sc, Node):
        raise ConfigError(f"rta '{name}'", "ac and sc must be Node objects (use @node)")
    if ac.name == sc.name:
        raise WellFormednessError(
            name, "distinct nodes", f"AC and SC are the same node '{ac.name}'"
        )
    if artifact is not None:
        if delta is None:
            delta = artifact.delta * (getattr(artifact, "plant_step", None) or 1.0)
        phi_safer = artifact.phi_safer if phi_safer is None else phi_safer
        ttf2d = artifact.ttf2d if ttf2d is None else ttf2d
        if phi_safe is None and "phi_safe" in getattr(artifact, "sets", ("phi_safe",)):
            phi_safe = getattr(artifact, "phi_safe", None)  # only if the artifact encodes it
    if delta is None or phi_safer is None or ttf2d is None:
        raise ConfigError(f"rta '{name}'", "needs delta, phi_safer and ttf2d (or an artifact)")
    for what, f in (
        ("phi_safer", phi_safer),
        ("ttf2d", ttf2d),
        ("phi_safe", phi_safe),
        ("state_of", state_of),
    ):
        if f is not None and not callable(f):
            raise ConfigError(f"rta '{name}'.{what}", "must be callable")
    delta_ns = to_ns(delta, f"rta '{name}'.delta")
    if delta_ns <= 0:
        raise WellFormednessError(name, "P1a", f"Δ must be > 0, got {delta}")
    for role, nd in (("AC", ac), ("SC", sc)):
        if nd.period_ns > delta_ns:
            raise WellFormednessError(
                name, "P1a", f"δ({role} '{nd.name}') = {nd.period} s exceeds Δ = δ(DM) = {delta} s"
            )
    if set(ac.publishes) != set(sc.publishes) or not ac.publishes:
        raise WellFormednessError(
            name,
            "P1b",
            f"O(AC '{ac.name}') = {sorted(ac.publishes)} must equal "
            f"O(SC '{sc.name}') = {sorted(sc.publishes)} and be non-empty",
        )
    if artifact is not None:
        _check_artifact(name, artifact, delta_ns, ac, sc)
    extra: list[str] = []
    decls: dict[str, Topic] = {**ac.topics, **sc.topics}
    for it in subscribes:
        if isinstance(it, Topic):
            decls[it.name] = it
            extra.append(it.name)
        else:
            extra.append(str(it))
    subs = tuple(dict.fromkeys([*ac.subscribes, *sc.subscribes, *extra]))
    if state_of is None:
        if len(subs) != 1:
            raise ConfigError(
                f"rta '{name}'.state_of",
                f"the DM reads {list(subs)}: give state_of=callable(topic values) -> state vector",
            )
        only = subs[0]

        def state_of(topics: Mapping[str, np.ndarray], _t: str = only) -> np.ndarray:
            return topics[_t]

    contracts: dict[str, Contract] = {}
    for t, c in dict(ac_assumes or {}).items():
        if t not in ac.publishes:
            raise ConfigError(
                f"rta '{name}'.ac_assumes", f"'{t}' is not an output of the AC ({ac.publishes})"
            )
        if isinstance(c, (Box, Ball)):
            c = Contract(c)
        if not isinstance(c, Contract):
            raise ConfigError(
                f"rta '{name}'.ac_assumes['{t}']",
                f"expected a Box, Ball or Contract, got {type(c).__name__}",
            )
        contracts[t] = c
    mod = RTAModule(
        name,
        ac,
        sc,
        float(delta),
        phi_safer,
        ttf2d,
        phi_safe,
        state_of,
        subs,
        artifact,
        delta_ns,
        contracts,
    )
    if artifact is not None and all(o in decls for o in mod.outputs):
        mod.check_topics(decls)
    return mod
