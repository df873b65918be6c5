"""The discrete-event executor: SOTER's operational semantics (§3.3, Figure 5).

Configuration (L, OE, ct, FN, Topics): local state per node, the output-enable map, the current
time (integer ns), the nodes still to fire at ct, and the topic values. Transitions:

- Discrete-Time-Progress-Step: when FN is empty, ct' = the next calendar time (node k·δ(N), or a
  scheduled environment input), FN' = the nodes due at ct'. In simulation a `ContinuousPlant` is
  integrated over [ct, ct'] with its inputs held, φ_safe checked after every sub-step; its
  observation is then written to its topics.
- Environment-Input: scheduled inputs (time, topic, value) on IS are applied at their time, before
  the nodes due then fire; an input the topic's contract refuses is not admitted (traced).
- DM-Step: Figure 4 on state_of(Topics); OE[ac] = (mode == AC), OE[sc] = not OE[ac].
- AC-or-SC-Step: the node always steps (local state advances); its outputs are published only
  if OE[node]. Plain nodes always publish. A publish the topic's contract refuses is dropped and
  the topic keeps its old value.

Same-instant order (Figure 5 allows any). Default: nodes with role "plant"/"sensor", then DMs,
then controllers (AC, SC) and "app" nodes, each group in declaration order, so the DM decides on
the state the controllers act on. `Executor(..., rng=np.random.default_rng(seed))` instead draws a
uniformly random order of the DMs, controllers and app nodes due at an instant (for tests);
plant/sensor nodes still fire first, in declaration order, at every instant: they are the world
the others observe, and a DM or SC acting before the plant's step would decide on the previous
step's state (Figure 5 interleaves the program's nodes, not the environment). At t = 0 the start
check follows the plant/sensor nodes: the run refuses to start (`UnsafeStartError`) if a module's φ_safe
(or the plant's) does not hold, or if the plant's first observation is refused by its topic's
contract (the DMs would decide on topic defaults). φ_safe is judged on the continuous plant's
true observation, never on a stale topic value left by a refused one. An observation from a
plant/sensor node that its contract refuses leaves the old value, but the topic counts as
*unknown* until one is admitted again: DMs reading it take SC (traced as "contained_fault"), and a
module reading it counts as outside φ_safe ("violation", where = "...: state unknown").

Faults (design choices, documented):
- AC raises, returns an undeclared topic, or (while enabled) publishes out of contract: nothing of
  that step is published (a controller's outputs are published atomically), the event is traced
  as "contained_fault", and if the AC was in control its module switches to SC *at that event*
  (the paper's DM acts only every Δ; switching at once is safe because the refused publish never
  reached the plant, which holds the last admitted command, and the invariant of Theorem 4.1 in AC
  mode gives at least Δ ≥ δ(SC) before φ_safe can be left). The DM hands back at a later step
  where the state is in φ_safer only once the AC has made a valid proposal since (a disabled step
  whose outputs all contracts admit: the hand-back guard of `hjreach.rta.module`; withheld
  hand-backs are counted in ``Trace.withheld_handbacks``). The AC's local state is not advanced by
  a step that raised.
- A DM predicate that raises or answers anything but one bool, or a non-finite DM state: treated
  as unsafe (mode SC) and traced as "contained_fault" (source the DM), also when SC stays SC.
- SC raises (enabled or not), or publishes out of contract while enabled: traced as "sc_fault",
  then `SafeControllerError`. (A disabled controller's outputs are ignored, as in Figure 5.)
- A plain node, or the continuous plant's dynamics / observe, raises: `NodeError`. Every error
  raised mid-run carries the partial trace as `.trace`.

Wall-clock mode (`run(..., wall_clock=True)`): each instant starts at its time on
`time.monotonic()`; a step finishing after its deadline (scheduled time + period) is a
"deadline_miss"; a DM that misses forces its module to SC. A plant is still integrated over the
scheduled (simulated) interval.

Usage::

    ex = Executor(RTASystem([module], nodes=[...]), plant=plant)
    trace = ex.run(10.0)                 # simulated seconds, as fast as possible
    print(trace.format()); trace.summary(); trace.to_mcap("run.mcap")
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.errors import ConfigError, HjreachError, SafeControllerError
from hjreach.rta.module import AC, SC, RTAModule
from hjreach.rta.node import Node, NodeError, to_ns
from hjreach.rta.plant import ContinuousPlant
from hjreach.rta.system import RTASystem
from hjreach.rta.topics import truth
from hjreach.rta.trace import (
    CONTAINED_FAULT,
    DEADLINE_MISS,
    DROPPED_PUBLISH,
    REFUSED_INPUT,
    SC_FAULT,
    START_CHECK,
    SWITCH,
    VIOLATION,
    VIOLATION_END,
    Trace,
)


class UnsafeStartError(HjreachError):
    """The run would start outside φ_safe (Theorem 4.1 needs the initial state to satisfy φ_Inv)."""

    def __init__(self, source: str, state: Any, why: str = "is outside φ_safe"):
        self.source, self.state = source, state
        shown = None if state is None else np.asarray(state).tolist()
        super().__init__(f"refusing to start: '{source}' {why} at t = 0 (state {shown})")


@dataclass(frozen=True)
class _Entry:
    node: Node
    kind: str  # "plain" | "dm" | "ac" | "sc"
    module: RTAModule | None
    group: int  # same-instant order group


class Executor:
    """Runs an `RTASystem` (optionally with a `ContinuousPlant`). See the module docstring.

    Args:
        system: the RTA system.
        plant: a continuous plant integrated between events (None: no continuous plant).
        rng: a numpy Generator; when given, the DMs, controllers and app nodes due at the same
            instant fire in random order (plant/sensor nodes first, always).
        record_topics: keep every accepted topic value in the trace (for MCAP export / plots).
    """

    def __init__(
        self,
        system: RTASystem,
        *,
        plant: ContinuousPlant | None = None,
        rng: np.random.Generator | None = None,
        record_topics: bool = True,
    ):
        if not isinstance(system, RTASystem):
            raise ConfigError("Executor.system", "expected an RTASystem")
        self.system, self.plant, self.rng, self.record_topics = system, plant, rng, record_topics
        entries: list[_Entry] = []
        for n in system.nodes:
            entries.append(_Entry(n, "plain", None, 0 if n.role in ("plant", "sensor") else 2))
        for m in system.modules:
            entries.append(_Entry(m.dm_node(), "dm", m, 1))
            entries.append(_Entry(m.ac, "ac", m, 2))
            entries.append(_Entry(m.sc, "sc", m, 2))
        entries.sort(key=lambda e: e.group)  # stable: declaration order inside a group
        self._entries = entries
        if plant is not None:
            for t in (*plant.subscribes, *plant.publishes):
                if t not in system.topics:
                    raise ConfigError(f"plant '{plant.name}'", f"uses undeclared topic '{t}'")
            clash = set(plant.publishes) & system.outputs
            if clash:
                raise ConfigError(
                    f"plant '{plant.name}'", f"publishes {sorted(clash)}, which nodes also publish"
                )

    # ----------------------------------------------------------------------------------- run
    def run(
        self,
        until: float,
        *,
        inputs: Iterable[tuple[float, str, Any]] = (),
        initial_topics: Mapping[str, Any] | None = None,
        wall_clock: bool = False,
        stop_when: Callable[[Mapping[str, np.ndarray]], bool] | None = None,
        stop_on_violation: bool = False,
        initial_modes: Mapping[str, str] | None = None,
        overtime: float = 0.0,
    ) -> Trace:
        """Run from t = 0 to `until` seconds (events at t < until) and return the trace.

        Args:
            until: run length, seconds.
            inputs: environment inputs (time_s, topic, value) on IS topics.
            initial_topics: topic values replacing the defaults at t = 0 (must pass contracts).
            wall_clock: keep the periods in real time and report deadline misses.
            stop_when: predicate on the topic values checked after every instant; true ends the run.
            stop_on_violation: end the run at the first φ_safe violation.
            initial_modes: module name -> "AC" or "SC" at t = 0 (default SC, Figure 5's OE0). A run
                that resumes a mission mid-way (the AC handed control long before) may start a
                module in AC; the start check then also requires TTF2D to be false on the first
                observation: with the state in φ_safe and not in TTF2D, Theorem 4.1's AC-mode
                invariant holds at t = 0 (else `UnsafeStartError`).
            overtime: seconds the run may go on past `until` to finish the SC episodes open there
                (P2b: after every SC episode φ_safer is reached again and the AC gets control
                back). While some module's SC is in control and its DM has not withheld a
                hand-back since that take-over, the run continues, up to `until + overtime`; it
                ends at the first instant where no module is in that state. A withheld hand-back
                counts as the episode's end: φ_safer held, and only the faulted AC's missing valid
                proposal kept the SC in control. ``Trace.horizon_ns`` keeps `until`, so figures can
                be taken over the horizon alone. Default 0: end at `until`.
        """
        if not overtime >= 0:
            raise ConfigError("overtime", f"must be >= 0 s, got {overtime}")
        return _Run(
            self,
            to_ns(until, "until"),
            inputs,
            initial_topics or {},
            wall_clock,
            stop_when,
            stop_on_violation,
            initial_modes or {},
            to_ns(overtime, "overtime"),
        ).execute()


def simulate(
    system: RTASystem,
    until: float,
    *,
    plant: ContinuousPlant | None = None,
    rng: np.random.Generator | None = None,
    record_topics: bool = True,
    **run_kwargs: Any,
) -> Trace:
    """`Executor(system, plant=plant, rng=rng).run(until, **run_kwargs)` in simulated time."""
    return Executor(system, plant=plant, rng=rng, record_topics=record_topics).run(
        until, **run_kwargs
    )


class _Run:
    """The mutable configuration (L, OE, ct, FN, Topics) of one run."""

    def __init__(
        self,
        ex: Executor,
        until_ns: int,
        inputs: Iterable,
        initial: Mapping[str, Any],
        wall_clock: bool,
        stop_when: Any,
        stop_on_violation: bool,
        initial_modes: Mapping[str, str] = {},
        overtime_ns: int = 0,
    ):
        sysm = ex.system
        self.ex, self.sys, self.until_ns = ex, sysm, until_ns
        self.horizon_ns, self.overtime_ns = until_ns, overtime_ns
        self.wall, self.stop_when, self.stop_on_violation = wall_clock, stop_when, stop_on_violation
        self.trace = Trace(modules=tuple(m.name for m in sysm.modules))
        self.topics: dict[str, np.ndarray] = {n: t.default for n, t in sysm.topics.items()}
        for name, v in initial.items():
            if name not in sysm.topics:
                raise ConfigError("initial_topics", f"unknown topic '{name}'")
            arr, why = sysm.topics[name].admit(v)
            if arr is None:
                raise ConfigError(
                    f"initial_topics['{name}']", f"refused by the topic contract: {why}"
                )
            self.topics[name] = arr
        env_ok = sysm.inputs - (set(ex.plant.publishes) if ex.plant else set())
        sched = []
        for k, item in enumerate(inputs):
            try:
                t, name, v = item
            except (TypeError, ValueError):
                raise ConfigError(
                    "inputs", f"entry {k} must be (time_s, topic, value), got {item!r}"
                ) from None
            if name not in env_ok:
                raise ConfigError(
                    "inputs",
                    f"entry {k}: topic '{name}' is not an environment input "
                    f"(IS = {sorted(env_ok)})",
                )
            t_ns = to_ns(t, f"inputs[{k}].time")
            if t_ns < 0:
                raise ConfigError(
                    "inputs", f"entry {k}: time {t} s is before the run starts (t = 0)"
                )
            sched.append((t_ns, k, name, v))
        self.inputs = sorted(sched)
        self.L: dict[str, Any] = {}
        self.OE: dict[str, bool] = {}
        self.mode: dict[str, str] = {}
        for e in ex._entries:
            self.L[e.node.name] = SC if e.kind == "dm" else e.node.initial_state()
            if e.kind in ("ac", "sc"):
                self.OE[e.node.name] = e.kind == "sc"  # OE0: SC enabled, AC disabled
        names = {m.name for m in sysm.modules}
        for name, mode in initial_modes.items():
            if name not in names:
                raise ConfigError(
                    "initial_modes", f"no module named '{name}' (have {sorted(names)})"
                )
            if mode not in (AC, SC):
                raise ConfigError(f"initial_modes['{name}']", f"must be 'AC' or 'SC', got {mode!r}")
        for m in sysm.modules:
            self.mode[m.name] = initial_modes.get(m.name, SC)
            self.L[m.dm_name] = self.mode[m.name]
            self.OE[m.ac.name] = self.mode[m.name] == AC
            self.OE[m.sc.name] = self.mode[m.name] == SC
        self.trace.initial_modes = dict(self.mode)
        self.trace.horizon_ns = until_ns
        # module -> time of its latest take-over by the SC (t = 0 for a module starting in SC)
        self.sc_since: dict[str, int] = {n: 0 for n, md in self.mode.items() if md == SC}
        # module -> True from an AC fault until the AC's next valid proposal (the hand-back guard)
        self.ac_suspect: dict[str, bool] = {m.name: False for m in sysm.modules}
        self.next_ns = [0 for _ in ex._entries]
        self.x = ex.plant.initial_state() if ex.plant else None
        self.outside: dict[str, bool] = {}
        self.unknown: dict[
            str, str
        ] = {}  # topic -> plant/sensor whose latest observation was refused
        self.ct = 0
        self.stopped = False
        self.t0_wall = 0.0

    # --------------------------------------------------------------------------- helpers
    def _record(self, name: str, value: np.ndarray) -> None:
        if self.ex.record_topics:
            self.trace.samples.append((self.ct, name, tuple(np.ravel(value).tolist())))

    def _publish(self, source: str, name: str, value: Any, *, observation: bool = False) -> bool:
        """Write one value through the topic contract; False (and traced) when refused.

        observation: the value is the plant's (a plant/sensor node, or the continuous plant). Its
        topic then keeps the old value but counts as unknown until an observation is admitted
        again: DMs reading it take SC, and φ_safe is not judged on the stale value."""
        arr, why = self.sys.topics[name].admit(value)
        if arr is None:
            self.trace.add(
                self.ct,
                DROPPED_PUBLISH,
                source,
                f"'{source}' -> '{name}' dropped: {why}",
                node=source,
                topic=name,
                value=_safe_list(value),
                reason=why,
            )
            if observation:
                self.unknown[name] = source
            return False
        self.unknown.pop(name, None)
        self.topics[name] = arr
        self._record(name, arr)
        return True

    def _set_mode(self, m: RTAModule, new: str, reason: str, state: Any) -> None:
        old = self.mode[m.name]
        if new == old:
            return
        self.mode[m.name] = new
        if new == SC:
            self.sc_since[m.name] = self.ct
        self.L[m.dm_name] = new
        self.OE[m.ac.name] = new == AC
        self.OE[m.sc.name] = new == SC
        self.trace.add(
            self.ct,
            SWITCH,
            m.name,
            f"{old} -> {new} ({reason})",
            state,
            **{"from": old, "to": new, "reason": reason},
        )

    def _check_safe(
        self, where: str, view: Mapping[str, np.ndarray], x: np.ndarray | None, t_ns: int
    ) -> None:
        p = self.ex.plant
        unknown = set(self.unknown) - set(
            p.publishes if p is not None else ()
        )  # `view` has the truth
        for m in self.sys.modules:
            if m.phi_safe is None:
                continue
            why, st = where, _try_state(m, view)
            stale = [t for t in m.subscribes if t in unknown]
            try:
                ok = not stale and bool(m.is_safe(view))
            except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
                ok, why = False, f"{where}; phi_safe raised {type(exc).__name__}: {exc}"
            if stale:
                why = f"{where}; observation on {stale} refused: state unknown"
            self._flag(m.name, ok, st, why, t_ns, module=m.name)
        if p is not None and p.phi_safe is not None and x is not None:
            ok, why = _plant_safe(p, x)
            self._flag(
                p.name, ok, x, where if why is None else f"{where}; {why}", t_ns, module=p.name
            )

    def _flag(self, source: str, ok: bool, state: Any, where: str, t_ns: int, **data: Any) -> None:
        was_out = self.outside.get(source, False)
        if not ok and not was_out:
            self.outside[source] = True
            self.trace.add(
                t_ns, VIOLATION, source, f"left φ_safe ({where})", state, where=where, **data
            )
            if self.stop_on_violation:
                self.stopped = True
        elif ok and was_out:
            self.outside[source] = False
            self.trace.add(
                t_ns, VIOLATION_END, source, f"back in φ_safe ({where})", state, where=where, **data
            )

    def _advance_plant(self, t_to: int) -> None:
        p = self.ex.plant
        if p is None or t_to <= self.ct:
            return
        u = {n: self.topics[n] for n in p.subscribes}
        dt = (t_to - self.ct) / 1e9
        has_checks = p.phi_safe is not None or any(m.phi_safe is not None for m in self.sys.modules)
        steps = p.substeps(self.x, u, dt)
        while True:
            try:
                elapsed, x = next(steps)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 (the plant's own code: stop loudly, with the trace)
                self._plant_failed("dynamics", exc)
            self.x = x
            if has_checks:
                t_ns = min(t_to, self.ct + round(elapsed * 1e9))
                self._check_safe("trajectory", self._true_view(), x, t_ns)
                if self.stopped:
                    self.ct = t_ns
                    return

    def _true_view(self) -> dict[str, np.ndarray]:
        """The topics with the plant's current observation written in unchecked (NaN where it
        cannot be coerced): what φ_safe is judged on, so a refused or stale observation cannot hide
        a violation."""
        view = dict(self.topics)
        if self.ex.plant is not None:
            view.update(self._observation(self.x, coerce=True))
        return view

    def _plant_failed(self, what: str, exc: Exception) -> None:
        """The simulated world itself failed (its dynamics or observe raised): not a fault the RTA
        can contain; raise NodeError naming the plant, with the trace so far."""
        err = NodeError(
            self.ex.plant.name,
            f"{what} raised {type(exc).__name__}: {exc} at t = {self.ct / 1e9} s",
        )
        err.trace = self._finish()
        raise err from exc

    def _observation(self, x: np.ndarray, coerce: bool = False) -> dict:
        """The plant's observation of x; with `coerce`, typed per topic but unchecked (NaN where a
        value cannot be coerced), for judging φ_safe on the truth."""
        try:
            obs = self.ex.plant.observation(x)
        except Exception as exc:  # noqa: BLE001 (the plant's own code: stop loudly, with the trace)
            self._plant_failed("observe", exc)
        if not coerce:
            return dict(obs)
        out = {}
        for k, v in obs.items():
            arr, _ = self.sys.topics[k].coerce(v)
            out[k] = arr if arr is not None else np.full(self.sys.topics[k].shape, np.nan)
        return out

    # ----------------------------------------------------------------------- node steps
    def _fire(self, e: _Entry) -> None:
        name = e.node.name
        self.trace.steps[name] = self.trace.steps.get(name, 0) + 1
        if e.kind == "dm":
            m = e.module
            d = m.decide(self.mode[m.name], self.topics, self.unknown, not self.ac_suspect[m.name])
            if d.withheld:
                w = self.trace.withheld_handbacks
                w[m.name] = w.get(m.name, 0) + 1
                self.trace.last_withheld_ns[m.name] = self.ct
            if d.reason is not None:
                self._set_mode(m, d.mode, d.reason, d.state)
            if d.fault is not None:
                self.trace.add(
                    self.ct,
                    CONTAINED_FAULT,
                    m.dm_name,
                    d.fault,
                    d.state,
                    node=m.dm_name,
                    module=m.name,
                    in_control=False,
                )
            return
        # copies: a node can change only its own outputs, never another node's view of a topic
        inputs = {t: self.topics[t].copy() for t in e.node.subscribes}
        try:
            new_state, outputs = e.node.step(self.L[name], inputs)
        except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
            self._node_raised(e, exc)
            return
        self.L[name] = new_state  # Figure 5: the local state advances whatever OE says
        try:
            outputs = dict(outputs or {})
            extra = set(outputs) - set(e.node.publishes)
            if extra:
                raise NodeError(name, f"returned undeclared topics {sorted(extra)}")
        except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
            self._node_raised(e, exc)
            return
        if e.kind == "plain":
            for t, v in outputs.items():
                self._publish(name, t, v, observation=e.node.role in ("plant", "sensor"))
            return
        own = e.module.ac_contracts if e.kind == "ac" and e.module is not None else {}
        if not self.OE[name]:
            if outputs:
                self.trace.ignored_publishes[name] = self.trace.ignored_publishes.get(name, 0) + 1
            if e.kind == "ac" and self.ac_suspect[e.module.name]:
                # the hand-back guard: a disabled AC's step is a valid proposal when it offers
                # every output and every contract on them admits it (nothing is published)
                self.ac_suspect[e.module.name] = not (
                    set(outputs) == set(e.node.publishes)
                    and all(self._admissible(t, v, own) for t, v in outputs.items())
                )
            return
        admitted, refused = {}, []
        for t, v in outputs.items():
            arr, why = self.sys.topics[t].admit(v)
            if arr is not None and t in own:
                why = own[t].violation(arr)
                if why is not None:
                    arr, why = None, f"AC contract: {why}"
            if arr is None:
                refused.append((t, v, why))
            else:
                admitted[t] = arr
        if refused:
            st = _try_state(e.module, self.topics)
            for t, v, why in refused:
                self.trace.add(
                    self.ct,
                    DROPPED_PUBLISH,
                    name,
                    f"'{name}' -> '{t}' dropped: {why}",
                    st,
                    node=name,
                    topic=t,
                    value=_safe_list(v),
                    reason=why,
                )
            self._controller_fault(e, f"published out of contract on {[r[0] for r in refused]}")
            return
        for t, arr in admitted.items():
            self.topics[t] = arr
            self._record(t, arr)

    def _admissible(self, topic: str, value: Any, own: Mapping) -> bool:
        """Would the topic's contract and the AC's own contract (if any) admit ``value``?"""
        arr, _ = self.sys.topics[topic].admit(value)
        return arr is not None and (topic not in own or own[topic].violation(arr) is None)

    def _node_raised(self, e: _Entry, exc: Exception) -> None:
        detail = f"raised {type(exc).__name__}: {exc}"
        if e.kind == "plain":
            err = NodeError(e.node.name, f"{detail} at t = {self.ct / 1e9} s")
            err.trace = self._finish()
            raise err from exc
        self._controller_fault(e, detail, exc)

    def _controller_fault(self, e: _Entry, detail: str, exc: Exception | None = None) -> None:
        m = e.module
        st = _try_state(m, self.topics)
        if e.kind == "sc":
            self.trace.add(
                self.ct, SC_FAULT, e.node.name, detail, st, node=e.node.name, module=m.name
            )
            err = SafeControllerError(
                f"safe controller '{e.node.name}' of module '{m.name}' {detail} "
                f"at t = {self.ct / 1e9} s; run stopped"
            )
            err.trace = self._finish()
            if exc is not None:
                raise err from exc
            raise err
        self.trace.add(
            self.ct,
            CONTAINED_FAULT,
            e.node.name,
            detail,
            st,
            node=e.node.name,
            module=m.name,
            in_control=self.mode[m.name] == AC,
        )
        self.ac_suspect[m.name] = True
        if self.mode[m.name] == AC:
            self._set_mode(m, SC, "ac_fault", st)

    # ------------------------------------------------------------------------- main loop
    def _wait_until(self, t_ns: int) -> None:
        if self.wall:
            delay = self.t0_wall + t_ns / 1e9 - _time.monotonic()
            if delay > 0:
                _time.sleep(delay)

    def _late(self, e: _Entry, t_sched: int) -> None:
        if not self.wall:
            return
        now = _time.monotonic() - self.t0_wall
        deadline = (t_sched + e.node.period_ns) / 1e9
        if now > deadline:
            st = None if e.module is None else _try_state(e.module, self.topics)
            self.trace.add(
                t_sched,
                DEADLINE_MISS,
                e.node.name,
                f"finished {now - deadline:.6f} s after its deadline",
                st,
                node=e.node.name,
                scheduled_s=t_sched / 1e9,
                lateness_s=now - deadline,
            )
            if e.kind == "dm" and self.mode[e.module.name] == AC:
                self._set_mode(e.module, SC, "dm_deadline_miss", _try_state(e.module, self.topics))

    def _order(self, fn: list[int]) -> list[int]:
        """Plant/sensor nodes (group 0) first in declaration order; the rest in group order, or
        uniformly permuted among themselves when the executor has an rng."""
        ents = self.ex._entries
        world = [i for i in fn if ents[i].group == 0]
        rest = [i for i in fn if ents[i].group != 0]
        if self.ex.rng is not None:
            rest = [rest[i] for i in self.ex.rng.permutation(len(rest))]
        return world + rest

    def _instant(self, first: bool) -> None:
        ents = self.ex._entries
        fn = [i for i, t in enumerate(self.next_ns) if t == self.ct]
        for i in fn:
            self.next_ns[i] += ents[i].node.period_ns
        if first:
            g0 = [i for i in fn if ents[i].group == 0]
            for i in self._order(g0):
                self._fire(ents[i])
                self._late(ents[i], self.ct)
            self._start_check()
            fn = [i for i in fn if ents[i].group != 0]
        for i in self._order(fn):
            self._fire(ents[i])
            self._late(ents[i], self.ct)

    def _start_check(self) -> None:
        """Theorem 4.1 needs φ_Inv at t = 0: every module's φ_safe (judged on the plant's true
        observation) and the plant's own φ_safe must hold, and the plant's first observation must
        have been admitted (else the DMs would decide on topic defaults, not on the plant)."""
        p = self.ex.plant
        if self.unknown:
            t, source = next(iter(self.unknown.items()))
            raise UnsafeStartError(
                source,
                self.x if p is not None and source == p.name else None,
                f"has an initial observation on '{t}' that the topic contract refuses",
            )
        view = self._true_view()
        checked = [m.name for m in self.sys.modules if m.phi_safe is not None]
        skipped = [m.name for m in self.sys.modules if m.phi_safe is None]
        if p is not None:
            (checked if p.phi_safe is not None else skipped).append(p.name)
        self.trace.checked, self.trace.unchecked = tuple(checked), tuple(skipped)
        self.trace.add(
            0,
            START_CHECK,
            "executor",
            "φ_safe checked at t = 0 for "
            + (", ".join(checked) or "nothing")
            + ("; skipped (no φ_safe): " + ", ".join(skipped) if skipped else ""),
            checked=checked,
            skipped=skipped,
        )
        for m in self.sys.modules:
            if m.phi_safe is not None:
                try:
                    ok = bool(m.is_safe(view))
                except Exception:  # noqa: BLE001 (fault containment: any error counts as unsafe)
                    ok = False
                if not ok:
                    raise UnsafeStartError(m.name, _try_state(m, view))
            if self.mode[m.name] == AC:
                d = m.decide(AC, view, self.unknown)
                if d.mode != AC:
                    raise UnsafeStartError(
                        m.name,
                        d.state,
                        "starts in AC mode where TTF2D holds (or the DM cannot decide: "
                        f"{d.fault or 'ttf2d'})",
                    )
        if p is not None and p.phi_safe is not None and not _plant_safe(p, self.x)[0]:
            raise UnsafeStartError(p.name, self.x)

    def _write_plant(self) -> None:
        if self.ex.plant is not None:
            for k, v in self._observation(self.x).items():
                self._publish(self.ex.plant.name, k, v, observation=True)

    def execute(self) -> Trace:
        self.t0_wall = _time.monotonic()
        self.trace.start_ns = 0
        first = True
        if not self.ex._entries:
            raise ConfigError("Executor", "the system has no nodes to run")
        while not self.stopped:
            t_next = min(self.next_ns)
            if self.inputs:
                t_next = min(t_next, self.inputs[0][0])
            if t_next >= self.until_ns:
                if self.until_ns == self.horizon_ns and self.overtime_ns and self._sc_open():
                    self.until_ns = self.horizon_ns + self.overtime_ns
                    continue
                break
            self._advance_plant(t_next)  # time-progress step
            if self.stopped:
                break
            self.ct = t_next
            self._wait_until(self.ct)
            self._write_plant()
            while self.inputs and self.inputs[0][0] == self.ct:  # environment inputs
                _, _, name, v = self.inputs.pop(0)
                arr, why = self.sys.topics[name].admit(v)
                if arr is None:
                    self.trace.add(
                        self.ct,
                        REFUSED_INPUT,
                        "environment",
                        f"input on '{name}' refused: {why}",
                        topic=name,
                        value=_safe_list(v),
                        reason=why,
                    )
                else:
                    self.topics[name] = arr
                    self._record(name, arr)
            if min(self.next_ns) == self.ct:
                self._instant(first and self.ct == 0)
                first = False
            self._check_safe("event", self._true_view(), self.x, self.ct)
            if self.stop_when is not None and self.stop_when(self.topics):
                self.stopped = True
            if self.ct >= self.horizon_ns and not self._sc_open():
                self.stopped = True  # in overtime: every SC episode open at `until` has ended
        if not self.stopped:
            self._advance_plant(self.until_ns)
            if not self.stopped:
                self.ct = max(self.ct, self.until_ns)
        return self._finish()

    def _sc_open(self) -> bool:
        """Whether some module's SC is in control with no hand-back withheld since it took over."""
        return any(
            md == SC and not self.trace.withheld_since(n, self.sc_since.get(n, 0))
            for n, md in self.mode.items()
        )

    def _finish(self) -> Trace:
        self.trace.end_ns = self.ct
        self.trace.final_topics = dict(self.topics)
        self.trace.final_states = dict(self.L)
        if self.x is not None:
            self.trace.final_states[self.ex.plant.name] = self.x
        return self.trace


def _safe_list(v: Any) -> Any:
    try:
        return np.asarray(v, dtype=float).ravel().tolist()
    except (TypeError, ValueError):
        return repr(v)


def _plant_safe(p: ContinuousPlant, x: np.ndarray) -> tuple[bool, str | None]:
    """(plant.phi_safe(x), None), or (False, why) for a non-finite x or a predicate that fails."""
    if not np.all(np.isfinite(x)):
        return False, "non-finite plant state"
    try:
        return truth(p.phi_safe(x), "plant.phi_safe"), None
    except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
        return False, f"plant.phi_safe raised {type(exc).__name__}: {exc}"


def _try_state(m: RTAModule, topics: Mapping[str, np.ndarray]) -> np.ndarray | None:
    try:
        return m.state(topics)
    except Exception:  # noqa: BLE001 (fault containment: any error counts as unsafe)
        return None
