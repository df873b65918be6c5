"""hjreach.gym: runtime assurance for gymnasium environments (needs the `studies` extra).

Importing this package registers `hjreach/MountainCarCliff-v0` (the project's mountain car with a
cliff, `hjreach.gym.envs`) with gymnasium; `RTAShield` (`hjreach.gym.shield`) wraps any env with
Box spaces so that an agent's actions pass through an RTA module built from an artifact::

    import gymnasium, hjreach.gym
    env = hjreach.gym.mountaincar_shield()          # the cliff env behind the shipped artifact
    obs, info = env.reset(seed=0)
    obs, r, terminated, truncated, info = env.step(agent(obs))
    info["rta"]["mode"], info["rta"]["reason"]      # who was in control, and why
"""

from __future__ import annotations

from hjreach.gym.envs import ENV_ID as ENV_ID
from hjreach.gym.envs import MountainCarCliffEnv as MountainCarCliffEnv
from hjreach.gym.envs import make_cliff_env as make_cliff_env
from hjreach.gym.envs import register_envs as register_envs
from hjreach.gym.shield import RTAShield as RTAShield
from hjreach.gym.shield import mountaincar_shield as mountaincar_shield

__all__ = [
    "ENV_ID",
    "MountainCarCliffEnv",
    "RTAShield",
    "make_cliff_env",
    "mountaincar_shield",
    "register_envs",
]
