"""The mountain car's advanced controller (AC): a small learned policy, numpy/stdlib only.

The policy is u = tanh(w · f(p, v)) with the features

    p_n = (p + 0.3) / 0.9,   v_n = v / 0.07,
    f(p, v) = [1, p_n, v_n, p_n·v_n, p_n², v_n²]        (p in position units, v in units per step)

so |u| < 1 always (gymnasium's action box is [-1, 1]). The weights are learned by
`examples/mountaincar/train_ac.py` (cross-entropy search on gymnasium's MountainCarContinuous-v0,
which has no cliff) and shipped as JSON; nothing in the policy knows about the cliff, which is why
it needs runtime assurance.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError

#: Feature names, in the order of the weight vector.
FEATURES: tuple[str, ...] = ("1", "p_n", "v_n", "p_n*v_n", "p_n^2", "v_n^2")
N_WEIGHTS = len(FEATURES)

#: Shipped weights (created by examples/mountaincar/train_ac.py).
DEFAULT_WEIGHTS = Path(__file__).with_name("ac_weights.json")  # package data of this study


def features(p: float, v: float) -> tuple[float, ...]:
    """f(p, v) above, as Python floats (the policy is evaluated per step, so no numpy overhead)."""
    pn = (p + 0.3) / 0.9
    vn = v / 0.07
    return (1.0, pn, vn, pn * vn, pn * pn, vn * vn)


def policy_action(weights: tuple[float, ...], p: float, v: float) -> float:
    """u = tanh(w · f(p, v)) in (-1, 1)."""
    return math.tanh(math.fsum(w * f for w, f in zip(weights, features(p, v))))


@dataclass(frozen=True)
class MountainCarPolicy:
    """The learned AC: a callable state (p, v) -> control array of shape (1,), float64."""

    weights: tuple[float, ...]
    meta: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if len(self.weights) != N_WEIGHTS:
            raise ConfigError(
                "weights", f"expected {N_WEIGHTS} weights {FEATURES}, got {len(self.weights)}"
            )
        if not all(math.isfinite(w) for w in self.weights):
            raise ConfigError("weights", f"weights must be finite, got {list(self.weights)}")

    def __call__(self, state: Any) -> np.ndarray:
        s = np.asarray(state, dtype=float).reshape(-1)
        return np.array([policy_action(self.weights, float(s[0]), float(s[1]))])

    @classmethod
    def load(cls, path: str | Path = DEFAULT_WEIGHTS) -> MountainCarPolicy:
        """Read a weights file written by train_ac.py; a clear error names the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(
                "weights", "file not found (run examples/mountaincar/train_ac.py)", source=path
            )
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError("weights", f"not valid JSON: {exc}", source=path) from exc
        if not isinstance(data, dict) or "weights" not in data:
            raise ConfigError("weights", "missing key 'weights'", source=path)
        if tuple(data.get("features", FEATURES)) != FEATURES:
            raise ConfigError(
                "features", f"expected {list(FEATURES)}, got {data.get('features')}", source=path
            )
        try:
            w = tuple(float(x) for x in data["weights"])
        except (TypeError, ValueError) as exc:
            raise ConfigError("weights", f"entries must be numbers: {exc}", source=path) from exc
        try:
            return cls(w, {k: v for k, v in data.items() if k != "weights"})
        except ConfigError as exc:
            raise ConfigError(exc.field, exc.problem, source=path) from exc
