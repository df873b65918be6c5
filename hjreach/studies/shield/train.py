"""Safe exploration: train the mountain-car policy on the cliff env with and without the RTA shield.

    python -m hjreach.studies.shield.train --seeds 3 [--iterations 25 --population 40 ...] [--json out.json]

The learner is the project's own cross-entropy search (`hjreach.studies.mountaincar.train`: the
policy u = tanh(w · f(p, v)) of `policy.py`, the same `TrainConfig`, score = mean of (return -
time_cost · steps) over `episodes` starts per candidate, elite refit with a decaying noise floor;
one change: a fall is charged the time cost of a whole episode, see `training_score`),
run here on `hjreach/MountainCarCliff-v0` (gymnasium's dynamics, a cliff at the artifact's edge, a
fall ends the episode with -fall_penalty). Each seed is trained twice from the same random stream
(same candidates in the first iteration, same starts throughout):

- unshielded: the candidate's actions drive the env; a swing over the edge is a fall;
- shielded: the env is wrapped in `hjreach.gym.RTAShield` with the shipped artifact (SC = its
  control table); the candidate is the AC and the DM takes over before a fall. Optionally
  `--intervention-cost c` is subtracted from the training score per step the SC was in control
  (the env's reward is not changed).

Printed per seed and in total: falls during training, the final policy's return measured WITHOUT
the shield (mean over `eval_episodes` starts reset(seed=10000+i), 999 steps, falls included with
their penalty), its falls and goals there, and the training time. The question tested: does
shielded training reach a final return at least as good as unshielded training?
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from hjreach.errors import ConfigError
from hjreach.studies.mountaincar.policy import FEATURES, N_WEIGHTS, policy_action
from hjreach.studies.mountaincar.train import TrainConfig

EVAL_SEED0 = 10_000  # evaluation starts: reset(seed=EVAL_SEED0 + i), as in mountaincar/train.py
EVAL_MAX_STEPS = 999


@dataclass(frozen=True)
class ShieldTrainConfig:
    """The cross-entropy settings (`TrainConfig`) plus the cliff env and shield options."""

    search: TrainConfig = field(default_factory=TrainConfig)
    fall_penalty: float = 100.0  # reward on the falling step, on top of gymnasium's
    intervention_cost: float = 0.0  # shielded training only: score penalty per SC-controlled step
    artifact: str | None = None  # default: the shipped mountaincar_default.h5

    def __post_init__(self) -> None:
        s = self.search
        if (
            s.iterations < 1
            or s.population < 2
            or not (1 <= s.elite <= s.population)
            or s.episodes < 1
        ):
            raise ConfigError(
                "ShieldTrainConfig.search",
                f"needs iterations >= 1, population >= 2, "
                f"1 <= elite <= population, episodes >= 1; got {s}",
            )
        if s.max_steps < 1 or s.eval_episodes < 1:
            raise ConfigError(
                "ShieldTrainConfig.search", f"max_steps and eval_episodes must be >= 1, got {s}"
            )
        if not (self.fall_penalty >= 0 and self.intervention_cost >= 0):
            raise ConfigError(
                "ShieldTrainConfig",
                "fall_penalty and intervention_cost must be >= 0, got "
                f"{self.fall_penalty}, {self.intervention_cost}",
            )


@dataclass(frozen=True)
class Episode:
    """One episode: return, steps, whether it fell / reached the goal, SC-controlled steps, and
    steps whose observation was outside φ_safe (shielded runs only; 0 otherwise)."""

    ret: float
    steps: int
    fell: bool
    goal: bool
    sc_steps: int = 0
    unsafe_steps: int = 0


def run_episode(env, weights: tuple[float, ...], seed: int, max_steps: int) -> Episode:
    """One episode of the policy `weights` on `env` (the cliff env, shielded or not) from reset(seed)."""
    env.reset(seed=seed)
    base = env.unwrapped
    total, sc_steps, unsafe = 0.0, 0, 0
    action = np.zeros(1, dtype=np.float32)
    info: dict = {}
    for k in range(1, max_steps + 1):
        p, v = (float(x) for x in base.state)
        action[0] = policy_action(weights, p, v)
        _, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        rta = info.get("rta")
        if rta is not None:
            sc_steps += rta["command_from"] != "AC"
            unsafe += rta["safe"] is False
        if terminated or truncated:
            return Episode(total, k, bool(info["fallen"]), bool(info["goal"]), sc_steps, unsafe)
    return Episode(
        total,
        max_steps,
        bool(info.get("fallen", False)),
        bool(info.get("goal", False)),
        sc_steps,
        unsafe,
    )


@dataclass(frozen=True)
class ArmResult:
    """One training run (one seed, shielded or not) and the evaluation of its final policy."""

    seed: int
    shielded: bool
    weights: tuple[float, ...]
    train_episodes: int
    train_falls: int
    train_unsafe_steps: int
    train_sc_share: float
    train_time_s: float
    eval_return: float
    eval_falls: int
    eval_goals: int
    eval_episodes: int
    elite_history: tuple[float, ...]

    def line(self) -> str:
        return (
            f"{self.seed:>4}  {'yes' if self.shielded else 'no':<6} {self.train_episodes:>9} "
            f"{self.train_falls:>11} {100 * self.train_sc_share:>8.1f}% {self.eval_return:>12.2f} "
            f"{self.eval_falls:>6}/{self.eval_episodes:<4} {self.eval_goals:>6}/{self.eval_episodes:<4} "
            f"{self.train_time_s:>8.1f}"
        )


HEAD = (
    f"{'seed':>4}  {'shield':<6} {'train eps':>9} {'train falls':>11} {'SC share':>9} "
    f"{'final return':>12} {'eval falls':>11} {'eval goals':>11} {'time [s]':>8}"
)


def load(config: ShieldTrainConfig):
    """The mountain-car artifact of the study (loaded once per comparison)."""
    from hjreach.resources import data_file
    from hjreach.rta import load_artifact

    return load_artifact(config.artifact or data_file("mountaincar_default.h5"))


def make_env(config: ShieldTrainConfig, shielded: bool, art=None, max_steps: int | None = None):
    """The cliff env (edge from the artifact), behind the shield when `shielded` (no recording)."""
    from hjreach.gym.envs import make_cliff_env
    from hjreach.gym.shield import RTAShield

    art = load(config) if art is None else art
    env = make_cliff_env(
        cliff=float(art.params["cliff"]),
        fall_penalty=config.fall_penalty,
        max_episode_steps=config.search.max_steps if max_steps is None else max_steps,
    )
    return RTAShield(env, art, record=False) if shielded else env


def evaluate(weights: tuple[float, ...], config: ShieldTrainConfig, art=None) -> list[Episode]:
    """The final policy WITHOUT the shield, from reset(seed=10000+i), 999 steps each."""
    env = make_env(config, False, art, EVAL_MAX_STEPS)
    return [
        run_episode(env, weights, EVAL_SEED0 + i, EVAL_MAX_STEPS)
        for i in range(config.search.eval_episodes)
    ]


def training_score(e: Episode, config: ShieldTrainConfig) -> float:
    """What the search maximises for one episode: return - time_cost · steps, where a fall is
    charged the time of the whole episode (max_steps), so that falling early never beats a
    time-out; minus intervention_cost per step the SC drove (shielded runs)."""
    s = config.search
    steps = s.max_steps if e.fell else e.steps
    return e.ret - s.time_cost * steps - config.intervention_cost * e.sc_steps


def train_arm(
    config: ShieldTrainConfig, seed: int, shielded: bool, *, art=None, verbose: bool = False
) -> ArmResult:
    """Cross-entropy search as in hjreach.studies.mountaincar.train.train, on the cliff env."""
    s = config.search
    art = load(config) if art is None else art
    env = make_env(config, shielded, art)
    rng = np.random.default_rng(seed)
    mean, std = np.zeros(N_WEIGHTS), np.full(N_WEIGHTS, s.init_std)
    history, n_eps, falls, unsafe, sc_steps, steps = [], 0, 0, 0, 0, 0
    t0 = time.perf_counter()
    for it in range(s.iterations):
        cands = mean + std * rng.standard_normal((s.population, N_WEIGHTS))
        seeds = [int(x) for x in rng.integers(0, 2**31 - 1, size=s.episodes)]
        scores = np.empty(s.population)
        for j, c in enumerate(cands):
            w = tuple(float(x) for x in c)
            eps = [run_episode(env, w, sd, s.max_steps) for sd in seeds]
            n_eps += len(eps)
            falls += sum(e.fell for e in eps)
            unsafe += sum(e.unsafe_steps for e in eps)
            sc_steps += sum(e.sc_steps for e in eps)
            steps += sum(e.steps for e in eps)
            scores[j] = np.mean([training_score(e, config) for e in eps])
        order = np.argsort(-scores, kind="stable")[: s.elite]
        mean = cands[order].mean(axis=0)
        std = cands[order].std(axis=0) + s.noise / (1.0 + it)
        history.append(float(scores[order].mean()))
        if verbose:
            print(
                f"seed {seed} {'shielded' if shielded else 'unshielded':<10} iter {it:2d}  elite score "
                f"{history[-1]:8.2f}  falls so far {falls}",
                file=sys.stderr,
            )
    t_train = time.perf_counter() - t0
    weights = tuple(float(x) for x in mean)
    ev = evaluate(weights, config, art)
    return ArmResult(
        seed,
        shielded,
        weights,
        n_eps,
        falls,
        unsafe,
        sc_steps / max(1, steps),
        t_train,
        float(np.mean([e.ret for e in ev])),
        sum(e.fell for e in ev),
        sum(e.goal for e in ev),
        len(ev),
        tuple(history),
    )


def compare(
    config: ShieldTrainConfig, seeds: list[int], *, verbose: bool = False, out=None
) -> dict:
    """Train every seed unshielded and shielded; print the table and totals; return them as a dict."""
    out = sys.stdout if out is None else out
    art = load(config)
    print(HEAD, file=out, flush=True)
    arms: list[ArmResult] = []
    for sd in seeds:
        for shielded in (False, True):
            r = train_arm(config, sd, shielded, art=art, verbose=verbose)
            arms.append(r)
            print(r.line(), file=out, flush=True)
    tot = {}
    for shielded in (False, True):
        rs = [a for a in arms if a.shielded == shielded]
        tot["shielded" if shielded else "unshielded"] = {
            "train_falls": sum(a.train_falls for a in rs),
            "train_episodes": sum(a.train_episodes for a in rs),
            "train_unsafe_steps": sum(a.train_unsafe_steps for a in rs),
            "mean_final_return": float(np.mean([a.eval_return for a in rs])),
            "eval_falls": sum(a.eval_falls for a in rs),
            "eval_goals": sum(a.eval_goals for a in rs),
            "eval_episodes": sum(a.eval_episodes for a in rs),
            "train_time_s": sum(a.train_time_s for a in rs),
        }
    diffs = [b.eval_return - a.eval_return for a, b in zip(arms[0::2], arms[1::2])]
    at_least = sum(d >= 0 for d in diffs)
    print("-" * len(HEAD), file=out)
    for k, t in tot.items():
        print(
            f"total {k:<10}: training falls {t['train_falls']} in {t['train_episodes']} episodes; "
            f"final return (no shield) mean {t['mean_final_return']:.2f}; eval falls "
            f"{t['eval_falls']}/{t['eval_episodes']}, goals {t['eval_goals']}/{t['eval_episodes']}; "
            f"training time {t['train_time_s']:.1f} s",
            file=out,
        )
    print(
        f"shielded - unshielded final return per seed: {[round(d, 2) for d in diffs]}; shielded at "
        f"least as good on {at_least}/{len(diffs)} seeds (mean difference {np.mean(diffs):.2f})",
        file=out,
        flush=True,
    )
    return {
        "config": {**asdict(config), "features": list(FEATURES)},
        "seeds": seeds,
        "arms": [asdict(a) for a in arms],
        "totals": tot,
        "return_difference": diffs,
        "shielded_at_least_as_good": at_least,
    }


def run(args: argparse.Namespace) -> int:
    """Run the comparison for parsed options (`hjreach.studies.shield.add_arguments`)."""
    if args.seeds < 1:
        raise ConfigError("--seeds", f"must be >= 1, got {args.seeds}")
    d = TrainConfig()
    given = {
        "iterations": args.iterations,
        "population": args.population,
        "elite": args.elite,
        "episodes": args.episodes,
        "max_steps": args.max_steps,
        "eval_episodes": args.eval_episodes,
    }
    search = replace(d, **{k: v for k, v in given.items() if v is not None})
    config = ShieldTrainConfig(search, args.fall_penalty, args.intervention_cost, args.artifact)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    res = compare(config, seeds, verbose=args.verbose)
    if args.json is not None:
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    from hjreach.studies.shield import add_arguments

    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    return run(add_arguments(ap).parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
