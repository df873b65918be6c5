"""Nodes: periodic input-output state-transition systems (SOTER §3.1, Figure 3).

A node is (name, inputs I, outputs O, transition T, calendar C) with I ∩ O = ∅. Its transition is a
plain function over an explicit local state::

    step(state, inputs) -> (new_state, outputs)

`inputs` is a read-only mapping topic name -> numpy array (the values of I at the step's time);
`outputs` is a dict over (a subset of) O; a topic left out is simply not published this step. The
calendar is periodic from t0 = 0: the node steps at 0, δ, 2δ, ... (δ = `period`, seconds).

Declaring a node reads like Figure 3::

    @node(period=0.01, subscribes=[LocalPosition, NextWaypoint], publishes=[Control], init=0)
    def MotionPrimitive(state, inputs):
        return state + 1, {"Control": ...}

`subscribes`/`publishes` take `Topic` objects or topic names. A small class works too: pass an
object with `init()` (initial local state) and `step(state, inputs)` methods::

    MotionPrimitive = node(period=0.01, subscribes=[...], publishes=[...])(MyController())

`role` orders nodes that are due at the same instant (see `hjreach.rta.executor`): "plant" and
"sensor" nodes fire first, then decision modules, then controllers and "app" nodes.

Time is exact: periods are converted once to integer nanoseconds (`to_ns`, rounded to the
nearest ns), so 0.01 s and Δ = 0.1 s coincide exactly every tenth step.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hjreach.errors import ConfigError, HjreachError
from hjreach.rta.topics import Topic

NS_PER_S = 1_000_000_000
ROLES = ("plant", "sensor", "app", "controller")
StepFn = Callable[[Any, Mapping[str, Any]], tuple[Any, Mapping[str, Any]]]


def to_ns(seconds: float, what: str = "time") -> int:
    """Seconds -> integer nanoseconds (rounded to the nearest ns: 0.01 s -> 10_000_000 exactly)."""
    try:
        x = float(seconds) * NS_PER_S
    except (TypeError, ValueError):
        raise ConfigError(what, f"expected a number of seconds, got {seconds!r}") from None
    if not np.isfinite(x):
        raise ConfigError(what, f"must be finite, got {seconds!r}")
    return round(x)


def to_s(ns: int) -> float:
    """Integer nanoseconds -> seconds (for display; the calendar itself stays in integers)."""
    return ns / NS_PER_S


class NodeError(HjreachError):
    """A node is declared wrongly, or a plain node (plant, sensor, app) raised during a run."""

    def __init__(self, node: str, detail: str):
        self.node, self.detail = node, detail
        super().__init__(f"node '{node}': {detail}")


def _names(items: Iterable[str | Topic], what: str, node: str) -> tuple[tuple[str, ...], dict]:
    names: list[str] = []
    decls: dict[str, Topic] = {}
    for it in items:
        if isinstance(it, Topic):
            names.append(it.name)
            decls[it.name] = it
        elif isinstance(it, str) and it:
            names.append(it)
        else:
            raise NodeError(node, f"{what} entries must be Topic objects or names, got {it!r}")
    if len(set(names)) != len(names):
        raise NodeError(node, f"{what} lists a topic twice: {names}")
    return tuple(names), decls


@dataclass(frozen=True)
class Node:
    """A periodic node. Build with `node(...)` (decorator) or directly.

    Attributes:
        name: unique node name.
        period: δ(N) in seconds (> 0); `period_ns` is the exact integer value used by the calendar.
        subscribes: input topic names I(N).
        publishes: output topic names O(N); disjoint from `subscribes`.
        step: `step(state, inputs) -> (state, outputs)`.
        init: initial local state l0, or a zero-argument callable returning it (called per run).
        role: "plant" | "sensor" | "app" | "controller" (only affects same-instant order).
        topics: Topic declarations given with the node (name -> Topic), merged by the system.
    """

    name: str
    period: float
    subscribes: tuple[str, ...]
    publishes: tuple[str, ...]
    step: StepFn
    init: Any = None
    role: str = "app"
    topics: Mapping[str, Topic] = field(default_factory=dict, compare=False, repr=False)
    period_ns: int = field(default=0, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("Node.name", f"must be a non-empty string, got {self.name!r}")
        ns = to_ns(self.period, f"node '{self.name}'.period")
        if ns <= 0:
            raise NodeError(self.name, f"period must be > 0 s, got {self.period!r}")
        object.__setattr__(self, "period_ns", ns)
        for what in ("subscribes", "publishes"):  # built directly with lists: store tuples
            names = tuple(getattr(self, what))
            if not all(isinstance(t, str) and t for t in names) or len(set(names)) != len(names):
                raise NodeError(
                    self.name, f"{what} must be distinct topic names, got {list(names)}"
                )
            object.__setattr__(self, what, names)
        if self.role not in ROLES:
            raise NodeError(self.name, f"role must be one of {ROLES}, got {self.role!r}")
        both = set(self.subscribes) & set(self.publishes)
        if both:
            raise NodeError(
                self.name,
                f"inputs and outputs must be disjoint (I ∩ O = ∅), both contain {sorted(both)}",
            )
        if not callable(self.step):
            raise NodeError(self.name, "step must be callable as step(state, inputs)")

    def initial_state(self) -> Any:
        """l0: `init()` if `init` is callable, else `init` itself."""
        return self.init() if callable(self.init) else self.init


def node(
    *,
    period: float,
    subscribes: Iterable[str | Topic] = (),
    publishes: Iterable[str | Topic] = (),
    init: Any = None,
    name: str | None = None,
    role: str = "app",
) -> Callable[[Any], Node]:
    """Decorator: turn `step(state, inputs) -> (state, outputs)` (or an object with `init()` and
    `step(state, inputs)`) into a `Node`. The node's name defaults to the function's/class's name."""

    def wrap(body: Any) -> Node:
        if callable(getattr(body, "step", None)):
            step, l0 = body.step, (body.init if callable(getattr(body, "init", None)) else init)
            default_name = type(body).__name__
        elif callable(body):
            step, l0 = body, init
            default_name = getattr(body, "__name__", None)
        else:
            raise NodeError(
                str(name), f"@node needs a function or an object with step(), got {body!r}"
            )
        nm = name or default_name
        if not nm:
            raise ConfigError("node.name", "give name= (the body has no __name__)")
        subs, d1 = _names(subscribes, "subscribes", nm)
        pubs, d2 = _names(publishes, "publishes", nm)
        return Node(nm, period, subs, pubs, step, l0, role, {**d1, **d2})

    return wrap
