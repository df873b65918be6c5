"""Plants for simulation: a continuous plant integrated between events, or a discrete-step env node.

`ContinuousPlant` is the physical world in simulated time. Between two executor events it is
integrated with its inputs held (zero-order hold: the plant sees the last value published on each
of its `subscribes` topics), in sub-steps of at most `substep` seconds; the executor checks φ_safe
after every sub-step, so a breach between samples is found. At every event time its observation is
written to its `publishes` topics (through their contracts) before any node fires. Give either

    derivative(x, inputs) -> dx/dt          (integrated with classic RK4), or
    advance(x, inputs, dt) -> x(t + dt)     (e.g. a closed-form flow map),

where `inputs` maps topic name -> numpy array. `observe(x)` maps the plant state to topic values;
by default the state itself is published on the single topic in `publishes`.

`gym_node` wraps a Gymnasium-style environment (reset/step, duck-typed: no gymnasium import) as a
discrete-step plant *node* with role "plant": at its first activation (t = 0) it publishes the
reset observation; at each later activation it steps the env with the current action topic and
publishes the new observation (and optionally reward / terminated). After termination it publishes
nothing more; use `stop_when` in the executor to end the run.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.rta.node import Node

Inputs = Mapping[str, np.ndarray]


@dataclass(frozen=True)
class ContinuousPlant:
    """A continuous-time plant. See the module docstring.

    Attributes:
        x0: initial state.
        subscribes: command topics it reads (held between events).
        publishes: topics its observation is written to at every event.
        derivative / advance: the dynamics (exactly one of them).
        observe: x -> {topic: value}; default {publishes[0]: x}.
        phi_safe: optional extra safety check on the plant state itself (besides modules' φ_safe).
        substep: largest integration / checking step, seconds.
        name: used as the trace source.
    """

    x0: Any
    subscribes: Sequence[str]
    publishes: Sequence[str]
    derivative: Callable[[np.ndarray, Inputs], Any] | None = None
    advance: Callable[[np.ndarray, Inputs, float], Any] | None = None
    observe: Callable[[np.ndarray], Mapping[str, Any]] | None = None
    phi_safe: Callable[[np.ndarray], Any] | None = None
    substep: float = 1e-3
    name: str = "plant"

    def __post_init__(self) -> None:
        if (self.derivative is None) == (self.advance is None):
            raise ConfigError(f"plant '{self.name}'", "give exactly one of derivative= or advance=")
        if not (self.substep > 0):
            raise ConfigError(f"plant '{self.name}'.substep", f"must be > 0, got {self.substep}")
        if self.observe is None and len(self.publishes) != 1:
            raise ConfigError(
                f"plant '{self.name}'.observe",
                f"give observe= when publishing on {len(self.publishes)} topics",
            )
        object.__setattr__(self, "subscribes", tuple(self.subscribes))
        object.__setattr__(self, "publishes", tuple(self.publishes))

    def initial_state(self) -> np.ndarray:
        """x(0) as a fresh float array (a run never mutates x0)."""
        return np.array(self.x0, dtype=float)

    def observation(self, x: np.ndarray) -> Mapping[str, Any]:
        """Topic values the plant state x shows the nodes (`observe(x)`, or x on the one topic)."""
        return {self.publishes[0]: x} if self.observe is None else self.observe(x)

    def substeps(
        self, x: np.ndarray, inputs: Inputs, dt: float
    ) -> Iterator[tuple[float, np.ndarray]]:
        """Yield (elapsed seconds, state) after each sub-step of the interval [0, dt]."""
        if dt <= 0:
            return
        n = max(1, int(np.ceil(dt / self.substep - 1e-9)))
        h = dt / n
        for k in range(1, n + 1):
            if self.advance is not None:
                x = np.asarray(self.advance(x, inputs, h), dtype=float)
            else:
                f = self.derivative
                k1 = np.asarray(f(x, inputs), dtype=float)
                k2 = np.asarray(f(x + 0.5 * h * k1, inputs), dtype=float)
                k3 = np.asarray(f(x + 0.5 * h * k2, inputs), dtype=float)
                k4 = np.asarray(f(x + h * k3, inputs), dtype=float)
                x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            yield k * h, x


def gym_node(
    env: Any,
    *,
    action_topic: str,
    obs_topic: str,
    name: str = "env",
    period: float = 1.0,
    seed: int | None = None,
    reward_topic: str | None = None,
    terminated_topic: str | None = None,
) -> Node:
    """A Gymnasium-style env as a discrete-step plant node (role "plant"). See the module docstring.

    Local state: {"env", "obs", "started", "done", "reward", "steps"}; `env.reset(seed=seed)` is
    called when a run starts (the node's `init`).
    """
    dtype = getattr(getattr(env, "action_space", None), "dtype", None)
    pubs = [obs_topic] + [t for t in (reward_topic, terminated_topic) if t]

    def init() -> dict:
        obs, _info = env.reset(seed=seed)
        return {
            "env": env,
            "obs": np.asarray(obs),
            "started": False,
            "done": False,
            "reward": 0.0,
            "steps": 0,
        }

    def step(state: dict, inputs: Inputs) -> tuple[dict, dict]:
        if state["done"]:
            return state, {}
        if not state["started"]:
            out = {obs_topic: state["obs"]}
            state = {**state, "started": True}
        else:
            a = (
                np.asarray(inputs[action_topic], dtype=dtype)
                if dtype is not None
                else inputs[action_topic]
            )
            obs, r, term, trunc, _info = env.step(a)
            state = {
                **state,
                "obs": np.asarray(obs),
                "done": bool(term or trunc),
                "reward": state["reward"] + float(r),
                "steps": state["steps"] + 1,
            }
            out = {obs_topic: state["obs"]}
            if reward_topic:
                out[reward_topic] = float(r)
            if terminated_topic:
                out[terminated_topic] = bool(term)
        return state, out

    return Node(name, period, (action_topic,), tuple(pubs), step, init, "plant")
