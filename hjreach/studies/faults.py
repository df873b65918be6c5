"""Seeded fault injectors that wrap an advanced controller (AC), for campaigns and tests (numpy only).

An AC here is any callable ``ac(state) -> control`` (1-D arrays). A fault is described by a
JSON-able :class:`FaultSpec` (kind, onset, kind-specific parameters drawn from a seeded generator by
:func:`sample_fault`) and turned into a fresh, stateful wrapper by :func:`inject`. Before its onset
(a number of AC calls) every wrapper returns the AC's own output; from the onset on:

=============  =====================================================================================
kind           output from the onset on
=============  =====================================================================================
none           the AC's output (the control group)
bias           clip(u + b, box): a constant offset b (a fraction of the box's half-width per axis)
frozen         the AC's output at the onset call, forever
nan            NaN in every component (a publish the output contract must refuse)
delay          the AC's output from ``lag`` calls before (the first ``lag`` calls repeat the oldest)
random         uniform in the input box, from the fault's own seeded generator
bang_bang      the box vertex furthest along ``toward`` (e.g. full throttle toward a cliff)
adversary      the box vertex minimising ∇V(s)ᵀ G(s) u (the AC's output where V is flat)
exception      raises :class:`InjectedFault` (a crashing AC)
=============  =====================================================================================

The adversary is the worst case the DM was designed against: with ṡ = f(s) + G(s) u it pushes the
state down the gradient of V (the value table of the reach problem "leave φ_safe", V ≤ 0 inside the
set that can leave), i.e. u_i = lo_i if (Gᵀ∇V)_i > 0 else hi_i. ∇V is taken by central differences
of the table lookup with the grid spacing, so it needs only lookups, never the solver. Where the
table gives no direction (Gᵀ∇V = 0 on a plateau) it returns the AC's own output where V > level
(deep inside, where a finite-horizon value is capped: the adversary lets the AC bring the state to
where V has a slope, then pushes down it; a constant push toward the failure set from there only
rocks the mountain car in its valley) and pushes along ``toward`` where V ≤ level or off the table
(it has got where it wanted: keep going out).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.sets import Box

Controller = Callable[[np.ndarray], np.ndarray]

FAULT_KINDS: tuple[str, ...] = (
    "none",
    "bias",
    "frozen",
    "nan",
    "delay",
    "random",
    "bang_bang",
    "adversary",
    "exception",
)

#: Kinds after which the AC still drives toward its goal (or stops publishing, so the SC drives):
#: with runtime assurance the goal must be reached in these. The others (a frozen or random output,
#: pushing toward the failure set) may keep the module alternating between AC and SC forever.
#: A bias counts only up to the scenario's `FaultContext.progress_bias` (see allows_progress).
PROGRESS_KINDS: frozenset[str] = frozenset({"none", "bias", "delay", "nan", "exception"})


class InjectedFault(RuntimeError):
    """Raised by an AC wrapped with the 'exception' fault: a simulated crash of the AC."""


@dataclass(frozen=True)
class FaultSpec:
    """A fault to inject: its kind, the AC call index at which it starts, kind-specific parameters.

    params: bias -> {"bias": [..]}; delay -> {"lag": int}; random -> {"seed": int}; others -> {}.
    """

    kind: str
    onset: int = 0
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(
                "fault.kind", f"unknown fault {self.kind!r}; choose from {list(FAULT_KINDS)}"
            )
        if int(self.onset) != self.onset or self.onset < 0:
            raise ConfigError("fault.onset", f"must be a non-negative integer, got {self.onset!r}")

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "onset": int(self.onset), "params": dict(self.params)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FaultSpec:
        return cls(str(d["kind"]), int(d.get("onset", 0)), dict(d.get("params", {})))


@dataclass(frozen=True)
class FaultContext:
    """What the injectors need to know about the module (not about the AC).

    input_box: the output topic's contract box (the set Reach ranged over).
    toward: a direction in control space for 'bang_bang' (e.g. [-1] = toward a cliff on the left).
    value: V(state) -> float, the DM's value-table lookup, for 'adversary'.
    control_matrix: G(state) -> (n, m) array, ∂ṡ/∂u, for 'adversary'.
    spacing: per-axis finite-difference step for ∇V (the table's grid spacing), for 'adversary'.
    level: V ≤ level is where the adversary is heading (TTF2D's level); on a plateau there (or off
    the table, where lookups give NaN) it pushes along `toward`.
    progress_bias: the largest bias (fraction of the half-width) that still "allows progress"; a
    property of the scenario, measured there (see allows_progress).
    """

    input_box: Box
    toward: tuple[float, ...] | None = None
    value: Callable[[np.ndarray], float] | None = None
    control_matrix: Callable[[np.ndarray], np.ndarray] | None = None
    spacing: tuple[float, ...] | None = None
    level: float = 0.0
    progress_bias: float = 0.5

    def vertex(self, direction: np.ndarray) -> np.ndarray:
        """argmax over the box of direction·u (ties -> the box centre on that axis)."""
        lo, hi = np.asarray(self.input_box.lo), np.asarray(self.input_box.hi)
        d = np.asarray(direction, dtype=float)
        return np.where(d > 0, hi, np.where(d < 0, lo, 0.5 * (lo + hi)))

    def value_gradient(self, state: np.ndarray) -> np.ndarray:
        """Central-difference ∇V(state) with the context's spacing."""
        if self.value is None or self.spacing is None:
            raise ConfigError("FaultContext", "the 'adversary' fault needs value and spacing")
        s = np.asarray(state, dtype=float)
        g = np.empty_like(s)
        for i, h in enumerate(self.spacing):
            e = np.zeros_like(s)
            e[i] = h
            g[i] = (float(self.value(s + e)) - float(self.value(s - e))) / (2.0 * h)
        return g

    def descent_control(self, state: np.ndarray) -> np.ndarray | None:
        """The box vertex minimising ∇V(s)ᵀ G(s) u (drives V down as fast as the box allows), or
        None where V gives no descent direction (off the table, or Gᵀ∇V = 0 on a flat part)."""
        if self.control_matrix is None:
            raise ConfigError("FaultContext", "the 'adversary' fault needs control_matrix")
        grad = self.value_gradient(state)
        if not np.all(np.isfinite(grad)):
            return None
        slope = np.asarray(self.control_matrix(state), dtype=float).T @ grad
        return self.vertex(-slope) if np.any(slope) else None


def allows_progress(spec: FaultSpec, ctx: FaultContext) -> bool:
    """Whether the faulty AC still lets the module reach its goal: the kind is in PROGRESS_KINDS
    and, for a bias, |b_i| <= ctx.progress_bias · half-width_i on every axis (a larger bias can
    leave the AC too weak in one direction to make progress between the SC's interventions)."""
    if spec.kind not in PROGRESS_KINDS:
        return False
    if spec.kind == "bias":
        box = ctx.input_box
        half = 0.5 * (np.asarray(box.hi) - np.asarray(box.lo))
        b = np.abs(np.asarray(spec.params["bias"], dtype=float))
        return bool(np.all(b <= ctx.progress_bias * half + 1e-12))
    return True


def sample_fault(
    kind: str, rng: np.random.Generator, ctx: FaultContext, *, onset_max: int = 50
) -> FaultSpec:
    """Draw a fault of the given kind: onset ~ U{0..onset_max}, parameters from rng.

    bias: b_i = ±U(0.2, 0.6)·half-width_i; delay: lag ~ U{2..12} calls; random: a fresh seed.
    """
    if kind not in FAULT_KINDS:
        raise ConfigError("fault.kind", f"unknown fault {kind!r}; choose from {list(FAULT_KINDS)}")
    onset = 0 if kind == "none" else int(rng.integers(0, onset_max + 1))
    half = 0.5 * (np.asarray(ctx.input_box.hi) - np.asarray(ctx.input_box.lo))
    params: dict[str, Any] = {}
    if kind == "bias":
        mag = rng.uniform(0.2, 0.6, size=half.shape)
        sign = rng.choice([-1.0, 1.0], size=half.shape)
        params["bias"] = [float(x) for x in sign * mag * half]
    elif kind == "delay":
        params["lag"] = int(rng.integers(2, 13))
    elif kind == "random":
        params["seed"] = int(rng.integers(0, 2**31 - 1))
    elif kind == "bang_bang" and ctx.toward is None:
        raise ConfigError("FaultContext.toward", "the 'bang_bang' fault needs a direction")
    return FaultSpec(kind, onset, params)


class FaultyController:
    """A stateful wrapper ac' = fault(ac): call it like the AC. Make a fresh one per episode."""

    def __init__(self, spec: FaultSpec, ac: Controller, ctx: FaultContext):
        self.spec, self.ac, self.ctx = spec, ac, ctx
        self.calls = 0
        self._frozen: np.ndarray | None = None
        self._history: deque[np.ndarray] = deque(maxlen=int(spec.params.get("lag", 0)) + 1)
        self._rng = np.random.default_rng(int(spec.params.get("seed", 0)))
        lo, hi = np.asarray(ctx.input_box.lo), np.asarray(ctx.input_box.hi)
        self._lo, self._hi = lo, hi

    @property
    def active(self) -> bool:
        """Whether the fault has started (the last call was at or after the onset)."""
        return self.spec.kind != "none" and self.calls > self.spec.onset

    def __call__(self, state: np.ndarray) -> np.ndarray:
        k = self.calls
        self.calls += 1
        kind = self.spec.kind
        faulty = kind != "none" and k >= self.spec.onset
        if kind == "exception" and faulty:
            raise InjectedFault(f"injected AC exception at call {k}")
        if kind in ("nan", "random", "bang_bang", "adversary") and faulty:
            if kind == "nan":
                return np.full(self._lo.shape, np.nan)
            if kind == "random":
                return self._rng.uniform(self._lo, self._hi)
            if kind == "bang_bang":
                return self.ctx.vertex(np.asarray(self.ctx.toward, dtype=float))
            s = np.asarray(state, dtype=float)
            u = self.ctx.descent_control(s)
            if u is not None:
                return u
            if self.ctx.toward is not None and not float(self.ctx.value(s)) > self.ctx.level:
                return self.ctx.vertex(
                    np.asarray(self.ctx.toward, dtype=float)
                )  # at the bottom: push out
            # flat table inside: behave like the AC (which brings the state to where V has a slope)
        u = np.asarray(self.ac(state), dtype=float).reshape(-1)
        if kind == "delay":
            self._history.append(u)
            return self._history[0] if faulty else u
        if not faulty:
            return u
        if kind == "bias":
            return np.clip(
                u + np.asarray(self.spec.params["bias"], dtype=float), self._lo, self._hi
            )
        if kind == "frozen":
            if self._frozen is None:
                self._frozen = u
            return self._frozen
        return u


def inject(spec: FaultSpec, ac: Controller, ctx: FaultContext) -> FaultyController:
    """A fresh wrapper applying `spec` to `ac` (its own call counter, history and generator)."""
    return FaultyController(spec, ac, ctx)
