"""The project's mountain car with a cliff as a gymnasium environment (`hjreach/MountainCarCliff-v0`).

    import gymnasium, hjreach.gym
    env = gymnasium.make("hjreach/MountainCarCliff-v0")                 # after `import hjreach.gym`
    env = gymnasium.make("hjreach.gym.envs:hjreach/MountainCarCliff-v0") # or: gymnasium imports it

The dynamics are gymnasium's `MountainCarContinuous-v0` (the class is subclassed, so the step map,
the float32 state and the spaces are gymnasium's own); the cliff is the project's (the model in
`dynamics/mountaincar.py`, the artifact's `params["cliff"]`): a state with x < cliff has fallen.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

from hjreach.errors import ConfigError

ENV_ID = "hjreach/MountainCarCliff-v0"
ENTRY_POINT = "hjreach.gym.envs:MountainCarCliffEnv"
MAX_EPISODE_STEPS = 999  # gymnasium's limit for MountainCarContinuous-v0
DEFAULT_CLIFF = -0.95  # dynamics.mountaincar.MountainCar.cliff and the shipped artifact's params


class MountainCarCliffEnv(Continuous_MountainCarEnv):
    """gymnasium's MountainCarContinuous-v0 with a cliff on the left slope.

    ## Description
    The car of MountainCarContinuous-v0 (track y = 0.45·sin(3x) + 0.55, a weak engine, the flag
    at x = 0.45). Left of `cliff` (default -0.95, 0.25 right of gymnasium's wall at -1.2) the
    track ends: a step that leaves the car at x < cliff is a *fall*, which ends the episode.

    ## Observation (gymnasium's, float32)
    | index | name | unit           | min   | max  |
    |-------|------|----------------|-------|------|
    | 0     | x    | position units | -1.2  | 0.6  |
    | 1     | v    | units / step   | -0.07 | 0.07 |

    ## Action
    Box([-1], [1], float32): the engine force (gymnasium clips it to the box).

    ## Transition
    gymnasium's semi-implicit Euler step, unchanged (see dynamics/mountaincar.py for the formula).

    ## Reward
    gymnasium's: -0.1·a² per step, +100 on reaching the goal; and `-fall_penalty` on the step
    that falls.

    ## Start state
    gymnasium's: x uniform in [-0.6, -0.4] (options "low"/"high" change the range), v = 0; or
    `options={"state": (x, v)}` for a chosen start (x must be >= cliff).

    ## Episode end
    terminated: the goal (x >= 0.45 and v >= 0; info["goal"] = True) or a fall (x < cliff;
    info["fallen"] = True). truncated: 999 steps (the TimeLimit of `gymnasium.make`).

    ## Arguments
    cliff: the edge (position units), in (-1.2 + 0.07, 0.45) so that it is met before gymnasium's
    wall. fall_penalty: >= 0, subtracted from the reward on the falling step. render_mode: as
    gymnasium's (the cliff is not drawn).
    """

    def __init__(
        self,
        render_mode: str | None = None,
        goal_velocity: float = 0.0,
        *,
        cliff: float = DEFAULT_CLIFF,
        fall_penalty: float = 100.0,
    ):
        super().__init__(render_mode=render_mode, goal_velocity=goal_velocity)
        cliff, fall_penalty = float(cliff), float(fall_penalty)
        if not (
            math.isfinite(cliff) and self.min_position + self.max_speed < cliff < self.goal_position
        ):
            raise ConfigError(
                "MountainCarCliff.cliff",
                f"must lie in ({self.min_position + self.max_speed:g}, "
                f"{self.goal_position:g}) so the cliff comes before gymnasium's wall, got {cliff}",
            )
        if not (math.isfinite(fall_penalty) and fall_penalty >= 0):
            raise ConfigError(
                "MountainCarCliff.fall_penalty", f"must be finite and >= 0, got {fall_penalty}"
            )
        self.cliff, self.fall_penalty = cliff, fall_penalty

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """gymnasium's reset; `options={"state": (x, v)}` starts at a chosen (non-fallen) state."""
        start = None if options is None else options.get("state")
        rest = None if options is None else {k: v for k, v in options.items() if k != "state"}
        obs, info = super().reset(seed=seed, options=rest or None)
        if start is not None:
            s = np.asarray(start, dtype=np.float64).reshape(-1)
            if s.shape != (2,) or not np.all(np.isfinite(s)):
                raise ConfigError(
                    "reset options['state']", f"expected two finite numbers (x, v), got {start!r}"
                )
            if s[0] < self.cliff or s[0] > self.max_position or abs(s[1]) > self.max_speed:
                raise ConfigError(
                    "reset options['state']",
                    f"(x, v) = {s.tolist()} is outside "
                    f"[{self.cliff}, {self.max_position}] x [-{self.max_speed}, {self.max_speed}]",
                )
            self.state = s.astype(np.float32)
            obs = np.array(self.state, dtype=np.float32)
        return obs, info

    def step(self, action: np.ndarray):
        """gymnasium's step; a fall (x < cliff after the step) terminates with -fall_penalty."""
        obs, reward, terminated, truncated, info = super().step(action)
        fallen = bool(obs[0] < self.cliff)
        info = {**info, "fallen": fallen, "goal": bool(terminated and not fallen)}
        if fallen:
            reward -= self.fall_penalty
            terminated = True
        return obs, reward, terminated, truncated, info


def register_envs() -> None:
    """Register `hjreach/MountainCarCliff-v0` with gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS)


def make_cliff_env(**kwargs: Any) -> gymnasium.Env:
    """`gymnasium.make("hjreach/MountainCarCliff-v0", **kwargs)` (registers it first)."""
    register_envs()
    return gymnasium.make(ENV_ID, **kwargs)


register_envs()
