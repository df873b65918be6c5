"""Topics: named, typed channels with a default value and an optional `assumes` contract.

SOTER §3.1: a topic is a pair (e, v) of a unique name and its current value. Here a topic is also
*typed* (a numpy dtype and the shape of its default) and may carry an `assumes` contract:

    admits(v)  <=>  v has the topic's shape, every entry is finite,
                    v ∈ S (the declared Box/Ball, if any) and predicate(v) (if any).

The declared set is what the well-formedness check reasons with (the output contract of an RTA
module must imply the input set its reachability analysis ranged over: `S ⊆ input_set`); the
predicate is an extra run-time filter that no implication check can see.

The executor applies contracts in two places (Figure 5 plus §4 "Input-Output Contracts"):
- an environment input that the contract does not admit is not admitted (recorded, topic unchanged);
- a publish that the contract does not admit (NaN included) is dropped, recorded, and the topic
  keeps its old value.

Example (Figure 3, line 2)::

    Control = Topic("Control", default=[0.0], assumes=Box([-1.0], [1.0]))
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hjreach.errors import ConfigError
from hjreach.sets import Ball, Box

SetLike = Box | Ball
Predicate = Callable[[np.ndarray], bool]


def truth(value: Any, what: str) -> bool:
    """A predicate's answer as a bool; raises ValueError unless it is one boolean.

    Accepted: a bool / numpy bool, or an integer 0 or 1, possibly wrapped in a one-element array.
    Refused (so the caller treats the state as unsafe): several values, and floats, because
    `bool(nan)` is True and a predicate that returns a NaN "score" must not count as "safe".
    """
    arr = np.asarray(value)
    if arr.size != 1:
        raise ValueError(f"{what} returned {arr.size} values for one state (expected one bool)")
    if arr.dtype.kind == "b":
        return bool(arr.reshape(()))
    if arr.dtype.kind in "iu" and int(arr.reshape(())) in (0, 1):
        return bool(arr.reshape(()))
    raise ValueError(f"{what} returned {value!r} ({arr.dtype}), not a bool")


@dataclass(frozen=True)
class Contract:
    """An `assumes` contract: v ∈ set (Box or Ball, may be None) and predicate(v) (may be None)."""

    set: SetLike | None = None
    predicate: Predicate | None = None

    def violation(self, value: np.ndarray) -> str | None:
        """None if the contract admits `value`, else a short reason (for the trace)."""
        flat = np.ravel(value)
        if self.set is not None:
            if flat.size != self.set.ndim:
                return f"value has {flat.size} entries but the declared set has {self.set.ndim}"
            if not self.set.contains(flat.astype(float)):
                return f"value {flat.tolist()} outside the declared set {self.set.to_dict()}"
        if self.predicate is not None:
            try:
                ok = truth(self.predicate(value), "the contract predicate")
            except Exception as exc:  # noqa: BLE001 (fault containment: any error counts as unsafe)
                return f"predicate raised or gave no bool: {type(exc).__name__}: {exc}"
            if not ok:
                return f"value {flat.tolist()} fails the contract predicate"
        return None


@dataclass(frozen=True, eq=False)
class Topic:
    """A typed topic: `name`, `default` value, numpy `dtype`, optional `assumes` contract.

    Args:
        name: unique topic name.
        default: initial value (Topics0 in §3.3); its shape is the topic's shape. It must satisfy
            the contract itself.
        dtype: numpy dtype every value is converted to (float64 unless told).
        assumes: a Box/Ball (the declared set), or a full `Contract`, or None.
        predicate: optional extra condition `predicate(value) -> bool`.
    """

    name: str
    default: np.ndarray
    dtype: np.dtype = field(default=np.dtype(np.float64))
    contract: Contract | None = None

    def __init__(
        self,
        name: str,
        default: Any,
        *,
        dtype: Any = np.float64,
        assumes: SetLike | Contract | None = None,
        predicate: Predicate | None = None,
    ):
        if not isinstance(name, str) or not name:
            raise ConfigError("Topic.name", f"must be a non-empty string, got {name!r}")
        dt = np.dtype(dtype)
        if dt.kind not in "biuf":
            raise ConfigError(f"Topic '{name}'.dtype", f"must be numeric or bool, got {dt}")
        if isinstance(assumes, Contract):
            contract = Contract(assumes.set, predicate or assumes.predicate)
        elif assumes is None and predicate is None:
            contract = None
        elif assumes is None or isinstance(assumes, (Box, Ball)):
            contract = Contract(assumes, predicate)
        else:
            raise ConfigError(
                f"Topic '{name}'.assumes",
                f"expected a Box, Ball or Contract, got {type(assumes).__name__}",
            )
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "dtype", dt)
        object.__setattr__(self, "contract", contract)
        d = np.array(default, dtype=dt)
        d.setflags(write=False)
        object.__setattr__(self, "default", d)
        why = self.violation(d)
        if why is not None:
            raise ConfigError(
                f"Topic '{name}'.default", f"is not admitted by its own contract: {why}"
            )

    def __eq__(self, other: object) -> bool:
        """Same name, dtype, shape, default and contract (two declarations of one topic agree)."""
        if not isinstance(other, Topic):
            return NotImplemented
        return self is other or (
            self.name == other.name
            and self.dtype == other.dtype
            and self.shape == other.shape
            and np.array_equal(self.default, other.default)
            and self.contract == other.contract
        )

    def __hash__(self) -> int:
        return hash((self.name, self.dtype.str, self.shape))

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of every value (that of the default)."""
        return self.default.shape

    @property
    def declared_set(self) -> SetLike | None:
        """The contract's Box/Ball (what implication checks reason with), or None."""
        return None if self.contract is None else self.contract.set

    def coerce(self, value: Any) -> tuple[np.ndarray | None, str | None]:
        """(read-only array, None) if `value` has this topic's type, else (None, reason).

        A conversion that changes a value is refused, not rounded: 0.7 or NaN published on an
        integer or bool topic must not arrive as 0, True or INT_MIN."""
        try:
            raw = np.asarray(value)
            with np.errstate(invalid="ignore", over="ignore"):
                arr = np.array(raw, dtype=self.dtype)
        except (TypeError, ValueError, OverflowError) as exc:
            return None, f"cannot convert to {self.dtype}: {exc}"
        if raw.dtype.kind in "fc" and self.dtype.kind in "biu" and not np.array_equal(arr, raw):
            return None, f"{np.ravel(raw).tolist()} is not exactly representable as {self.dtype}"
        if arr.shape != self.shape:
            if arr.size == self.default.size:
                arr = arr.reshape(self.shape)
            else:
                return None, f"shape {arr.shape} but topic '{self.name}' has shape {self.shape}"
        arr.setflags(write=False)
        return arr, None

    def violation(self, value: np.ndarray) -> str | None:
        """None if `value` (already coerced) is admitted, else why not. Non-finite is never admitted."""
        if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            return f"non-finite value {np.ravel(value).tolist()}"
        if self.contract is not None:
            return self.contract.violation(value)
        return None

    def admit(self, value: Any) -> tuple[np.ndarray | None, str | None]:
        """Coerce and check: (value, None) when admitted, (None, reason) when refused."""
        arr, why = self.coerce(value)
        if arr is None:
            return None, why
        why = self.violation(arr)
        return (None, why) if why is not None else (arr, None)


def topic(name: str, default: Any, **kwargs: Any) -> Topic:
    """Shorthand for `Topic(name, default, ...)` (reads like Figure 3: `topic NextWaypoint : coord`)."""
    return Topic(name, default, **kwargs)
