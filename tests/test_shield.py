"""hjreach.gym: the cliff env, the RTA shield (against the executor), its info and traces, and the
safe-exploration training study (a tiny budget). Uses the shipped mountain-car artifact (Δ = 1)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import gymnasium
import numpy as np
import pytest

import hjreach.gym as hg
from hjreach.errors import ConfigError, SafeControllerError, WellFormednessError
from hjreach.resources import data_file
from hjreach.rta import RTASystem, Topic, UnsafeStartError, gym_node, load_artifact, node, rta
from hjreach.rta.executor import Executor
from hjreach.studies.mountaincar.policy import MountainCarPolicy

STARTS = range(8)  # gymnasium reset seeds


@pytest.fixture(scope="module")
def art():
    return load_artifact(data_file("mountaincar_default.h5"))


@pytest.fixture(scope="module")
def learned():
    return MountainCarPolicy.load()


# ---- the worst policies we can compute -----------------------------------------------------------


def always_left(obs):
    return np.array([-1.0], dtype=np.float32)


def bang_bang(obs):
    """Pump energy: push along the velocity (the swing grows until it goes over an edge)."""
    return np.array([1.0 if obs[1] >= 0 else -1.0], dtype=np.float32)


def greedy_adversary(art):
    """The input in {-1, 0, 1} that minimises the artifact's time-to-failure at the next state."""
    env = gymnasium.make("hjreach/MountainCarCliff-v0").unwrapped

    def act(obs):
        best, arg = math.inf, -1.0
        for u in (-1.0, 0.0, 1.0):
            env.state = np.array(obs, dtype=np.float32)
            nxt, *_ = env.step(np.array([u], dtype=np.float32))
            ttf = float(art.value("ttf", np.asarray(nxt, dtype=float)))
            if ttf < best:
                best, arg = ttf, u
        return np.array([arg], dtype=np.float32)

    return act


def episode(env, policy, seed, *, callable_action=False):
    obs, info = env.reset(seed=seed)
    infos = [info]
    obs_seq = [np.asarray(obs, dtype=float)]
    while True:
        obs, _, term, trunc, info = env.step(policy if callable_action else policy(obs))
        infos.append(info)
        obs_seq.append(np.asarray(obs, dtype=float))
        if term or trunc:
            return infos, np.array(obs_seq)


def safe_not_safer(art):
    """A state in φ_safe but not in φ_safer (the DM keeps the SC there)."""
    for x in np.linspace(-0.94, 0.3, 125):
        for v in np.linspace(-0.07, 0.07, 57):
            s = np.array([x, v], dtype=np.float32).astype(float)
            if art.phi_safe(s) and not art.phi_safer(s):
                return tuple(s)
    raise AssertionError("no state in φ_safe \\ φ_safer")


# ---- the env -------------------------------------------------------------------------------------


def test_env_registered_and_made_from_the_entry_point_string():
    env = gymnasium.make("hjreach/MountainCarCliff-v0")
    assert isinstance(env.unwrapped, hg.MountainCarCliffEnv)
    assert env.spec.entry_point == "hjreach.gym.envs:MountainCarCliffEnv"
    assert env.spec.max_episode_steps == 999
    code = (
        "import gymnasium, sys; e = gymnasium.make('hjreach.gym.envs:hjreach/MountainCarCliff-v0');"
        "print(type(e.unwrapped).__name__, e.unwrapped.cliff)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["MountainCarCliffEnv", "-0.95"]


def test_env_is_gymnasiums_map_until_the_fall_which_terminates_with_the_penalty():
    ref = gymnasium.make("MountainCarContinuous-v0").unwrapped
    env = gymnasium.make("hjreach/MountainCarCliff-v0", fall_penalty=50.0)
    obs, _ = env.reset(seed=3)
    ref.reset(seed=3)
    assert np.array_equal(obs, np.asarray(ref.state, dtype=np.float32))
    o1 = obs
    for _ in range(400):
        a = bang_bang(o1)
        o1, r1, t1, _, i1 = env.step(a)
        o2, r2, t2, _, _ = ref.step(a)
        assert np.array_equal(o1, o2)  # gymnasium's own step map
        if i1["fallen"]:
            assert o1[0] < -0.95 and t1 and not t2 and r1 == pytest.approx(r2 - 50.0)
            break
        assert r1 == r2 and not t1 and o1[0] >= -0.95
    else:
        pytest.fail("pumping energy never fell")
    with pytest.raises(ConfigError, match="cliff"):
        gymnasium.make("hjreach/MountainCarCliff-v0", cliff=-1.19)
    obs, _ = env.reset(options={"state": (-0.9, 0.01)})
    assert obs.tolist() == pytest.approx([-0.9, 0.01])
    with pytest.raises(ConfigError, match="outside"):
        env.reset(options={"state": (-1.0, 0.0)})


# ---- the shield keeps the worst policies on the track ------------------------------------------


@pytest.mark.parametrize("name", ["always_left", "bang_bang", "adversary", "learned"])
def test_no_fall_with_the_shield_while_unshielded_falls(name, art, learned):
    policy = {
        "always_left": always_left,
        "bang_bang": bang_bang,
        "adversary": greedy_adversary(art),
        "learned": learned,
    }[name]
    bare = hg.make_cliff_env()
    unshielded = sum(episode(bare, policy, s)[0][-1]["fallen"] for s in STARTS)
    assert unshielded >= 1, f"{name} does not fall unshielded: not a test of the shield"
    sh = hg.mountaincar_shield(record=False)
    for s in STARTS:
        infos, states = episode(sh, policy, s)
        assert not infos[-1]["fallen"]
        assert bool(np.all(art.phi_safe(states)))  # every observation stayed in φ_safe
        assert all(i["rta"]["safe"] for i in infos)
        assert states[:, 0].min() >= -0.95
    if name == "learned":  # the shield lets the learned AC do most of the driving
        assert sum(i["rta"]["mode"] == "AC" for i in infos) > len(infos) / 2


def test_info_follows_figure_4_on_the_artifact_predicates(art, learned):
    sh = hg.mountaincar_shield()
    obs, info = sh.reset(options={"state": (-0.4, 0.0)})  # the learned AC alone falls from here
    assert info["rta"] == {
        **info["rta"],
        "mode": "SC",
        "reason": "initial",
        "switches": 0,
        "switch": None,
    }
    prev_mode, n = "SC", 0
    while True:
        x = np.asarray(obs, dtype=float)
        obs, _, term, trunc, info = sh.step(learned(obs))
        r = info["rta"]
        # Δ = 1: the DM decides at every step, on the observation the agent acted on
        expect = (
            ("AC" if art.phi_safer(x) else "SC")
            if prev_mode == "SC"
            else ("SC" if art.ttf2d(x) else "AC")
        )
        assert r["mode"] == expect and r["dm_step"]
        if expect != prev_mode:
            n += 1
            assert r["switch"] == r["reason"] == ("phi_safer" if expect == "AC" else "ttf2d")
        else:
            assert r["switch"] is None
        assert r["switches"] == n
        applied = learned(x) if expect == "AC" else art.control(x)
        assert r["command_from"] == expect and r["action"] == pytest.approx(
            np.asarray(applied).tolist()
        )
        assert r["agent_action"] == pytest.approx(learned(x).tolist())
        prev_mode = expect
        if term or trunc:
            break
    assert info["goal"] and n >= 2  # took over near the edge and handed back
    assert sh.modes() == [
        (int(e.time_ns // 10**9), e.data["to"], e.data["reason"])
        for e in sh.trace.switches("shield")
    ]


# ---- output contract and exceptions --------------------------------------------------------------


@pytest.mark.parametrize(
    "bad, why",
    [
        (np.array([np.nan], dtype=np.float32), "out of contract"),
        (np.array([1.5]), "out of contract"),
        (np.array([0.2, 0.3]), "out of contract"),
        ("left", "out of contract"),
        ("raise", "raised RuntimeError"),
    ],
)
def test_bad_agent_actions_hand_control_to_the_sc(bad, why, art):
    sh = hg.mountaincar_shield()
    obs, _ = sh.reset(options={"state": (-0.5, 0.0)})
    obs, _, _, _, info = sh.step(np.array([0.3], dtype=np.float32))
    assert info["rta"]["mode"] == "AC" and info["rta"]["action"] == pytest.approx([0.3])

    def boom(o):
        raise RuntimeError("agent crashed")

    x = np.asarray(obs, dtype=float)
    obs, _, _, _, info = sh.step(boom if isinstance(bad, str) and bad == "raise" else bad)
    r = info["rta"]
    assert r["mode"] == "SC" and r["switch"] == r["reason"] == "ac_fault" and why in r["fault"]
    assert r["command_from"] == "SC" and r["action"] == pytest.approx(art.control(x).tolist())
    assert np.all(np.isfinite(obs))
    kinds = [e.kind for e in sh.trace.events]
    assert kinds.count("contained_fault") == 1 and ("dropped_publish" in kinds) == (
        why != "raised RuntimeError"
    )
    # next DM step: still in φ_safer, but the AC has not proposed a valid action since its
    # fault (the DM decides before this step's proposal): the hand-back is withheld
    _, _, _, _, info = sh.step(np.array([0.3], dtype=np.float32))
    assert info["rta"]["mode"] == "SC" and sh.trace.withheld_handbacks == {"shield": 1}
    # that proposal was valid, so the DM step after it gives the AC control back
    _, _, _, _, info = sh.step(np.array([0.3], dtype=np.float32))
    assert info["rta"]["mode"] == "AC" and info["rta"]["switch"] == "phi_safer"
    # while the SC is in control a bad proposal is ignored (no switch, no fault: OE is off)
    sh.reset(options={"state": safe_not_safer(art)})
    _, _, _, _, info = sh.step(np.array([np.nan]))
    assert (
        info["rta"]["mode"] == "SC"
        and info["rta"]["switch"] is None
        and info["rta"]["fault"] is None
    )


def test_callable_agent_is_evaluated_inside_and_its_crash_contained(art):
    calls = []

    def agent(obs):
        calls.append(np.asarray(obs).tolist())
        if len(calls) % 5 == 0:
            raise ValueError("every fifth call fails")
        return np.array([-1.0], dtype=np.float32)

    sh = hg.mountaincar_shield()
    infos, states = episode(sh, agent, 0, callable_action=True)
    faults = [i["rta"] for i in infos[1:] if i["rta"]["fault"]]
    assert faults and all("raised ValueError" in f["fault"] for f in faults)
    assert calls[0] == pytest.approx(states[0].tolist())
    assert not infos[-1]["fallen"]


def test_non_finite_observation_is_unknown_state_so_sc(art):
    class Corrupt(gymnasium.Wrapper):
        def step(self, a):
            o, r, t, tr, i = self.env.step(a)
            return (np.array([np.nan, 0.0], dtype=np.float32) if self.k == 3 else o), r, t, tr, i

    env = Corrupt(hg.make_cliff_env())
    sh = hg.RTAShield(env, art, check_start=True)
    sh.reset(options={"state": (-0.5, 0.0)})
    modes = []
    for k in range(6):
        env.k = k
        _, _, _, _, info = sh.step(np.array([0.1], dtype=np.float32))
        modes.append((info["rta"]["mode"], info["rta"]["switch"]))
    assert (
        modes[0] == ("AC", "phi_safer") and modes[4][0] == "SC" and "state unknown" in modes[4][1]
    )
    assert modes[5] == ("AC", "phi_safer")  # a finite observation again
    assert sh.trace.of("dropped_publish")[0].source == "env"


def test_sc_faults_stop_loudly_and_config_is_checked(art):
    def bad_sc(s):
        raise RuntimeError("sc broke")

    sh = hg.RTAShield(hg.make_cliff_env(), art, bad_sc)
    sh.reset(seed=0)
    with pytest.raises(SafeControllerError, match="sc broke") as exc:
        sh.step(np.array([0.0], dtype=np.float32))
    assert exc.value.trace.of("sc_fault")
    sh = hg.RTAShield(hg.make_cliff_env(), art, lambda s: np.array([3.0]))
    sh.reset(options={"state": safe_not_safer(art)})  # not in φ_safer: the SC stays in control
    with pytest.raises(SafeControllerError, match="out of contract"):
        sh.step(np.array([0.0], dtype=np.float32))
    with pytest.raises(WellFormednessError, match="Δ"):
        hg.RTAShield(hg.make_cliff_env(), art, delta=2.0)
    with pytest.raises(ConfigError, match="multiple of ac_period"):
        hg.RTAShield(hg.make_cliff_env(), art, ac_period=0.4, delta=1.0)
    with pytest.raises(ConfigError, match="cliff"):
        hg.mountaincar_shield(hg.make_cliff_env(cliff=-0.9))
    sh = hg.mountaincar_shield()
    with pytest.raises(UnsafeStartError):
        sh.reset(options={"state": (-0.94, -0.07)})  # headed over the edge: outside φ_safe


# ---- the shield is the executor ----------------------------------------------------------------


class _Duck:
    """The shipped artifact with another Δ / SC period (for schedule checks, not for safety)."""

    def __init__(self, art, delta, sc_period):
        self._a, self.delta, self.ac_period, self.sc_period = (
            art,
            float(delta),
            1.0,
            float(sc_period),
        )
        self.input_set, self.input_topic, self.sets = art.input_set, "action", art.sets
        self.phi_safer, self.ttf2d, self.phi_safe, self.control = (
            art.phi_safer,
            art.ttf2d,
            art.phi_safe,
            art.control,
        )


def faulty(policy, every_nan=7, every_raise=11):
    calls = [0]

    def act(obs):
        calls[0] += 1
        if calls[0] % every_raise == 0:
            raise RuntimeError("crash")
        if calls[0] % every_nan == 0:
            return np.array([np.nan])
        return policy(obs)

    return act


def executor_run(artifact, policy, seed, steps, sc_period):
    obs_t = Topic("obs", default=[0.0, 0.0])
    act_t = Topic("action", default=[0.0], assumes=artifact.input_set)
    plant = gym_node(
        hg.make_cliff_env(), action_topic="action", obs_topic="obs", period=1.0, seed=seed
    )
    ac = node(period=1.0, subscribes=[obs_t], publishes=[act_t], name="agent", role="controller")(
        lambda st, inp: (st, {"action": policy(inp["obs"])})
    )
    sc = node(
        period=sc_period, subscribes=[obs_t], publishes=[act_t], name="SC", role="controller"
    )(
        lambda st, inp: (
            st,
            {"action": np.asarray(artifact.control(np.asarray(inp["obs"], dtype=float)))},
        )
    )
    m = rta("shield", ac, sc, artifact=artifact, phi_safe=artifact.phi_safe)
    return Executor(RTASystem([m], nodes=[plant])).run(steps - 0.5)


@pytest.mark.parametrize("delta, sc_period", [(1, 1), (3, 1), (3, 3)])
@pytest.mark.parametrize("which", ["learned", "always_left", "faulty"])
def test_same_switches_and_commands_as_the_executor(delta, sc_period, which, art, learned):
    duck = art if delta == 1 else _Duck(art, delta, sc_period)
    mk = {
        "learned": lambda: learned,
        "always_left": lambda: always_left,
        "faulty": lambda: faulty(learned),
    }[which]
    for seed in (0, 5):
        sh = hg.RTAShield(hg.make_cliff_env(), duck, sc_period=float(sc_period))
        infos, _ = episode(sh, mk(), seed, callable_action=True)
        K = len(infos) - 1
        tr = executor_run(duck, mk(), seed, K, float(sc_period))

        def key(e):
            return (e.time_ns, e.kind, e.source, e.detail)

        kinds = ("switch", "contained_fault", "dropped_publish")
        ours = [key(e) for e in sh.trace.events if e.kind in kinds]
        theirs = [key(e) for e in tr.events if e.kind in kinds]
        assert ours == theirs and len(sh.trace.switches()) >= 1
        for topic in ("action", "obs"):
            a = [s for s in sh.trace.samples if s[1] == topic and s[0] < K * 10**9]
            b = [s for s in tr.samples if s[1] == topic]
            assert a == b, topic


def test_episode_trace_to_mcap(tmp_path, learned):
    from mcap.reader import make_reader

    sh = hg.mountaincar_shield()
    infos, _ = episode(sh, learned, 0)
    path = sh.save_mcap(tmp_path / "ep.mcap")
    with path.open("rb") as fh:
        msgs = [(c.topic, m.log_time) for _, c, m in make_reader(fh).iter_messages()]
    topics = {t for t, _ in msgs}
    assert {
        "/rta/switch",
        "/rta/mode/shield",
        "/topics/obs",
        "/topics/action",
        "/topics/reward",
    } <= topics
    assert sum(t == "/rta/switch" for t, _ in msgs) == infos[-1]["rta"]["switches"]
    assert sum(t == "/topics/obs" for t, _ in msgs) == len(infos)


# ---- training through the shield ---------------------------------------------------------------


def test_short_training_comparison_no_falls_with_the_shield(capsys):
    from hjreach.studies.shield import train as st

    search = st.TrainConfig(
        iterations=2, population=6, elite=2, episodes=2, max_steps=200, eval_episodes=4
    )
    res = st.compare(st.ShieldTrainConfig(search), [0])
    un, sh = res["arms"]
    assert not un["shielded"] and sh["shielded"]
    assert sh["train_falls"] == 0 and sh["train_unsafe_steps"] == 0 and sh["train_episodes"] == 24
    assert un["train_falls"] > 0  # the same candidates and starts fall without the shield
    out = capsys.readouterr().out
    assert "total shielded  : training falls 0" in out and "final return (no shield)" in out


def test_gym_layer_brings_gymnasium_only():
    """hjreach.gym sits on the runtime and gymnasium: no jax, scipy or matplotlib behind it."""
    code = (
        "import hjreach.gym, hjreach.studies.shield.train, sys, json;"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
    assert "gymnasium" in loaded
    assert not loaded & {"jax", "scipy", "casadi", "matplotlib", "torch", "rotorpy", "zenoh"}
    code = (
        "import argparse, sys, json; from hjreach.studies.shield import add_arguments;"
        "add_arguments(argparse.ArgumentParser());"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "gymnasium" not in json.loads(
        out.stdout.strip().splitlines()[-1]
    )  # a CLI parser stays light


def test_cli_wiring_through_add_arguments_and_run(capsys):
    import argparse

    from hjreach.studies.shield import add_arguments
    from hjreach.studies.shield.train import run

    ap = add_arguments(argparse.ArgumentParser(prog="hjreach train-shield"))
    args = ap.parse_args(
        [
            "--seeds",
            "1",
            "--iterations",
            "1",
            "--population",
            "3",
            "--elite",
            "1",
            "--episodes",
            "1",
            "--max-steps",
            "30",
            "--eval-episodes",
            "1",
        ]
    )
    assert run(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["seed", "shield"] and len(lines) == 7
    with pytest.raises(ConfigError, match="seeds"):
        run(ap.parse_args(["--seeds", "0"]))
