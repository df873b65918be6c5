"""Mountain car with a cliff, end to end: the learned AC, the RTA stack, the campaign and the demo.

Runs on a coarse artifact synthesized once for this module (synth.mountaincar, ~3 s) with Δ = 2
plant steps, so the DM acts every other AC step.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from hjreach.rta.executor import UnsafeStartError
from hjreach.studies.campaign import CampaignConfig, read_results, replay, run_campaign
from hjreach.studies.faults import FaultSpec
from hjreach.studies.mountaincar import scenario as mc
from hjreach.studies.mountaincar.policy import DEFAULT_WEIGHTS, MountainCarPolicy

REPO = Path(__file__).resolve().parents[1]
DELTA = 2


@pytest.fixture(scope="module")
def artifact(tmp_path_factory) -> Path:
    from synth.mountaincar import synthesize

    out = tmp_path_factory.mktemp("mc") / "mountaincar_coarse_d2.h5"
    synthesize(delta=DELTA, out=out, resolution="coarse", progress=False, command="tests")
    return out


@pytest.fixture(scope="module")
def setup(artifact):
    return mc.load_setup(artifact)


@pytest.fixture(scope="module")
def policy():
    return MountainCarPolicy.load()


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_training_reproduces_shipped_weights():
    from hjreach.studies.mountaincar import train as train_ac

    shipped = json.loads(DEFAULT_WEIGHTS.read_text())
    data = train_ac.train(train_ac.TrainConfig(**shipped["config"]))
    assert data["weights"] == shipped["weights"]  # bit for bit (JSON floats round-trip exactly)
    assert data["eval"] == shipped["eval"]
    assert shipped["eval"]["goal_rate"] == 1.0 and shipped["eval"]["mean_steps_to_goal"] < 100


def test_policy_is_fast_on_gymnasium_but_falls_off_the_cliff(setup, policy):
    import gymnasium as gym

    env = gym.make("MountainCarContinuous-v0")
    for seed in range(5):  # gymnasium's own starts, no cliff: the goal in under 100 steps
        env.reset(seed=seed)
        for k in range(1, 1000):
            _, _, term, trunc, _ = env.step(policy(env.unwrapped.state).astype(np.float32))
            if term or trunc:
                break
        assert term and k < 100
    ac = mc.rollout(setup, policy, (-0.7, 0.0), "ac")  # a start a little left of gymnasium's range
    assert ac.outcome == "fall" and ac.states[-1, 0] < setup.cliff and ac.violations > 0
    rta = mc.rollout(setup, policy, (-0.7, 0.0), "rta")
    assert rta.outcome == "goal" and rta.violations == 0 and not rta.trace.violations
    assert [to for _, to, _ in rta.switch_steps][:3] == ["AC", "SC", "AC"]
    assert all(
        k % DELTA == 0 for k, _, r in rta.switch_steps if r != "ac_fault"
    )  # the DM acts every Δ
    assert 0.5 < rta.in_ac.mean() < 1.0


def test_start_outside_phi_safe_is_refused(setup, policy):
    assert not setup.art.phi_safe(np.array([0.0, -0.06]))
    with pytest.raises(UnsafeStartError):
        mc.rollout(setup, policy, (0.0, -0.06), "rta")


def test_short_campaign_rta_safe_ac_falls_and_resumes(artifact, tmp_path):
    out = tmp_path / "mc.jsonl"
    cfg = lambda n: CampaignConfig(
        "mountaincar",
        episodes=n,
        workers=2,
        seed=3,
        out=out,
        scenario_kwargs={"artifact": str(artifact)},
        progress=False,
    )
    s = run_campaign(cfg(36))  # 4 episodes of each of the 9 fault kinds
    rta, ac = s.rows["all"]["rta"], s.rows["all"]["ac"]
    assert (
        rta.episodes == 36
        and rta.fall == 0
        and rta.violation_episodes == 0
        and rta.violation_steps == 0
    )
    assert s.progress_episodes > 0 and s.progress_goal == s.progress_episodes
    assert ac.fall >= 1 and ac.violation_episodes >= ac.fall
    assert s.passed
    first = out.read_text()
    s2 = run_campaign(cfg(45))
    ids = [json.loads(line)["id"] for line in out.read_text().splitlines()]
    assert (
        out.read_text().startswith(first) and sorted(ids) == list(range(45)) and len(set(ids)) == 45
    )
    assert s2.episodes == 45


def test_replay_writes_mcap_matching_the_record(artifact, tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "mc.jsonl"
    cfg = CampaignConfig(
        "mountaincar",
        episodes=9,
        workers=1,
        seed=0,
        out=out,
        scenario_kwargs={"artifact": str(artifact)},
        progress=False,
    )
    run_campaign(cfg)
    rec = max(read_results(out).values(), key=lambda r: r["rta"]["switches"])
    line = replay(cfg, rec["id"], mcap=tmp_path / "ep.mcap")
    assert line["matches_record"] is True
    with open(tmp_path / "ep.mcap", "rb") as fh:
        topics = [ch.topic for _, ch, _ in make_reader(fh).iter_messages()]
    assert topics.count("/rta/switch") == rec["rta"]["switches"] > 0
    assert topics.count("/topics/state") == rec["rta"]["steps"] + 1


def test_demo_prints_comparison_and_writes_figure(artifact, tmp_path, capsys):
    res = mc.run_demo(artifact, tmp_path / "fig10.png")
    rows = {r["stack"]: r for r in res["rows"]}
    assert rows["AC alone"]["falls"] > 0
    assert rows["SC alone"]["falls"] == 0 and rows["SC alone"]["violation_runs"] == 0
    assert rows["RTA"]["falls"] == 0 and rows["RTA"]["violation_runs"] == 0
    assert rows["RTA"]["goals"] == rows["RTA"]["starts"] and rows["RTA"]["ac_share"] > 0.5
    assert (tmp_path / "fig10.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "RTA" in capsys.readouterr().out


def test_campaign_cli_entry_point(artifact, tmp_path, capsys):
    from hjreach.studies.campaign import main

    args = argparse.Namespace(
        model="mountaincar",
        episodes=9,
        workers=1,
        seed=0,
        out=str(tmp_path / "c.jsonl"),
        artifact=str(artifact),
        replay=None,
        mcap=None,
        quiet=True,
    )
    assert main(args) == 0
    assert "verdict: PASS" in capsys.readouterr().out
    args.replay, args.mcap = 8, str(tmp_path / "e8.mcap")
    assert main(args) == 0 and (tmp_path / "e8.mcap").stat().st_size > 0


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_value_gradient_adversary_against_the_ac_alone_and_the_rta(setup, policy):
    """The adversary (down the gradient of V_2Δ) makes the AC alone fall from starts where the
    nominal AC reaches the goal; with the RTA it never leaves φ_safe, and wherever it made the AC
    alone fall, the DM had to take over (a TTF2D switch)."""
    starts = mc.comparison_starts(setup)
    nominal_goal, adv_falls = 0, 0
    for s in starts:
        nominal = mc.rollout(setup, policy, s, "ac")
        alone = mc.rollout(setup, policy, s, "ac", fault=FaultSpec("adversary"))
        prot = mc.rollout(setup, policy, s, "rta", fault=FaultSpec("adversary"))
        assert prot.violations == 0 and prot.outcome != "fall", s
        if alone.outcome == "fall":
            assert any(r == "ttf2d" for _, _, r in prot.switch_steps), s
        if nominal.outcome == "goal":
            nominal_goal += 1
            adv_falls += alone.outcome == "fall"
    assert nominal_goal >= 5 and adv_falls >= nominal_goal // 3
