"""Train the mountain car's advanced controller by cross-entropy search on gymnasium's env.

    python -m hjreach.studies.mountaincar.train [--seed 0] [--out hjreach/studies/mountaincar/ac_weights.json]

The policy is u = tanh(w · f(p, v)) over six features (hjreach/studies/mountaincar/policy.py). The
training environment is gymnasium's MountainCarContinuous-v0 itself, unmodified: it has a wall at
p = -1.2, no cliff, and its reward is +100 at the goal minus 0.1·u² per step, so the search
prefers policies that reach the goal in few steps. Nothing here knows about the project's cliff;
the resulting policy swings left to gain momentum, which is what makes it fall off the cliff from
some starts.

Cross-entropy method: a Gaussian N(mean, diag(std²)) over weights; each iteration draws
`population` candidates, scores each by its mean return over `episodes` starts drawn with
`env.reset(seed=...)` (the same starts for every candidate of an iteration), refits mean and std to
the `elite` best and adds a decaying noise floor. Everything is driven by one seed and pure
float64 arithmetic, so the run is bit-for-bit reproducible: tests/test_mountaincar_e2e.py re-runs
it and compares the weights to the shipped file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from hjreach.studies.mountaincar.policy import DEFAULT_WEIGHTS, FEATURES, N_WEIGHTS, policy_action


@dataclass(frozen=True)
class TrainConfig:
    """Cross-entropy search settings (defaults are what the shipped weights were trained with)."""

    seed: int = 0
    iterations: int = 25
    population: int = 40
    elite: int = 8
    episodes: int = 5  # starts per candidate per iteration
    max_steps: int = 400  # per training episode (gymnasium's own limit is 999)
    init_std: float = 2.0
    noise: float = 0.5  # extra std added to the refit, decaying as noise / (1 + iteration)
    eval_episodes: int = 100
    time_cost: float = (
        0.5  # subtracted from gymnasium's return per step taken: prefer fast policies
    )


def episode_return(
    env: gym.Env, weights: tuple[float, ...], seed: int, max_steps: int
) -> tuple[float, int, bool]:
    """Run one episode of gymnasium's env from reset(seed); returns (return, steps, reached goal)."""
    env.reset(seed=seed)
    base = env.unwrapped
    total = 0.0
    action = np.zeros(1, dtype=np.float32)
    for k in range(1, max_steps + 1):
        p, v = (float(x) for x in base.state)
        action[0] = policy_action(weights, p, v)
        _, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        if terminated:
            return total, k, True
        if truncated:
            break
    return total, max_steps, False


def score(
    env: gym.Env, weights: tuple[float, ...], seeds: list[int], max_steps: int, time_cost: float
) -> float:
    """Mean over the reset seeds of (gymnasium's return - time_cost * steps taken)."""
    runs = [episode_return(env, weights, s, max_steps) for s in seeds]
    return float(np.mean([r - time_cost * k for r, k, _ in runs]))


def train(config: TrainConfig = TrainConfig(), *, verbose: bool = False) -> dict:
    """Run the cross-entropy search; returns the weights file's content (a JSON-able dict)."""
    rng = np.random.default_rng(config.seed)
    env = gym.make("MountainCarContinuous-v0", max_episode_steps=config.max_steps)
    mean = np.zeros(N_WEIGHTS)
    std = np.full(N_WEIGHTS, config.init_std)
    history = []
    for it in range(config.iterations):
        cands = mean + std * rng.standard_normal((config.population, N_WEIGHTS))
        seeds = [int(s) for s in rng.integers(0, 2**31 - 1, size=config.episodes)]
        scores = np.array(
            [
                score(env, tuple(float(x) for x in c), seeds, config.max_steps, config.time_cost)
                for c in cands
            ]
        )
        order = np.argsort(-scores, kind="stable")[: config.elite]
        elite = cands[order]
        mean = elite.mean(axis=0)
        std = elite.std(axis=0) + config.noise / (1.0 + it)
        history.append(float(scores[order].mean()))
        if verbose:
            print(
                f"iter {it:2d}  elite mean return {history[-1]:8.3f}  best {scores[order[0]]:8.3f}",
                file=sys.stderr,
            )
    weights = tuple(float(x) for x in mean)

    eval_env = gym.make("MountainCarContinuous-v0")  # gymnasium's own 999-step limit
    results = [
        episode_return(eval_env, weights, 10_000 + i, 999) for i in range(config.eval_episodes)
    ]
    steps = [k for _, k, ok in results if ok]
    return {
        "features": list(FEATURES),
        "weights": list(weights),
        "policy": "u = tanh(w . f(p, v)), f = [1, p_n, v_n, p_n*v_n, p_n^2, v_n^2], p_n = (p+0.3)/0.9, v_n = v/0.07",
        "trained_on": f"gymnasium {gym.__version__} MountainCarContinuous-v0 (no cliff)",
        "config": asdict(config),
        "elite_mean_return": history,
        "eval": {
            "starts": f"env.reset(seed=10000+i), i < {config.eval_episodes}",
            "goal_rate": len(steps) / len(results),
            "mean_steps_to_goal": float(np.mean(steps)) if steps else None,
            "mean_return": float(np.mean([r for r, _, _ in results])),
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=TrainConfig.seed)
    ap.add_argument("--out", type=Path, default=DEFAULT_WEIGHTS)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    data = train(TrainConfig(seed=args.seed), verbose=not args.quiet)
    data["command"] = f"python examples/mountaincar/train_ac.py --seed {args.seed}"
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    ev = data["eval"]
    print(
        f"wrote {args.out} in {time.perf_counter() - t0:.1f} s: goal rate {ev['goal_rate']:.2f}, "
        f"mean steps to goal {ev['mean_steps_to_goal']}, mean return {ev['mean_return']:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
