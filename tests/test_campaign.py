"""Fault injectors (hjreach.studies.faults) and the campaign machinery (hjreach.studies.campaign) on a toy scenario.

The toy scenario is a 1-D integrator x' = x + u, |u| <= 1, φ_safe = {x >= 0}, goal x >= 10, with
a hand-written RTA (SC pushes +1 whenever x < 2): small enough that every expected count is known,
so the tests check the machinery (seeding, resume, parallel = serial, summary arithmetic). The
mountain car campaign itself is tested in test_mountaincar_e2e.py.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hjreach.errors import ConfigError, HjreachError
from hjreach.sets import Box
from hjreach.studies.campaign import (
    CampaignConfig,
    EpisodeResult,
    EpisodeSpec,
    episode_seed,
    episode_spec,
    make_scenario,
    read_results,
    replay,
    run_campaign,
    summarize,
)
from hjreach.studies.faults import (
    FAULT_KINDS,
    FaultContext,
    FaultSpec,
    InjectedFault,
    allows_progress,
    inject,
    sample_fault,
)

BOX = Box([-1.0], [1.0])


class Counter:
    """An AC whose k-th output is [k / 100]: makes delays and freezes visible."""

    def __init__(self) -> None:
        self.k = 0

    def __call__(self, state):
        self.k += 1
        return np.array([(self.k - 1) / 100.0])


# ---- faults -----------------------------------------------------------------------------------


def test_delay_returns_output_from_lag_calls_before():
    f = inject(FaultSpec("delay", onset=5, params={"lag": 3}), Counter(), FaultContext(BOX))
    out = [float(f(np.zeros(2))[0]) for _ in range(12)]
    assert out[:5] == [0.0, 0.01, 0.02, 0.03, 0.04]
    assert out[5:] == pytest.approx([(k - 3) / 100 for k in range(5, 12)])


def test_frozen_bias_nan_exception_bang_bang():
    ctx = FaultContext(BOX, toward=(-1.0,))
    fr = inject(FaultSpec("frozen", onset=3), Counter(), ctx)
    assert [float(fr(0)[0]) for _ in range(6)] == [0.0, 0.01, 0.02, 0.03, 0.03, 0.03]
    bi = inject(FaultSpec("bias", onset=0, params={"bias": [0.995]}), Counter(), ctx)
    assert [float(bi(0)[0]) for _ in range(3)] == pytest.approx(
        [0.995, 1.0, 1.0]
    )  # clipped to the box
    na = inject(FaultSpec("nan", onset=2), Counter(), ctx)
    outs = [na(0) for _ in range(4)]
    assert np.isfinite(outs[1]).all() and np.isnan(outs[2]).all() and np.isnan(outs[3]).all()
    ex = inject(FaultSpec("exception", onset=2), Counter(), ctx)
    ex(0), ex(0)
    with pytest.raises(InjectedFault):
        ex(0)
    bb = inject(FaultSpec("bang_bang", onset=1), Counter(), ctx)
    assert [float(bb(0)[0]) for _ in range(3)] == [0.0, -1.0, -1.0]


def test_random_fault_is_seeded_and_inside_the_box():
    box = Box([-1.0, 0.0], [1.0, 2.0])
    a = inject(FaultSpec("random", params={"seed": 7}), lambda s: np.zeros(2), FaultContext(box))
    b = inject(FaultSpec("random", params={"seed": 7}), lambda s: np.zeros(2), FaultContext(box))
    xa = np.array([a(0) for _ in range(200)])
    xb = np.array([b(0) for _ in range(200)])
    assert np.array_equal(xa, xb)
    assert (xa >= box.lo).all() and (xa <= box.hi).all()
    assert xa[:, 1].min() < 0.2 and xa[:, 1].max() > 1.8  # spans the box, not a constant


def test_adversary_descends_the_value_gradient():
    """V = x² + 3v - x·v on a double integrator (ẋ = v, v̇ = u): Gᵀ∇V = ∂V/∂v = 3 - x, so the
    adversary's u is -1 where x < 3 and +1 where x > 3, and one step of it lowers V at least as
    much as any other admissible u held for a short time."""
    V = lambda s: s[0] ** 2 + 3 * s[1] - s[0] * s[1]
    ctx = FaultContext(
        BOX, value=V, control_matrix=lambda s: np.array([[0.0], [1.0]]), spacing=(1e-3, 1e-3)
    )
    adv = inject(FaultSpec("adversary"), lambda s: np.zeros(1), ctx)
    rng = np.random.default_rng(0)
    for s in rng.uniform(-5, 8, size=(50, 2)):
        u = float(adv(s)[0])
        assert u == (-1.0 if s[0] < 3 else 1.0)
        step = lambda uu, s=s: V(
            s + 0.01 * np.array([0.0, uu])
        )  # the input's effect over a short hold
        assert step(u) <= min(step(w) for w in np.linspace(-1, 1, 21)) + 1e-9


def test_sample_fault_is_deterministic_and_round_trips():
    ctx = FaultContext(BOX, toward=(-1.0,))
    for kind in FAULT_KINDS:
        a = sample_fault(kind, np.random.default_rng(3), ctx)
        b = sample_fault(kind, np.random.default_rng(3), ctx)
        assert a == b
        assert FaultSpec.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    assert 0.2 <= abs(sample_fault("bias", np.random.default_rng(1), ctx).params["bias"][0]) <= 0.6
    with pytest.raises(ConfigError, match="unknown fault"):
        FaultSpec("gremlins")
    with pytest.raises(ConfigError, match="direction"):
        sample_fault("bang_bang", np.random.default_rng(0), FaultContext(BOX))


# ---- toy scenario -----------------------------------------------------------------------------


class ToyScenario:
    """x' = x + u (|u| <= 1), φ_safe = {x >= 0}, goal x >= 10, 60 steps; AC pushes -0.5 ("careless")
    unless faulty; the RTA's SC pushes +1 whenever x < 2 (TTF2D), so the RTA never leaves φ_safe."""

    name = "toy"
    fault_kinds = ("none", "bang_bang", "nan")

    def __init__(self, limit: int = 60, crash_on: int = -1, sc_push: float = 1.0):
        self.limit, self.crash_on, self.sc_push = limit, crash_on, sc_push
        self.ctx = FaultContext(BOX, toward=(-1.0,))

    def identity(self):
        return {"limit": self.limit}

    def sample_episode(self, episode_id, seed, rng):
        kind = self.fault_kinds[episode_id % len(self.fault_kinds)]
        fault = sample_fault(kind, rng, self.ctx, onset_max=0)
        return EpisodeSpec(
            episode_id,
            seed,
            (float(rng.uniform(3.0, 8.0)),),
            fault,
            allows_progress(fault, self.ctx),
        )

    def run_episode(self, spec, stack, *, mcap: Path | None = None):
        if spec.episode_id == self.crash_on:
            raise RuntimeError("scenario bug")
        ac = inject(spec.fault, lambda s: np.array([0.5 if s[0] > 6 else -0.5]), self.ctx)
        x, last, in_ac, switches, viol, first, mode = spec.start[0], 0.0, 0, 0, 0, None, "SC"
        for k in range(1, self.limit + 1):
            u = ac(np.array([x]))
            u = (
                float(u[0]) if np.isfinite(u).all() else last
            )  # contract: refused publish keeps old value
            new_mode = "AC" if stack == "ac" or (stack == "rta" and x >= 2) else "SC"
            switches += stack == "rta" and new_mode != mode
            mode = new_mode
            if mode == "SC":
                u = self.sc_push
            else:
                in_ac += 1
            last = u
            x += u
            if x < 0:
                viol += 1
                first = k if first is None else first
            if x < -1:
                return EpisodeResult(stack, "fall", k, viol, first, in_ac, switches)
            if x >= 10:
                return EpisodeResult(stack, "goal", k, viol, first, in_ac, switches)
        if mcap is not None:
            Path(mcap).write_text("trace")
        return EpisodeResult(stack, "timeout", self.limit, viol, first, in_ac, switches)


def make_toy(limit: int = 60, crash_on: int = -1) -> ToyScenario:
    return ToyScenario(limit, crash_on)


class ToyWithSC(ToyScenario):
    """The toy that also runs its SC alone ("sc"), with an SC that pushes by `sc_push`."""

    stacks = ("rta", "ac", "sc")


def make_toy_sc(sc_push: float = 1.0) -> ToyWithSC:
    return ToyWithSC(sc_push=sc_push)


REF = f"{__name__}:make_toy"
REF_SC = f"{__name__}:make_toy_sc"


def _cfg(
    tmp_path: Path, episodes: int, workers: int = 1, seed: int = 0, name: str = "r.jsonl"
) -> CampaignConfig:
    return CampaignConfig(
        REF, episodes=episodes, workers=workers, seed=seed, out=tmp_path / name, progress=False
    )


def _ids(path: Path) -> list[int]:
    return [json.loads(l)["id"] for l in path.read_text().splitlines()]


def test_episodes_are_seeded_by_campaign_seed_and_id():
    scen = make_scenario(REF)
    assert episode_spec(scen, 5, 3) == episode_spec(scen, 5, 3)
    assert episode_spec(scen, 5, 3).start != episode_spec(scen, 6, 3).start
    assert episode_seed(0, 1) != episode_seed(1, 0)


def test_toy_campaign_summary_counts(tmp_path):
    s = run_campaign(_cfg(tmp_path, 30))
    recs = list(read_results(tmp_path / "r.jsonl").values())
    assert len(recs) == 30 and s.episodes == 30
    assert s.rows["all"]["rta"].violation_episodes == 0 and s.rows["all"]["rta"].fall == 0
    # bang_bang (-1) from x <= 8 falls with the AC alone; every third episode is bang_bang
    assert s.rows["bang_bang"]["ac"].fall == 10
    assert s.rows["all"]["ac"].fall == sum(r["ac"]["outcome"] == "fall" for r in recs)
    assert s.rows["all"]["ac"].violation_steps == sum(r["ac"]["violations"] for r in recs)
    assert s.rta_safe
    assert "bang_bang" in s.table() and "verdict" in s.table()


def test_resume_skips_done_ids_and_repairs_a_partial_line(tmp_path):
    cfg = _cfg(tmp_path, 8)
    run_campaign(cfg)
    first = (tmp_path / "r.jsonl").read_text()
    with open(tmp_path / "r.jsonl", "a") as fh:  # a campaign killed mid-write
        fh.write('{"campaign": {"scenario": "toy"')
    s = run_campaign(_cfg(tmp_path, 12))
    text = (tmp_path / "r.jsonl").read_text()
    assert text.startswith(first)  # old lines untouched
    ids = _ids(tmp_path / "r.jsonl")
    assert sorted(ids) == list(range(12)) and len(ids) == len(set(ids))
    run_campaign(_cfg(tmp_path, 12))  # nothing left to do: file unchanged
    assert (tmp_path / "r.jsonl").read_text() == text
    assert s.episodes == 12


def test_resume_refuses_another_campaigns_file(tmp_path):
    run_campaign(_cfg(tmp_path, 3, seed=0))
    with pytest.raises(ConfigError, match="another campaign"):
        run_campaign(_cfg(tmp_path, 3, seed=1))
    (tmp_path / "bad.jsonl").write_text("not json\n")
    with pytest.raises(ConfigError, match="line 1"):
        run_campaign(_cfg(tmp_path, 3, name="bad.jsonl"))


def test_parallel_equals_serial_and_replay_matches(tmp_path):
    run_campaign(_cfg(tmp_path, 10, workers=1, name="a.jsonl"))
    run_campaign(_cfg(tmp_path, 10, workers=2, name="b.jsonl"))
    strip = lambda p: {
        i: {k: v for k, v in r.items() if k != "wall_s"} for i, r in read_results(p).items()
    }
    assert strip(tmp_path / "a.jsonl") == strip(tmp_path / "b.jsonl")
    line = replay(_cfg(tmp_path, 10, name="a.jsonl"), 4)
    assert line["matches_record"] is True


def test_sc_stack_is_added_to_a_finished_file_which_is_compacted(tmp_path):
    out = tmp_path / "r.jsonl"
    pair = CampaignConfig(REF_SC, episodes=9, out=out, progress=False)
    run_campaign(pair)
    before = read_results(out)
    assert all("sc" not in r for r in before.values())
    s = run_campaign(replace(pair, stacks=("rta", "ac", "sc"), workers=2))
    after = read_results(out)
    assert _ids(out) == list(range(9))  # one line per episode: the merged lines superseded the old
    for i, r in after.items():  # the stored stacks are kept as they were, the SC alone added
        assert r["rta"] == before[i]["rta"] and r["ac"] == before[i]["ac"] and "sc" in r
    sc = s.rows["all"]["sc"]
    assert sc.episodes == 9 and sc.fall == 0 and sc.violation_episodes == 0 and sc.ac_share == 0
    assert sc.goal == 9  # the toy's SC alone pushes on to the goal from every start
    assert "SC alone: 0 falls" in s.table() and s.protected_safe
    text = out.read_text()
    run_campaign(replace(pair, stacks=("sc",)))  # nothing missing: the file is unchanged
    assert out.read_text() == text


def test_an_unsafe_sc_alone_fails_the_verdict(tmp_path):
    cfg = CampaignConfig(
        REF_SC,
        episodes=6,
        out=tmp_path / "r.jsonl",
        progress=False,
        stacks=("sc",),
        scenario_kwargs={"sc_push": -1.0},
    )
    s = run_campaign(cfg)
    assert s.rows["all"]["sc"].fall == 6 and not s.protected_safe and not s.passed
    assert "FAIL" in s.table()


def test_a_stack_the_scenario_does_not_run_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="runs the stacks 'rta', 'ac'"):
        run_campaign(replace(_cfg(tmp_path, 2), stacks=("sc",)))
    with pytest.raises(ConfigError, match="--stacks"):
        replace(_cfg(tmp_path, 2), stacks=("rta", "ghost"))
    assert not (tmp_path / "r.jsonl").exists() or not (tmp_path / "r.jsonl").read_text()


def test_adding_a_stack_refuses_an_episode_whose_stored_draw_differs(tmp_path):
    out = tmp_path / "r.jsonl"
    pair = CampaignConfig(REF_SC, episodes=3, out=out, progress=False)
    run_campaign(pair)
    lines = out.read_text().splitlines()
    rec = json.loads(lines[1])
    rec["start"] = [rec["start"][0] + 0.5]
    out.write_text("\n".join([lines[0], json.dumps(rec), lines[2]]) + "\n")
    with pytest.raises(HjreachError, match="stored draw differs"):
        run_campaign(replace(pair, stacks=("sc",)))


def test_summarize_mean_steps_and_share():
    recs = [
        {
            "id": 0,
            "fault": {"kind": "none"},
            "progress_expected": True,
            "rta": {
                "outcome": "goal",
                "steps": 10,
                "violations": 0,
                "first_violation": None,
                "steps_in_ac": 5,
                "switches": 2,
            },
            "ac": {
                "outcome": "fall",
                "steps": 4,
                "violations": 2,
                "first_violation": 3,
                "steps_in_ac": 4,
                "switches": 0,
            },
        },
        {
            "id": 1,
            "fault": {"kind": "none"},
            "progress_expected": True,
            "rta": {
                "outcome": "goal",
                "steps": 20,
                "violations": 0,
                "first_violation": None,
                "steps_in_ac": 20,
                "switches": 1,
            },
            "ac": {
                "outcome": "goal",
                "steps": 8,
                "violations": 0,
                "first_violation": None,
                "steps_in_ac": 8,
                "switches": 0,
            },
        },
    ]
    s = summarize(recs, kinds=["none"])
    assert s.rows["none"]["rta"].mean_steps_to_goal == 15.0
    assert s.rows["none"]["rta"].ac_share == pytest.approx(25 / 30)
    assert s.rows["all"]["ac"].fall == 1 and s.rows["all"]["ac"].violation_episodes == 1
    assert s.passed and s.progress_goal == 2


def test_allows_progress_by_kind_and_bias_size():
    box = FaultContext(Box([-2.0], [2.0]), progress_bias=0.5)  # progress-allowing up to |b| = 1
    assert allows_progress(FaultSpec("bias", params={"bias": [-1.0]}), box)
    assert not allows_progress(FaultSpec("bias", params={"bias": [-1.1]}), box)
    assert all(allows_progress(FaultSpec(k), box) for k in ("none", "nan", "exception"))
    assert allows_progress(FaultSpec("delay", params={"lag": 5}), box)
    assert not any(
        allows_progress(FaultSpec(k), box) for k in ("frozen", "random", "bang_bang", "adversary")
    )


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_episode_stops_the_campaign_naming_it_and_keeps_finished_ones(tmp_path, workers):
    cfg = CampaignConfig(
        REF,
        episodes=8,
        workers=workers,
        out=tmp_path / "r.jsonl",
        progress=False,
        scenario_kwargs={"crash_on": 5},
    )
    with pytest.raises(HjreachError, match=r"episode 5 .*RuntimeError: scenario bug.*--replay 5"):
        run_campaign(cfg)
    ids = _ids(tmp_path / "r.jsonl")
    assert 5 not in ids and len(ids) == len(set(ids)) and (workers == 2 or ids == [0, 1, 2, 3, 4])


def test_adversary_on_a_plateau_follows_the_ac_inside_and_pushes_out_at_the_level():
    G = lambda s: np.array([[0.0], [1.0]])
    inside = FaultContext(
        BOX, toward=(-1.0,), value=lambda s: 5.0, control_matrix=G, spacing=(0.1, 0.1)
    )
    at_level = FaultContext(
        BOX, toward=(-1.0,), value=lambda s: -0.5, control_matrix=G, spacing=(0.1, 0.1)
    )
    off_table = FaultContext(
        BOX, toward=(-1.0,), value=lambda s: float("nan"), control_matrix=G, spacing=(0.1, 0.1)
    )
    ac = lambda s: np.array([0.25])
    assert float(inject(FaultSpec("adversary"), ac, inside)(np.zeros(2))[0]) == 0.25
    assert float(inject(FaultSpec("adversary"), ac, at_level)(np.zeros(2))[0]) == -1.0
    assert float(inject(FaultSpec("adversary"), ac, off_table)(np.zeros(2))[0]) == -1.0
