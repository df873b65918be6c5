"""Mountain car with a cliff: gymnasium's MountainCarContinuous-v0 step map, vectorised (numpy).

The plant of the project's first RTA case study (SOTER appendix B.1, Figures 9 and 10). The step
map is gymnasium's own (Farama-Foundation/Gymnasium,
`gymnasium/envs/classic_control/continuous_mountain_car.py`, v1.4.0), reproduced exactly; the
cliff is the project's: positions left of the edge `cliff` are a failure set and there is no wall
on that side. `tests/test_mountaincar_synth.py` checks this map against gymnasium's env step by
step (state set through `env.unwrapped.state`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hjreach.errors import ConfigError


@dataclass(frozen=True)
class MountainCar:
    """MountainCarContinuous-v0 with a cliff on the left slope.

    ## Description
    A car on the 1-D track y = 0.45·sin(3x) + 0.55 between two hills must reach the flag on the
    right hill; its engine is too weak to climb straight up, so it must swing back and forth.
    Left of `cliff` (default x = -0.95, inside the left slope and 0.25 right of gymnasium's wall
    at -1.2) the track ends: a state with x < cliff has *fallen*, which is failure. A careless
    swing to the left goes over the edge: the project's learned AC (examples/mountaincar, trained
    on gymnasium's env, which has a wall instead) swung to x ≈ -0.74 ... -0.98 from gymnasium's
    start region x ∈ [-0.6, -0.4], v = 0 when this was written (falls from 7 of 41 evenly spaced
    starts), while all of that region is in φ_safe (tests/test_mountaincar_synth.py).

    ## State (one plant step is the time unit)
    | index | name | unit           | bounds            |
    |-------|------|----------------|-------------------|
    | 0     | x    | position units | [cliff, 0.6]      |
    | 1     | v    | units / step   | [-0.07, 0.07]     |

    ## Action
    a ∈ [-1, 1] (the engine force; gymnasium clips it to this box). No disturbance.

    ## Transition (gymnasium, semi-implicit Euler)
        v' = clip(v + power·clip(a, -1, 1) - 0.0025·cos(3x), -max_speed, max_speed)
        x' = min(x + v', 0.6)          (gymnasium also clips at -1.2 and zeroes v there: a wall that
                                        the cliff makes unreachable, since cliff > -1.2 + max_speed)
    with power = 0.0015, max_speed = 0.07. gymnasium stores the state as float32 after each step,
    so its trajectories differ from this float64 map by float32 rounding (< 1e-6 per step); the
    synthesis covers that with `rounding_slack`.

    ## Goal and failure
    Goal: x ≥ 0.45 and v ≥ 0 (gymnasium's `terminated`); absorbing (the episode ends, success).
    Failure: x < cliff (fallen). Nothing else ends an episode here (gymnasium truncates at 999
    steps; the case study keeps that limit).

    ## Arguments
    cliff: the cliff edge (position units), must lie in (-1.2 + max_speed, goal_position).
    Other fields are gymnasium's constants and should not normally change.
    """

    cliff: float = -0.95
    power: float = 0.0015
    gravity: float = 0.0025
    max_speed: float = 0.07
    min_position: float = -1.2
    max_position: float = 0.6
    goal_position: float = 0.45
    goal_velocity: float = 0.0

    axes: tuple[str, ...] = ("x", "v")
    units: tuple[str, ...] = ("position", "position/step")
    action_bounds: tuple[float, float] = (-1.0, 1.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"mountaincar.{f.name}", f"must be finite, got {value}")
        if not (self.min_position + self.max_speed < self.cliff < self.goal_position):
            raise ConfigError(
                "mountaincar.cliff",
                f"must lie in ({self.min_position + self.max_speed:g}, {self.goal_position:g}) so that "
                f"the cliff (not gymnasium's wall at {self.min_position:g}) is the left boundary; got {self.cliff}",
            )
        if self.power <= 0 or self.max_speed <= 0 or self.gravity < 0:
            raise ConfigError(
                "mountaincar",
                "power and max_speed must be > 0 and gravity >= 0, got "
                f"power={self.power}, max_speed={self.max_speed}, gravity={self.gravity}",
            )

    # ----------------------------------------------------------------------------------------------
    def step(self, x: Any, v: Any, a: Any) -> tuple[np.ndarray, np.ndarray]:
        """One gymnasium step in float64, broadcasting over arrays: returns (x', v').

        Includes gymnasium's wall clip at min_position (unreachable from non-fallen states) so the
        map is the env's map on its whole domain.
        """
        x = np.asarray(x, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        force = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        v1 = np.clip(
            v + force * self.power - self.gravity * np.cos(3.0 * x), -self.max_speed, self.max_speed
        )
        x1 = np.clip(x + v1, self.min_position, self.max_position)
        v1 = np.where((x1 == self.min_position) & (v1 < 0), 0.0, v1)
        return x1, v1

    def fallen(self, x: Any) -> np.ndarray | bool:
        """Failure: x < cliff (NaN counts as fallen)."""
        out = ~(np.asarray(x, dtype=np.float64) >= self.cliff)
        return bool(out) if np.ndim(out) == 0 else out

    def at_goal(self, x: Any, v: Any) -> np.ndarray | bool:
        """gymnasium's termination test: x >= goal_position and v >= goal_velocity."""
        out = (np.asarray(x, dtype=np.float64) >= self.goal_position) & (
            np.asarray(v, dtype=np.float64) >= self.goal_velocity
        )
        return bool(out) if np.ndim(out) == 0 else out

    def height(self, x: Any) -> np.ndarray:
        """Track height y = 0.45·sin(3x) + 0.55 (for plots)."""
        return 0.45 * np.sin(3.0 * np.asarray(x, dtype=np.float64)) + 0.55

    # ----------------------------------------------------------------------------------------------
    def image_box(
        self,
        x0: np.ndarray,
        x1: np.ndarray,
        v0: np.ndarray,
        v1: np.ndarray,
        a_lo: float,
        a_hi: float,
        slack: float = 0.0,
    ) -> tuple[np.ndarray, ...]:
        """A box containing the image of the cell [x0,x1]×[v0,v1] under every action in [a_lo, a_hi].

        Exact per coordinate up to `slack`: v' = clip(v + p·a - g·cos 3x) is increasing in v and a,
        and its x-dependence is bounded by the exact range of cos(3x) on [x0, x1]; x' = x + v' is
        increasing in x (d/dx = 1 + 3g·sin 3x > 0), v and a, so its range is attained at the corners
        (x0, v0, a_lo) and (x1, v1, a_hi). The box is then widened by `slack` (float32 rounding in
        gymnasium's env). Returns (x'_lo, x'_hi, v'_lo, v'_hi) without the right-hand clip of x
        (the caller applies it) and without gymnasium's wall (unreachable, see the class doc).
        """
        cmin, cmax = cos3_range(x0, x1)
        vlo = np.clip(v0 + self.power * a_lo - self.gravity * cmax, -self.max_speed, self.max_speed)
        vhi = np.clip(v1 + self.power * a_hi - self.gravity * cmin, -self.max_speed, self.max_speed)
        # x' bounds at the corners (monotone in x): use the exact per-corner v'
        vlo_c = np.clip(
            v0 + self.power * a_lo - self.gravity * np.cos(3.0 * x0),
            -self.max_speed,
            self.max_speed,
        )
        vhi_c = np.clip(
            v1 + self.power * a_hi - self.gravity * np.cos(3.0 * x1),
            -self.max_speed,
            self.max_speed,
        )
        xlo = np.minimum(x0 + vlo_c, self.max_position)
        xhi = np.minimum(x1 + vhi_c, self.max_position)
        return xlo - slack, xhi + slack, vlo - slack, vhi + slack


def cos3_range(x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact (min, max) of cos(3x) over each interval [x0, x1] (elementwise)."""
    x0 = np.asarray(x0, dtype=np.float64)
    x1 = np.asarray(x1, dtype=np.float64)
    c0, c1 = np.cos(3.0 * x0), np.cos(3.0 * x1)
    cmin, cmax = np.minimum(c0, c1), np.maximum(c0, c1)
    # interior extrema: cos(3x) = 1 at 3x = 2πk, = -1 at 3x = π + 2πk
    k_max = np.ceil(3.0 * x0 / (2 * np.pi))
    has_max = 2 * np.pi * k_max <= 3.0 * x1
    k_min = np.ceil((3.0 * x0 - np.pi) / (2 * np.pi))
    has_min = np.pi + 2 * np.pi * k_min <= 3.0 * x1
    return np.where(has_min, -1.0, cmin), np.where(has_max, 1.0, cmax)
