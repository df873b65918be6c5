"""The composed patrol stack (issue 13): battery module between the planner and the motion
primitives on RotorPy, its campaign scenarios, the rules' comparison and the figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from hjreach.errors import ConfigError, WellFormednessError
from hjreach.studies.campaign import (
    CampaignConfig,
    make_scenario,
    read_results,
    run_campaign,
    run_one,
)
from hjreach.studies.patrol.battery import BatteryPlant, Drain, power_model
from hjreach.studies.patrol.motion import Descent
from hjreach.studies.patrol.stack import PatrolSpec, PatrolStudy

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study():
    return PatrolStudy()


def test_a_miswired_stack_is_refused_at_construction(study):
    with pytest.raises(WellFormednessError, match="disjoint outputs"):
        study.miswired_system(PatrolSpec())
    # the right wiring is accepted, and its three units publish disjoint topics
    system, _, _ = study.build(PatrolSpec())
    outs = [set(m.outputs) for m in system.modules] + [set(n.publishes) for n in system.nodes]
    assert sum(len(o) for o in outs) == len(set().union(*outs)) == 3


def test_the_drain_is_the_artifacts_power_at_the_plants_specific_thrust(study):
    """At hover (u_T = g / kT, level) the drain is P(m g, 0) / E times the factor: the closed form."""
    from hjreach.studies.quad10d.plant import IDX, RotorPyPlant

    inner = RotorPyPlant(study.quad.plant_cfg, study.quad.map, study.art.axes)
    m = power_model(study.batt)
    bp = BatteryPlant(inner, m, Drain(0.9), study.quad.plant_cfg.kT)
    x = inner.initial_state((10.5, 10.0, 2.0), (0.0, 0.0, 0.0))
    y = x.copy()
    y[IDX["u"]] = [0.0, 0.0, 9.81 / study.quad.plant_cfg.kT]
    assert bp.rate(x, y) == pytest.approx(-0.9 * float(m.power(m.mass * 9.81)) / m.energy, rel=1e-9)
    # climbing costs more; descending is charged as hover (the model drops the descent's benefit)
    y[IDX["v"]] = [0.0, 0.0, 1.0]
    assert bp.rate(x, y) < -0.9 * float(m.power(m.mass * 9.81)) / m.energy
    with pytest.raises(ConfigError, match="slower than the one the battery reserve"):
        Descent(0.2, 1.0).no_slower_than(Descent(0.25, 0.5), "test")


def test_descent_profile_is_the_trapezoid_it_states():
    d = Descent(0.5, 1.0)
    z0, z1 = 2.0, 1.0
    T = d.duration(z0, z1)
    assert T == pytest.approx(2 * 0.5 + (1.0 - 0.25) / 0.5)
    ts = np.linspace(0, T, 2001)
    z = np.array([d.at(z0, z1, t)[0] for t in ts])
    v = np.array([d.at(z0, z1, t)[1] for t in ts])
    assert z[0] == z0 and z[-1] == pytest.approx(z1, abs=1e-12) and np.all(np.diff(z) <= 1e-12)
    assert np.min(v) == pytest.approx(-0.5) and v[-1] == pytest.approx(0.0, abs=1e-9)
    # z is the integral of ż (trapezoid rule on the samples)
    assert np.trapezoid(v, ts) == pytest.approx(z1 - z0, abs=1e-4)


def _campaign(tmp_path: Path, scenario: str, episodes: int, stacks=("rta", "ac"), **kw):
    cfg = CampaignConfig(
        scenario,
        episodes=episodes,
        workers=1,
        seed=3,
        out=tmp_path / f"{scenario}.jsonl",
        scenario_kwargs=kw,
        progress=False,
        stacks=stacks,
    )
    summary = run_campaign(cfg)
    return summary, sorted(read_results(cfg.out).values(), key=lambda r: r["id"])


def test_battery_campaign_rta_lands_inside_the_reserve_unprotected_empties_it(tmp_path):
    """Three episodes (nominal, faster drain, wind) started just above the altitude rule's
    threshold: the RTA stack lands with charge left and never leaves either φ_safe; the
    unprotected stack patrols on and leaves the battery's φ_safe."""
    summary, recs = _campaign(
        tmp_path, "battery", 3, ("rta", "ac", "sc"), horizon=20.0, charge_seconds=(0.5, 1.0)
    )
    assert [r["fault"]["kind"] for r in recs] == ["nominal", "drain_fast", "wind"]
    for r in recs:
        rta = r["rta"]
        assert rta["violations"] == 0 and rta["outcome"] == "goal", r["id"]
        assert rta["extra"]["touchdown_charge"] > 0
        assert rta["extra"]["min_reserve_margin"] >= 0
        # the SC alone (the mission's safe baseline) lands at once: safe, no patrol
        sc = r["sc"]
        assert sc["violations"] == 0 and sc["outcome"] == "goal" and sc["steps_in_ac"] == 0
        assert sc["extra"]["patrol_steps"] == 0 and sc["extra"]["touchdown_charge"] > 0
        assert sc["extra"]["patrol_steps"] < rta["extra"]["patrol_steps"]
    assert sum(r["ac"]["extra"]["battery_exits"] for r in recs) >= 1
    assert summary.rta_safe and summary.protected_safe
    assert "SC alone  3 ep: patrol before the landing 0.00 s" in summary.report


def test_patrol_campaign_keeps_both_modules_safe_under_ac_faults(tmp_path):
    summary, recs = _campaign(tmp_path, "patrol", 2, horizon=12.0, charge_seconds=(0.5, 1.0))
    assert [r["fault"]["kind"] for r in recs] == ["none", "bias"]
    for r in recs:
        assert r["rta"]["violations"] == 0, r["id"]
        assert r["rta"]["outcome"] != "fall"
    assert summary.rta_safe


def test_the_worst_ac_faults_break_the_unprotected_stack_not_the_rta_one():
    """Episodes 5 and 6 of the cycle: the AC tilting at full command toward a building, and the
    value-gradient adversary (the motion table's steepest descent). The RTA stack leaves no
    module's φ_safe; the unprotected stack leaves one in each."""
    scen = make_scenario("patrol", {"horizon": 12.0, "charge_seconds": (0.5, 1.0)})
    for eid, kind in ((5, "max_tilt_to_building"), (6, "value_gradient")):
        line = run_one(scen, 3, eid)
        assert line["fault"]["kind"] == kind
        rta, ac = line["rta"], line["ac"]
        assert rta["violations"] == 0 and rta["outcome"] != "fall", kind
        assert rta["extra"]["battery_exits"] == rta["extra"]["motion_exits"] == 0, kind
        assert ac["violations"] >= 1, kind


def test_rules_comparison_and_figures(tmp_path, study):
    from hjreach.plot.patrol import patrol_map
    from hjreach.studies.patrol.rules import compare_rules

    rows, recs = compare_rules(
        1, horizon=30.0, charge_seconds=(12.0, 12.0), figure=tmp_path / "c.png"
    )
    by = {r.rule: r for r in rows}
    # 12 s of charge above the altitude rule's threshold is below the constant rule's: it lands at
    # once (needlessly early), the altitude rule patrols about 12 s first; both land with charge left
    assert by["paper"].needless_early == 1.0 and by["paper"].patrol_s < 1.0
    assert by["altitude"].gained_s > 5.0
    assert by["paper"].touchdown_min > 0 and by["altitude"].touchdown_min > 0
    assert by["paper"].exits == by["altitude"].exits == 0
    assert (tmp_path / "c.png").stat().st_size > 10_000
    _, trace = study.run(PatrolSpec(b0=recs[0]["b0"] + 0.0, horizon=15.0), record=True)
    fig = patrol_map(trace, study)
    gids = {a.get_gid() for a in fig.axes[0].get_children()}
    assert {"battery to SC", "landing spot"} <= gids
