"""`RTAShield`: a gymnasium wrapper that puts an RTA module between an agent and its environment.

    import gymnasium, hjreach.gym
    env = hjreach.gym.RTAShield(gymnasium.make("hjreach/MountainCarCliff-v0"), "mountaincar.h5")
    obs, info = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(agent(obs))      # or env.step(agent): called inside
    info["rta"]  # {"mode": "AC"|"SC", "reason": ..., "switch": ..., "switches": n, "fault": ...}
    env.save_mcap("episode.mcap")                          # the episode's trace (Foxglove)

The agent is the module's advanced controller (AC): the action passed to `step` is its proposal.
The safe controller (SC) is the artifact's optimal-control table unless another is given. The
decision module (DM) is `hjreach.rta.module.RTAModule.decide` (Figure 4, with its fault
containment) of a real module built by `hjreach.rta.rta(..., artifact=...)`, so P1a/P1b and the
artifact checks (Δ, recorded periods, output contract ⊆ the input set Reach ranged over) apply.

Timing: one env step lasts `ac_period` (the artifact's time unit; the agent acts every step).
Step k (time t = k·ac_period) is one instant of the executor (`hjreach.rta.executor`, Figure 5,
default same-instant order), on the observation x_k the env returned last:

1. DM, when t is a multiple of Δ: SC -> AC iff PhiSafer(x_k); AC -> SC iff TTF2D(x_k). A DM that
   cannot decide (non-finite or refused observation, a predicate that raises) takes SC.
2. AC: the agent's proposal (an action, or a callable `obs -> action` evaluated here). If the AC
   is in control and the proposal raises or is refused by the actuator contract (NaN, wrong shape,
   outside the artifact's input box), nothing of it is applied and the module switches to SC at
   once (reason "ac_fault"); while the SC is in control the proposal is ignored (a raise is still
   traced as a contained fault). After a fault the DM hands back only once a later proposal was
   valid (the executor's hand-back guard, `hjreach.rta.module`).
3. SC, when t is a multiple of its period: computes from x_k (always, as its local state advances
   whatever OE says); if in control its command is applied. An SC that raises, or publishes out of
   contract while in control, raises `SafeControllerError` (with `.trace`).
4. The env steps with the last admitted command (held between publishes, as the executor's topic
   is); φ_safe is checked on the new observation.

`tests/test_shield.py` runs the same episodes through this wrapper and through the executor
(`gym_node` plant) and compares the switch sequences.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from hjreach.errors import ConfigError, SafeControllerError
from hjreach.rta import AC, SC, Node, RTASystem, Topic, Trace, UnsafeStartError, rta
from hjreach.rta.node import to_ns
from hjreach.rta.trace import (
    CONTAINED_FAULT,
    DROPPED_PUBLISH,
    SC_FAULT,
    START_CHECK,
    SWITCH,
    VIOLATION,
    VIOLATION_END,
)
from hjreach.sets import Ball, Box

OBS = "obs"


class RTAShield(gymnasium.Wrapper):
    """Runtime assurance for a gymnasium env: the agent's action is the AC, the DM decides.

    Args:
        env: the environment (Box observation and Box action spaces).
        artifact: a path to an artifact, or a loaded one (`hjreach.rta.load_artifact`, or any object
            with delta, ac_period, sc_period, input_set, phi_safer, ttf2d and, for the default SC,
            control).
        sc: the safe controller: None (the artifact's control table), a callable
            `state -> action`, or a `Node` subscribing to "obs" and publishing the action topic.
        ac_period: run-time seconds per env step (the agent acts every step); default the
            artifact's AC period (converted to seconds: an artifact in plant steps,
            `time_unit == "step"`, states `plant_step`, its step's length in seconds).
        delta: the DM period Δ in seconds, a multiple of ac_period; default the artifact's.
        sc_period: the SC's period in seconds, a multiple of ac_period and <= Δ; default ac_period.
        state_of: obs -> the DM's state vector (default: the observation itself).
        phi_safe: the safe set (default: the artifact's, if it encodes one); checked on every
            observation, reported in info["rta"]["safe"] and traced as violations.
        check_start: refuse (UnsafeStartError) a reset outside φ_safe, as the executor does.
        record: keep every topic value in the trace (for MCAP export; off for fast training).
        name: the module's name in the trace.
    """

    def __init__(
        self,
        env: gymnasium.Env,
        artifact: Any,
        sc: Callable | Node | None = None,
        *,
        ac_period: float | None = None,
        delta: float | None = None,
        sc_period: float | None = None,
        state_of: Callable[[Any], Any] | None = None,
        phi_safe: Callable[[np.ndarray], Any] | None = None,
        check_start: bool = True,
        record: bool = True,
        name: str = "shield",
    ):
        super().__init__(env)
        if isinstance(artifact, (str, Path)):
            from hjreach.rta import load_artifact

            artifact = load_artifact(artifact)
        self.artifact = artifact
        box = env.observation_space
        if not isinstance(box, gymnasium.spaces.Box):
            raise ConfigError("RTAShield.env", f"needs a Box observation space, got {box!r}")
        aspace = env.action_space
        if not isinstance(aspace, gymnasium.spaces.Box):
            raise ConfigError("RTAShield.env", f"needs a Box action space, got {aspace!r}")
        input_set = getattr(artifact, "input_set", None)
        if not isinstance(input_set, (Box, Ball)):
            raise ConfigError(
                "RTAShield.artifact", f"records no input set (Box/Ball), got {input_set!r}"
            )
        if int(np.prod(aspace.shape)) != input_set.ndim:
            raise ConfigError(
                "RTAShield.env.action_space",
                f"has shape {aspace.shape} but the "
                f"artifact's input set has {input_set.ndim} entries",
            )
        action = str(getattr(artifact, "input_topic", None) or "action")
        self.action_topic = action
        self._action_shape, self._action_dtype = aspace.shape, aspace.dtype
        self._obs_t = Topic(OBS, default=np.zeros(box.shape))
        self._act_t = Topic(
            action,
            default=np.asarray(input_set.center, dtype=float).reshape(aspace.shape),
            assumes=input_set,
        )
        scale = _seconds_per_unit(artifact)
        ac_period = float(artifact.ac_period * scale if ac_period is None else ac_period)
        delta = float(artifact.delta * scale if delta is None else delta)
        sc_period = ac_period if sc_period is None else float(sc_period)
        self._ac_ns = to_ns(ac_period, "RTAShield.ac_period")
        self._delta_ns = to_ns(delta, "RTAShield.delta")
        self._sc_ns = to_ns(sc_period, "RTAShield.sc_period")
        if self._ac_ns <= 0:
            raise ConfigError("RTAShield.ac_period", f"must be > 0, got {ac_period}")
        for what, ns, val in (
            ("delta", self._delta_ns, delta),
            ("sc_period", self._sc_ns, sc_period),
        ):
            if ns <= 0 or ns % self._ac_ns:
                raise ConfigError(
                    f"RTAShield.{what}",
                    f"must be a positive multiple of ac_period = "
                    f"{ac_period} (the shield acts only at env steps), got {val}",
                )
        self._pending: Any = None
        self._raw_obs: Any = None
        ac_node = Node(
            "agent",
            ac_period,
            (OBS,),
            (action,),
            self._agent_step,
            None,
            "controller",
            {OBS: self._obs_t, action: self._act_t},
        )
        sc_node = self._sc_node(sc, sc_period, state_of)
        topic_state_of = None if state_of is None else (lambda topics, f=state_of: f(topics[OBS]))
        self.module = rta(
            name,
            ac_node,
            sc_node,
            delta,
            artifact=artifact,
            phi_safe=phi_safe,
            state_of=topic_state_of,
        )
        self.system = RTASystem([self.module], topics=[self._obs_t, self._act_t])
        self.check_start, self.record = bool(check_start), bool(record)
        self.name = name
        self.trace = Trace(modules=(name,))
        self.episodes = 0
        self._reset_state()

    # ------------------------------------------------------------------------- the two nodes
    def _agent_step(self, state: Any, inputs: Any) -> tuple[Any, dict]:
        """N_ac: publishes the agent's proposal (a callable is evaluated on the observation here)."""
        a = self._pending
        if callable(a):
            a = a(self._raw_obs)
        return state, {self.action_topic: a}

    def _sc_node(self, sc: Any, period: float, state_of: Callable | None) -> Node:
        action = self.action_topic
        topics = {OBS: self._obs_t, action: self._act_t}
        if isinstance(sc, Node):
            if sc.subscribes != (OBS,) or sc.publishes != (action,):
                raise ConfigError(
                    "RTAShield.sc",
                    f"a Node SC must subscribe to ('{OBS}',) and publish "
                    f"('{action}',), got {sc.subscribes} -> {sc.publishes}",
                )
            if sc.period_ns != self._sc_ns:
                raise ConfigError(
                    "RTAShield.sc",
                    f"the SC node runs every {sc.period} s but sc_period is {period}",
                )
            return sc
        if sc is None:
            control = getattr(self.artifact, "control", None)
            if not callable(control):
                raise ConfigError("RTAShield.sc", "the artifact has no control table: give sc=")
            law = control
        elif callable(sc):
            law = sc
        else:
            raise ConfigError("RTAShield.sc", f"expected None, a callable or a Node, got {sc!r}")
        to_state = (lambda o: o) if state_of is None else state_of

        def sc_step(state: Any, inputs: Any) -> tuple[Any, dict]:
            s = np.asarray(to_state(inputs[OBS]), dtype=float).ravel()
            return state, {action: np.asarray(law(s), dtype=float).reshape(-1)}

        return Node("SC", period, (OBS,), (action,), sc_step, None, "controller", topics)

    # ------------------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        self._k = 0
        self._mode = SC
        self._ac_suspect = False  # the executor's hand-back guard (hjreach.rta.module)
        self._reason = "initial"
        self._switches = 0
        self._topics: dict[str, np.ndarray] = {
            OBS: self._obs_t.default,
            self.action_topic: self._act_t.default,
        }
        self._unknown: set[str] = set()
        self._from = "default"
        self._sc_state = self.module.sc.initial_state()
        self._outside = False

    @property
    def mode(self) -> str:
        """Who is in control now: "AC" (the agent) or "SC"."""
        return self._mode

    def _t(self) -> int:
        return self._k * self._ac_ns

    def _sample(self, topic: str, value: Any) -> None:
        if self.record:
            self.trace.samples.append(
                (self._t(), topic, tuple(np.ravel(np.asarray(value, dtype=float)).tolist()))
            )

    def _set_mode(self, new: str, reason: str, state: Any) -> None:
        if new == self._mode:
            return
        self.trace.add(
            self._t(),
            SWITCH,
            self.name,
            f"{self._mode} -> {new} ({reason})",
            state,
            **{"from": self._mode, "to": new, "reason": reason},
        )
        self._mode, self._reason = new, reason
        self._switches += 1

    def _state(self) -> np.ndarray | None:
        try:
            return self.module.state(self._topics)
        except Exception:  # noqa: BLE001 (a state_of that fails only loses the state in the trace)
            return None

    def _observe(self, obs: Any) -> tuple[bool | None, np.ndarray]:
        """Publish the env's observation on "obs" (through its contract); judge φ_safe on it."""
        self._raw_obs = obs
        arr, why = _admit(self._obs_t, obs)
        if arr is None:
            self.trace.add(
                self._t(),
                DROPPED_PUBLISH,
                "env",
                f"'env' -> '{OBS}' dropped: {why}",
                node="env",
                topic=OBS,
                reason=why,
            )
            self._unknown.add(OBS)
            truth, _ = self._obs_t.coerce(obs)
            view = {OBS: truth if truth is not None else np.full(self._obs_t.shape, np.nan)}
        else:
            self._unknown.discard(OBS)
            self._topics[OBS] = arr
            self._sample(OBS, arr)
            view = {OBS: arr}
        try:
            safe = self.module.is_safe(view)
        except Exception:  # noqa: BLE001 (fault containment: a failing φ_safe counts as unsafe)
            safe = False
        return safe, view[OBS]

    def _flag(self, safe: bool | None, state: Any) -> None:
        if safe is None:
            return
        if not safe and not self._outside:
            self._outside = True
            self.trace.add(
                self._t(),
                VIOLATION,
                self.name,
                "left φ_safe (trajectory)",
                state,
                where="trajectory",
                module=self.name,
            )
        elif safe and self._outside:
            self._outside = False
            self.trace.add(
                self._t(),
                VIOLATION_END,
                self.name,
                "back in φ_safe (trajectory)",
                state,
                where="trajectory",
                module=self.name,
            )

    # --------------------------------------------------------------------------- gymnasium
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset the env; the module starts in SC (the first step's DM may hand over to the AC)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_state()
        self.trace = Trace(modules=(self.name,))
        self.episodes += 1
        checked = self.module.phi_safe is not None
        self.trace.checked = (self.name,) if checked else ()
        self.trace.unchecked = () if checked else (self.name,)
        self.trace.add(
            0,
            START_CHECK,
            "shield",
            f"φ_safe checked at t = 0 for {self.name}"
            + (
                ""
                if self.check_start
                else " (a start outside it is not refused: check_start=False)"
            )
            if checked
            else f"φ_safe checked at t = 0 for nothing; skipped (no φ_safe): {self.name}",
            checked=list(self.trace.checked),
            skipped=list(self.trace.unchecked),
        )
        safe, x = self._observe(obs)
        if OBS in self._unknown:
            raise UnsafeStartError(
                "env",
                None,
                f"has an initial observation on '{OBS}' that the topic contract refuses",
            )
        if self.check_start and safe is False:
            raise UnsafeStartError(self.name, x)
        info = dict(info)
        info["rta"] = self._info(None, None, None, safe, dm=False)
        return obs, info

    def step(self, action: Any):
        """One instant of the module (DM every Δ, AC, SC), then one env step. See the module doc."""
        t = self._t()
        m = self.module
        switch = fault = None
        dm = t % self._delta_ns == 0
        if dm:
            d = m.decide(self._mode, self._topics, self._unknown, not self._ac_suspect)
            if d.withheld:
                w = self.trace.withheld_handbacks
                w[self.name] = w.get(self.name, 0) + 1
                self.trace.last_withheld_ns[self.name] = t
            if d.reason is not None:
                self._set_mode(d.mode, d.reason, d.state)
                switch = d.reason
            if d.fault is not None:
                fault = d.fault
                self.trace.add(
                    t,
                    CONTAINED_FAULT,
                    m.dm_name,
                    d.fault,
                    d.state,
                    node=m.dm_name,
                    module=self.name,
                    in_control=False,
                )
        # AC-step: the agent's proposal
        self._pending = action
        proposal, ac_fault = None, None
        try:
            _, out = m.ac.step(None, {OBS: self._topics[OBS].copy()})
            proposal = out[self.action_topic]
        except Exception as exc:  # noqa: BLE001 (fault containment: the agent's code raised)
            ac_fault = f"raised {type(exc).__name__}: {exc}"
        finally:
            self._pending = None
        if ac_fault is None and self._mode == AC:
            arr, why = _admit(self._act_t, proposal)
            if arr is None:
                self.trace.add(
                    t,
                    DROPPED_PUBLISH,
                    m.ac.name,
                    f"'{m.ac.name}' -> '{self.action_topic}' dropped: {why}",
                    self._state(),
                    node=m.ac.name,
                    topic=self.action_topic,
                    value=_plain(proposal),
                    reason=why,
                )
                ac_fault = f"published out of contract on ['{self.action_topic}']"
            else:
                self._topics[self.action_topic] = arr
                self._from = AC
                self._sample(self.action_topic, arr)
        elif ac_fault is None:
            self.trace.ignored_publishes[m.ac.name] = (
                self.trace.ignored_publishes.get(m.ac.name, 0) + 1
            )
            if self._ac_suspect:  # a valid proposal while disabled re-arms the hand-back
                self._ac_suspect = _admit(self._act_t, proposal)[0] is None
        if ac_fault is not None:
            self._ac_suspect = True
            fault = ac_fault
            st = self._state()
            self.trace.add(
                t,
                CONTAINED_FAULT,
                m.ac.name,
                ac_fault,
                st,
                node=m.ac.name,
                module=self.name,
                in_control=self._mode == AC,
            )
            if self._mode == AC:
                self._set_mode(SC, "ac_fault", st)
                switch = "ac_fault"
        # SC-step
        if t % self._sc_ns == 0:
            self._sc_fire(t)
        # the plant: one env step with the last admitted command
        cmd = self._topics[self.action_topic]
        obs, reward, terminated, truncated, info = self.env.step(
            np.asarray(cmd, dtype=self._action_dtype).reshape(self._action_shape)
        )
        self._k += 1
        self.trace.end_ns = self._t()
        self.trace.steps[m.dm_name] = self.trace.steps.get(m.dm_name, 0) + int(dm)
        safe, x = self._observe(obs)
        self._sample("reward", [float(reward)])
        self._flag(safe, x)
        info = dict(info)
        info["rta"] = self._info(switch, fault, proposal, safe, dm=dm, command=cmd)
        return obs, reward, terminated, truncated, info

    def _sc_fire(self, t: int) -> None:
        m = self.module
        try:
            self._sc_state, out = m.sc.step(self._sc_state, {OBS: self._topics[OBS].copy()})
            value = dict(out or {})[self.action_topic]
        except Exception as exc:  # noqa: BLE001 (an SC fault stops the run loudly)
            self._sc_failed(t, f"raised {type(exc).__name__}: {exc}", exc)
        if self._mode != SC:
            return
        arr, why = _admit(self._act_t, value)
        if arr is None:
            self._sc_failed(t, f"published out of contract on ['{self.action_topic}']: {why}")
        self._topics[self.action_topic] = arr
        self._from = SC
        self._sample(self.action_topic, arr)

    def _sc_failed(self, t: int, detail: str, exc: Exception | None = None) -> None:
        m = self.module
        self.trace.add(
            t, SC_FAULT, m.sc.name, detail, self._state(), node=m.sc.name, module=self.name
        )
        self.trace.end_ns = t
        err = SafeControllerError(
            f"safe controller '{m.sc.name}' of shield '{self.name}' {detail} at "
            f"step {self._k} (t = {t / 1e9} s); episode stopped"
        )
        err.trace = self.trace
        if exc is not None:
            raise err from exc
        raise err

    def _info(
        self,
        switch: str | None,
        fault: str | None,
        proposal: Any,
        safe: bool | None,
        *,
        dm: bool,
        command: Any = None,
    ) -> dict:
        return {
            "mode": self._mode,
            "reason": self._reason,
            "switch": switch,
            "switches": self._switches,
            "fault": fault,
            "command_from": self._from,
            "dm_step": dm,
            "step": self._k,
            "agent_action": None if proposal is None else _plain(proposal),
            "action": None if command is None else np.asarray(command, dtype=float).tolist(),
            "safe": safe,
        }

    # ------------------------------------------------------------------------------ traces
    def save_mcap(self, path: str | Path) -> Path:
        """Write the current (or last) episode's trace as MCAP (channels: hjreach.rta.mcap_export)."""
        return self.trace.to_mcap(path)

    def modes(self) -> list[tuple[int, str, str]]:
        """The episode's switches as (env step, to-mode, reason)."""
        return [
            (e.time_ns // self._ac_ns, e.data["to"], e.data["reason"])
            for e in self.trace.switches(self.name)
        ]


def _seconds_per_unit(artifact: Any) -> float:
    """Run-time seconds per unit of the artifact's times (1 for "s"; plant_step for "step")."""
    if getattr(artifact, "time_unit", "s") == "step":
        step = getattr(artifact, "plant_step", None)
        if step is None or not step > 0:
            raise ConfigError(
                "RTAShield.artifact", "counts time in plant steps but states no plant_step"
            )
        return float(step)
    return 1.0


def _admit(topic: Topic, value: Any) -> tuple[np.ndarray | None, str | None]:
    """`topic.admit(value)`, with a fast path for the common case (a finite float array of the
    topic's shape, inside a Box contract without predicate) that accepts only what `admit` accepts;
    anything else goes through `admit` itself (so refusals and their reasons are the runtime's)."""
    if type(value) is np.ndarray and value.dtype.kind == "f" and value.shape == topic.shape:
        xs = value.ravel().tolist()
        c = topic.contract
        if all(math.isfinite(v) for v in xs) and (
            c is None
            or (
                c.predicate is None
                and isinstance(c.set, Box)
                and len(xs) == c.set.ndim
                and all(lo <= v <= hi for v, lo, hi in zip(xs, c.set.lo, c.set.hi))
            )
        ):
            arr = value.astype(topic.dtype)
            arr.setflags(write=False)
            return arr, None
    return topic.admit(value)


def _plain(v: Any) -> Any:
    try:
        return np.asarray(v, dtype=float).ravel().tolist()
    except (TypeError, ValueError):
        return repr(v)


def mountaincar_shield(
    env: gymnasium.Env | None = None, artifact: str | Path | None = None, **kwargs: Any
) -> RTAShield:
    """The cliff mountain car behind the shipped artifact's RTA module (SC = its control table).

    Checks that the env's cliff is the one the artifact's sets were made for.
    """
    from hjreach.gym.envs import make_cliff_env
    from hjreach.resources import data_file
    from hjreach.rta import load_artifact

    path = Path(artifact) if artifact is not None else data_file("mountaincar_default.h5")
    art = load_artifact(path)
    if art.model != "mountaincar":
        raise ConfigError("artifact", f"is for model {art.model!r}, not 'mountaincar'", source=path)
    env = make_cliff_env(cliff=float(art.params["cliff"])) if env is None else env
    cliff = getattr(env.unwrapped, "cliff", None)
    if cliff is None or float(cliff) != float(art.params["cliff"]):
        raise ConfigError(
            "env.cliff",
            f"the env's cliff is {cliff} but the artifact was made for {art.params['cliff']}",
            source=path,
        )
    return RTAShield(env, art, **kwargs)
