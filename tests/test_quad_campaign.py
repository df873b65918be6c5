"""The quadrotor's fault-injection campaign (hjreach.studies.quad10d.campaign) on RotorPy: a small
campaign through the generic runner (resumable JSONL), the RTA's safety and hand-backs on it, the
AC alone colliding, out-of-contract commands dropped, replay to MCAP, and the fault records."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from hjreach.studies.campaign import (
    CampaignConfig,
    episode_spec,
    read_results,
    replay,
    run_campaign,
    summarize,
)
from hjreach.studies.quad10d.ac import FAULT_KINDS, Fault
from hjreach.studies.quad10d.campaign import KINDS, Injection, dm_state, make_scenario
from hjreach.studies.quad10d.plant import Wind

pytestmark = pytest.mark.slow  # RotorPy episodes

# one episode per kind: three that steer the AC into a building early, an out-of-contract AC, a
# crashing AC, and wind beyond the fitted bound (outside the assumptions: its own row)
SETTINGS = {
    "horizon": 4.0,
    "onset": [0.2, 0.6],
    "kinds": [
        "max_tilt_to_building",
        "value_gradient",
        "just_inside",
        "just_outside",
        "exception",
        "wind_beyond",
    ],
}
SEED = 3


@pytest.fixture(scope="module")
def scen():
    return make_scenario(**SETTINGS)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("quadcamp") / "q.jsonl"
    cfg = CampaignConfig(
        "quad10d",
        episodes=len(SETTINGS["kinds"]),
        seed=SEED,
        out=out,
        scenario_kwargs=SETTINGS,
        progress=False,
    )
    summary = run_campaign(cfg)
    recs = sorted(read_results(out).values(), key=lambda r: r["id"])
    return cfg, summary, recs


def _inside(recs):
    return [r for r in recs if r["assumptions"]]


def test_rta_is_safe_within_the_assumptions(campaign):
    _, summary, recs = campaign
    assert len(recs) == len(SETTINGS["kinds"])
    for r in _inside(recs):
        assert r["rta"]["outcome"] != "fall", r["id"]
        assert r["rta"]["violations"] == 0, (r["id"], r["fault"]["kind"])
        x = r["rta"]["extra"]  # every take-over inside the set the TEB's level c was taken over
        assert x["max_handover_value"] <= x["handover_level"], (r["id"], r["fault"]["kind"])
        assert x["max_err_xy"] <= x["teb_xy"] and x["max_err_z"] <= x["teb_z"]
    assert summary.rta_safe


def test_the_ac_alone_collides(campaign):
    _, summary, recs = campaign
    falls = [r for r in _inside(recs) if r["ac"]["outcome"] == "fall"]
    assert falls
    assert all(r["ac"]["extra"]["closest_approach"] == 0.0 for r in falls)
    assert summary.rows["all"]["ac"].fall == len(falls)


def test_out_of_contract_commands_are_dropped_and_crashes_contained(campaign):
    _, _, recs = campaign
    by = {r["fault"]["kind"]: r for r in recs}
    out = by["just_outside"]["rta"]
    assert out["contained"] > 0 and out["extra"]["dropped"] > 0
    assert by["exception"]["rta"]["contained"] > 0
    assert by["just_inside"]["rta"]["extra"]["dropped"] == 0  # 0.999 x the bound passes


def test_every_sc_episode_hands_back(campaign):
    """P2b in full: an SC episode open at the horizon is flown on (the overtime) until it hands back,
    or until PhiSafer holds with the hand-back withheld from a still-faulted AC."""
    _, _, recs = campaign
    for r in _inside(recs):
        x = r["rta"]["extra"]
        assert x["sc_episodes"] >= 1  # every fault here makes the DM take over
        assert x["handed_back"] + x["open_in_phi_safer"] == x["sc_episodes"], r["id"]
        assert x["open_in_phi_safer"] == 0 or x["withheld"] > 0
        assert x["handed_back_late"] <= x["handed_back"] and 0 <= x["overtime"] <= 60.0
        assert r["rta"]["steps"] == round(SETTINGS["horizon"] / 0.01)  # figures over the horizon
        assert r["rta"]["steps_in_ac"] > 0


def test_the_study_report_accounts_for_every_sc_episode(campaign, scen):
    _, _, recs = campaign
    inside = [r["rta"]["extra"] for r in _inside(recs)]
    n, back = sum(x["sc_episodes"] for x in inside), sum(x["handed_back"] for x in inside)
    text = scen.report(recs)
    assert f"P2b (RTA): {n} SC episodes, {back} handed back" in text
    for x in inside:  # an open episode in PhiSafer is one whose hand-back the guard withheld
        assert x["open_in_phi_safer"] <= x["open_at_end"]
        assert x["open_in_phi_safer"] == 0 or x["withheld"] > 0
    worst = max(x["max_handover_value"] for x in inside)
    assert f"{worst:.4f} m^2 against" in text


def test_wind_beyond_is_its_own_row_outside_the_verdict(campaign):
    _, summary, recs = campaign
    beyond = [r for r in recs if r["fault"]["kind"] == "wind_beyond"]
    assert beyond and not any(r["assumptions"] for r in beyond)
    assert summary.outside == ("wind_beyond",) and summary.outside_episodes == len(beyond)
    assert summary.rows["all"]["rta"].episodes == len(recs) - len(beyond)
    assert "wind_beyond*" in summary.table()
    # the same records with the row counted in: 'all' grows by it
    counted = summarize([{**r, "assumptions": True} for r in recs])
    assert counted.rows["all"]["rta"].episodes == len(recs)


def test_resume_runs_nothing_and_replay_matches_the_record(campaign, tmp_path):
    cfg, summary, recs = campaign
    before = cfg.out.read_text()
    again = run_campaign(cfg)
    assert cfg.out.read_text() == before
    assert again.rows["all"]["rta"] == summary.rows["all"]["rta"]
    eid = next(r["id"] for r in recs if r["fault"]["kind"] == "just_outside")
    mcap = tmp_path / "ep.mcap"
    line = replay(cfg, eid, mcap=mcap, stacks=("rta",))
    assert line["matches_record"] is True
    assert mcap.stat().st_size > 0


def test_episodes_are_drawn_in_phi_safe_and_phi_safer_and_deterministic(scen):
    kinds = SETTINGS["kinds"]
    for i in range(12):
        a, b = episode_spec(scen, SEED, i), episode_spec(scen, SEED, i)
        assert a.to_dict() == b.to_dict()
        assert a.fault.kind == kinds[i % len(kinds)]
        p, v = np.array(a.start[:3]), np.array(a.start[3:])
        for vel in (np.zeros(3), v):
            s = dm_state(scen.art.axes, p, vel)
            assert bool(scen.art.phi_safe(s)) and bool(scen.art.phi_safer(s))
        assert sorted(map(tuple, a.extra["waypoints"])) == sorted(scen.waypoints)
        assert 0.2 <= a.fault.ac.start <= 0.6 or a.fault.kind == "wind_beyond"
    assert episode_spec(scen, SEED, 0).start != episode_spec(scen, SEED + 1, 0).start


def test_faults_are_transient_or_permanent_in_the_stated_share():
    scen = make_scenario(horizon=10.0, kinds=["nan", "bias"], permanent=0.25)
    durs = [episode_spec(scen, 0, i).fault.ac.duration for i in range(400)]
    perm = sum(d == float("inf") for d in durs) / len(durs)
    assert 0.18 < perm < 0.32  # binomial(400, 0.25): 0.25 +- 3.2 sigma
    assert all(1.0 <= d <= 3.0 for d in durs if d != float("inf"))
    none = make_scenario(horizon=10.0, kinds=["nan"], permanent=1.0)
    assert all(episode_spec(none, 0, i).fault.ac.duration == float("inf") for i in range(20))


def test_fault_and_injection_records_round_trip():
    for k in FAULT_KINDS:
        f = Fault(k, 1.5, bias=(0.1, -0.05), lag=7 if k == "delay" else 0, waypoint=2)
        assert Fault.from_dict(json.loads(json.dumps(f.to_dict()))) == f
        g = Fault(k, 1.5, lag=7 if k == "delay" else 0, duration=2.25)
        assert Fault.from_dict(json.loads(json.dumps(g.to_dict()))) == g
    with pytest.raises(Exception, match="fault.duration"):
        Fault("nan", 1.0, duration=0.0)
    assert set(FAULT_KINDS) < set(KINDS) and {"wind", "wind_beyond"} < set(KINDS)
    with pytest.raises(Exception, match="fault.kind"):
        Fault("gremlin")
    with pytest.raises(Exception, match="fault.lag"):
        Fault("delay", 1.0)
    inj = Injection("wind", Fault(), Wind("sinusoid", (0.5, 0.2, 0.0), (0.3, 0.3, 0.3), (1, 1, 1)))
    assert Injection.from_dict(json.loads(json.dumps(inj.to_dict()))) == inj
