"""Safe exploration (appendix B.2): the TTF2D's fire distance, the sensing-range refusal, and a tiny
campaign in which the RTA stack never leaves φ_safe while the explorer alone hits a wall."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hjreach.errors import ConfigError
from hjreach.studies.campaign import CampaignConfig, run_campaign
from hjreach.studies.patrol.explorer import (
    FAR,
    ExplorationConfig,
    ExplorationStudy,
    fire_distance,
    speed_cap,
    wall_distance,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study():
    return ExplorationStudy()


def test_fire_distance_is_reaction_plus_braking_plus_teb():
    # v_max 1.2 m/s, Δ 0.1 s, a 0.5 m/s², TEB 1.15 m: 1.2*0.2 + 1.44/1.0 + 1.15
    assert fire_distance(1.2, 0.1, 0.5, 1.15) == pytest.approx(0.24 + 1.44 + 1.15)
    assert fire_distance(2.0, 0.05, 1.0, 0.0) == pytest.approx(0.2 + 2.0)
    # 10° tilt: g tan 10° = 1.7298 m/s², over 2Δ = 0.2 s: 0.34596 m/s below the cap
    assert speed_cap(1.2, 0.1, np.deg2rad(10.0)) == pytest.approx(1.2 - 0.2 * 9.81 * 0.176327, 1e-5)


def test_the_study_uses_the_artifacts_teb_and_deceleration(study):
    art, g = study.art, study.geo
    hand = 1.2 * 2 * art.delta + 1.2**2 / (2 * art.params["a_ref_max"]) + art.scalars["teb_xy"]
    assert g.d_fire == pytest.approx(hand)


def test_ttf2d_fires_exactly_inside_the_fire_distance(study):
    g, cfg = study.geo, study.cfg
    wall = np.array([[12.0, 5.0, 13.0, 15.0]])  # a wall east of x = 12
    rows = np.full((cfg.max_walls, 4), FAR)
    rows[0] = wall[0]

    def view(x: float, vx: float = 0.0) -> np.ndarray:
        s = np.zeros(g.n)
        s[g.ip], s[g.iv] = (x, 10.0, 2.0), (vx, 0.0, 0.0)
        return np.r_[s, rows.ravel()]

    assert wall_distance(np.array([12.0 - g.d_fire - 0.01, 10.0]), wall) > g.d_fire
    assert not g.ttf2d(view(12.0 - g.d_fire - 0.01))
    assert g.ttf2d(view(12.0 - g.d_fire + 0.01))
    assert g.ttf2d(view(6.0, vx=g.v_cap + 0.01))  # the speed cap fires too
    assert not g.ttf2d(view(6.0, vx=g.v_cap - 0.01))


def test_a_sensing_range_shorter_than_the_fire_distance_is_refused(study):
    with pytest.raises(ConfigError, match="sense_range"):
        ExplorationStudy(cfg=ExplorationConfig(sense_range=study.geo.d_fire - 0.01))


def test_tiny_campaign_rta_safe_ac_hits_a_wall_and_p2a_holds(tmp_path):
    out = tmp_path / "c.jsonl"
    cfg = CampaignConfig(
        "exploration",
        episodes=2,
        seed=0,
        out=out,
        progress=False,
        scenario_kwargs={"horizon": 11.0},
    )
    summary = run_campaign(cfg)
    rta, ac = summary.rows["all"]["rta"], summary.rows["all"]["ac"]
    assert rta.fall == 0 and rta.violation_episodes == 0
    assert ac.fall + ac.violation_episodes >= 1
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    eps = [x for x in lines if "rta" in x]
    assert len(eps) == 2
    takeovers = 0
    for e in eps:
        x = e["rta"]["extra"]
        takeovers += x["takeovers"]
        assert len(x["brake_margins"]) == x["takeovers"]
        # P2a at every take-over: the braking path (minus the TEB) and the flown path miss the walls
        assert all(m > 0 for m in x["brake_margins"])
        if x["takeovers"]:
            assert x["min_sc_clearance"] > 0
    assert takeovers >= 1
    # P2b past the horizon: the take-overs the 11 s horizon cut are handed back when flown on
    from hjreach.studies.patrol.exploration import fly_on, make_scenario, open_takeovers

    _held, back = open_takeovers(eps)
    assert back >= 1  # these two episodes end with the SC on its way back
    rows = fly_on(make_scenario(horizon=11.0), eps, 40.0)
    assert sum(r.open_at_horizon for r in rows) == back
    assert sum(r.handed_back for r in rows) == back
    assert all(r.collisions == 0 and r.phi_safe_exits == 0 for r in rows)
    with pytest.raises(ConfigError, match="past the campaign's horizon"):
        fly_on(make_scenario(horizon=11.0), eps, 11.0)


def test_fly_on_refuses_a_record_of_another_campaign():
    from hjreach.errors import HjreachError
    from hjreach.studies.patrol.exploration import fly_on, make_scenario

    scen = make_scenario(horizon=11.0)
    other = {**json.loads(json.dumps(scen.identity())), "config": {"v_max": 9.0}}
    rec = {
        "campaign": {"scenario": "exploration", "seed": 0, "identity": other},
        "id": 0,
        "rta": {"contained": 0, "extra": {"takeovers": 1, "handed_back": 0, "stopped_on_wall": 0}},
    }
    with pytest.raises(HjreachError, match="another exploration campaign"):
        fly_on(scen, [rec], 30.0)


def test_an_injection_survives_its_json_form():
    from hjreach.studies.patrol.exploration import Injection
    from hjreach.studies.patrol.explorer import ACFault
    from hjreach.studies.quad10d.plant import Wind

    inj = Injection("bias", ACFault("bias", 1.0, (0.1, -0.05)), Wind("sinusoid", (0.5, 0.2, 0.0)))
    assert Injection.from_dict(json.loads(json.dumps(inj.to_dict()))) == inj
