"""The sampling planner behind the plan contract (issue 14, §5.3): the contract's reasons, OMPL's
RRT* plans, the injected bugs, and a small `planner` campaign with its table and figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ompl")

from hjreach.errors import ConfigError
from hjreach.rta import load_artifact
from hjreach.studies.patrol.sampling import (
    BUG_REASON,
    PLANNER_BUGS,
    Padding,
    PlannerFault,
    RRTStar,
    SamplingConfig,
    inject,
    leg_hits_box,
    pack,
)


@pytest.fixture(scope="module")
def padding():
    from hjreach.resources import data_file

    return Padding.from_artifact(load_artifact(data_file("quad10d_default.h5")))  # the shipped one


def test_padding_is_the_artifacts(padding):
    """The padded boxes are the map's inflated by the stored padding; the speed bound is b_max."""
    assert padding.pad == pytest.approx(0.573526, abs=1e-6)
    assert padding.speed == 0.5
    for (blo, bhi), (plo, phi) in zip(padding.buildings, padding.padded, strict=True):
        assert np.allclose(blo - plo, padding.pad) and np.allclose(phi - bhi, padding.pad)


def test_the_contract_names_each_reason(padding):
    street = [(10.5, 5.0, 2.0), (10.5, 10.0, 2.0), (5.0, 10.0, 2.0)]
    assert padding.reason(pack(street, 0.5)) is None
    assert padding.reason(pack(street, 0.51)) == "speed"
    assert padding.reason(pack(street, 0.0)) == "speed"
    # house_sw is x in [2, 6], y in [2, 6.5]: a leg at x = 6.3 runs in its padding only
    assert padding.reason(pack([(6.3, 1.0, 2.0), (6.3, 3.0, 2.0)], 0.5)) == "padding"
    assert padding.reason(pack([(8.0, 4.0, 2.0), (5.0, 4.0, 2.0)], 0.5)) == "obstacle"
    assert padding.reason(pack([(10.5, 5.0, 2.0), (10.5, 5.0, 0.3)], 0.5)) == "off_map"
    bad = pack(street, 0.5)
    bad[0] = 1.0
    assert padding.reason(bad) == "malformed"
    bad[0] = 2.5
    assert padding.reason(bad) == "malformed"
    with pytest.raises(ConfigError):
        pack([(1.0, 1.0, 1.0)], 0.5)
    # the contract is the predicate "no reason"
    c = padding.contract()
    assert c.violation(pack(street, 0.5)) is None and c.violation(pack(street, 2.0)) is not None


def test_leg_box_test_is_exact_at_a_corner():
    lo, hi = np.zeros(3), np.ones(3)
    # a diagonal passing the corner (1, 1) at a distance of 1e-6, and one through it
    assert not leg_hits_box(np.array([1.0 + 2e-6, 0.0, 0.5]), np.array([2.0, 1.0, 0.5]), lo, hi)
    assert leg_hits_box(np.array([0.5, -1.0, 0.5]), np.array([2.0, 2.0, 0.5]), lo, hi)
    assert leg_hits_box(np.array([0.5, 0.5, 0.5]), np.array([0.5, 0.5, 0.5]), lo, hi)


def test_rrtstar_plans_are_seeded_admitted_and_each_bug_is_refused(padding):
    rrt = RRTStar(padding, SamplingConfig())
    start, goal = np.array([8.5, 1.2, 2.0]), np.array([1.0, 9.0, 2.0])  # house_sw in between
    a, b = rrt.plan(start, goal, seed=7), rrt.plan(start, goal, seed=7)
    assert a is not None and np.array_equal(a, b)
    assert len(a) >= 3 and np.allclose(a[0], start) and np.allclose(a[-1], goal)
    assert padding.reason(pack(a, padding.speed)) is None
    for kind in PLANNER_BUGS:
        P, speed = inject(kind, a, padding.speed, padding, 3.0)
        assert padding.reason(pack(P, speed)) == BUG_REASON[kind], kind
    # a start inside the padding has no plan
    assert rrt.plan(np.array([6.3, 3.0, 2.0]), goal, seed=1) is None
    with pytest.raises(ConfigError):
        PlannerFault("teleport")


# ---------------------------------------------------------------------- on RotorPy


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    pytest.importorskip("rotorpy")
    from hjreach.studies.campaign import CampaignConfig, read_results, run_campaign

    out = tmp_path_factory.mktemp("planner") / "planner.jsonl"
    cfg = CampaignConfig(
        "planner",
        episodes=3,
        workers=1,
        seed=3,
        out=out,
        scenario_kwargs={"horizon": 10.0, "onset": (0.2, 0.5), "rate": (1.0, 1.0)},
        progress=False,
    )
    summary = run_campaign(cfg)
    return summary, sorted(read_results(out).values(), key=lambda r: r["id"])


@pytest.mark.slow
def test_planner_campaign_drops_every_bad_plan_and_stays_safe(campaign):
    """One episode per bug, every plan bad from the onset: the RTA stack drops every injected
    plan (and no other), never leaves φ_safe; the unprotected stack flies them and does."""
    summary, recs = campaign
    assert [r["fault"]["kind"] for r in recs] == list(PLANNER_BUGS)
    for r in recs:
        plans = r["rta"]["extra"]["plans"]
        n_inj = sum(plans["injected"].values())
        assert n_inj >= 1 and sum(plans["dropped"].values()) == n_inj, r["id"]
        assert plans["dropped"][BUG_REASON[r["fault"]["kind"]]] == n_inj
        assert r["rta"]["extra"]["all_injected_dropped"]
        assert r["rta"]["violations"] == 0 and r["rta"]["outcome"] != "fall", r["id"]
        # no contract in the unprotected stack: nothing dropped, the bad plans flown
        assert sum(r["ac"]["extra"]["plans"]["dropped"].values()) == 0
        assert sum(r["ac"]["extra"]["plans"]["injected"].values()) >= 1
    assert sum(r["ac"]["violations"] > 0 for r in recs) >= 1
    assert summary.rta_safe


@pytest.mark.slow
def test_planner_table_and_figure(campaign, tmp_path):
    from hjreach.plot.planner import plan_map
    from hjreach.studies.campaign import EpisodeSpec
    from hjreach.studies.patrol.planning import PlannerInjection, make_planner_scenario, table

    _, recs = campaign
    rows = {r.kind: r for r in table(recs)}
    assert rows["all"].episodes == 3 and rows["all"].rta_violating == 0
    assert rows["all"].injected == sum(rows["all"].dropped.values()) > 0
    assert rows["all"].all_dropped == 3 and rows["all"].ac_violating >= 1
    # the figure of a short RTA run of the first episode (through an obstacle)
    scen = make_planner_scenario(horizon=3.0)
    spec = EpisodeSpec.from_dict(recs[0], PlannerInjection.from_dict)
    _, trace = scen.study.run(scen.patrol_spec(spec, "rta"), record=True)
    fig = plan_map(trace, scen.study)
    gids = {a.get_gid() for a in fig.axes[0].get_children()}
    assert {"padding", "admitted plan", "dropped plan", "dropped obstacle"} <= gids
    path = plan_map(trace, scen.study, tmp_path / "plan.png")
    assert Path(path).stat().st_size > 10_000
