"""Input and contract sets: axis-aligned boxes and Euclidean balls (numpy only).

Used by the solver (control and disturbance sets, whose support function gives the optimal input in
closed form), by topic contracts in the runtime (membership and implication between sets) and by
the artifact (the input set that Reach(s, *, t) ranged over). Keep this module free of jax.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hjreach.errors import ConfigError

_TOL = 1e-12


def _vec(name: str, v: Any) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(v, dtype=float))
    if arr.ndim != 1:
        raise ConfigError(name, f"expected a 1-D vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, f"entries must be finite, got {arr.tolist()}")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class Box:
    """The box {u : lo <= u <= hi} (componentwise)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __init__(self, lo: Any, hi: Any):
        lo_t, hi_t = _vec("Box.lo", lo), _vec("Box.hi", hi)
        if len(lo_t) == 1 and len(hi_t) > 1:
            lo_t = lo_t * len(hi_t)
        if len(hi_t) == 1 and len(lo_t) > 1:
            hi_t = hi_t * len(lo_t)
        if len(lo_t) != len(hi_t):
            raise ConfigError("Box", f"lo has {len(lo_t)} entries but hi has {len(hi_t)}")
        if any(a > b for a, b in zip(lo_t, hi_t)):
            raise ConfigError("Box", f"lo {list(lo_t)} must be <= hi {list(hi_t)}")
        object.__setattr__(self, "lo", lo_t)
        object.__setattr__(self, "hi", hi_t)

    @classmethod
    def symmetric(cls, bound: Any) -> Box:
        """The box [-bound, bound]."""
        b = np.abs(np.atleast_1d(np.asarray(bound, dtype=float)))
        return cls(-b, b)

    @property
    def ndim(self) -> int:
        return len(self.lo)

    @property
    def center(self) -> np.ndarray:
        return (np.asarray(self.lo) + np.asarray(self.hi)) / 2

    @property
    def half_width(self) -> np.ndarray:
        return (np.asarray(self.hi) - np.asarray(self.lo)) / 2

    def contains(self, x: Any, tol: float = 0.0) -> bool | np.ndarray:
        """Membership; NaN is never inside. Accepts one point (d,) or a batch (..., d)."""
        x = np.asarray(x, dtype=float)
        inside = (x >= np.asarray(self.lo) - tol) & (x <= np.asarray(self.hi) + tol)
        out = np.all(inside, axis=-1)
        return bool(out) if np.ndim(out) == 0 else out

    def max_norm(self) -> float:
        """max ||u||_2 over the box (attained at a vertex)."""
        return float(np.linalg.norm(np.maximum(np.abs(self.lo), np.abs(self.hi))))

    def is_subset_of(self, other: SetLike) -> bool:
        """True iff every point of this box lies in `other` (exact for Box and Ball)."""
        if self.ndim != other.ndim:
            return False
        if isinstance(other, Box):
            return all(
                a >= c - _TOL and b <= d + _TOL
                for a, b, c, d in zip(self.lo, self.hi, other.lo, other.hi)
            )
        # farthest vertex from the ball's centre
        c = np.asarray(other.center)
        far = np.maximum(np.abs(np.asarray(self.lo) - c), np.abs(np.asarray(self.hi) - c))
        return float(np.linalg.norm(far)) <= other.radius + _TOL

    def to_dict(self) -> dict:
        return {"type": "box", "lo": list(self.lo), "hi": list(self.hi)}


@dataclass(frozen=True)
class Ball:
    """The Euclidean ball {u : ||u - center|| <= radius}."""

    center: tuple[float, ...]
    radius: float

    def __init__(self, center: Any, radius: float):
        c = _vec("Ball.center", center)
        r = float(radius)
        if not np.isfinite(r) or r < 0:
            raise ConfigError("Ball.radius", f"must be finite and >= 0, got {radius}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", r)

    @property
    def ndim(self) -> int:
        return len(self.center)

    def contains(self, x: Any, tol: float = 0.0) -> bool | np.ndarray:
        x = np.asarray(x, dtype=float)
        d = np.linalg.norm(x - np.asarray(self.center), axis=-1)
        out = d <= self.radius + tol  # NaN compares False: never inside
        return bool(out) if np.ndim(out) == 0 else out

    def max_norm(self) -> float:
        return float(np.linalg.norm(self.center)) + self.radius

    def is_subset_of(self, other: SetLike) -> bool:
        """True iff the ball lies inside `other` (exact for Box and Ball)."""
        if self.ndim != other.ndim:
            return False
        c = np.asarray(self.center)
        if isinstance(other, Ball):
            return (
                float(np.linalg.norm(c - np.asarray(other.center))) + self.radius
                <= other.radius + _TOL
            )
        return bool(
            np.all(c - self.radius >= np.asarray(other.lo) - _TOL)
            and np.all(c + self.radius <= np.asarray(other.hi) + _TOL)
        )

    def to_dict(self) -> dict:
        return {"type": "ball", "center": list(self.center), "radius": self.radius}


SetLike = Box | Ball


def set_from_dict(d: dict) -> SetLike:
    """Inverse of `to_dict` for Box and Ball; raises ConfigError on anything else."""
    kind = d.get("type") if isinstance(d, dict) else None
    if kind == "box":
        return Box(d["lo"], d["hi"])
    if kind == "ball":
        return Ball(d["center"], d["radius"])
    raise ConfigError("set", f"expected a dict with type 'box' or 'ball', got {d!r}")
