"""The studies' lines under a campaign table, from hand-made records: what they count can be wrong."""

from __future__ import annotations

from hjreach.studies.patrol.campaign import report as patrol_report
from hjreach.studies.patrol.exploration import report as exploration_report
from hjreach.studies.patrol.planning import plans_report


def _plans(produced, injected, dropped, failed=0):
    return {"produced": produced, "injected": injected, "dropped": dropped, "failed": failed}


def test_plans_report_counts_drops_by_reason_and_names_an_inexact_episode():
    good = {"through_obstacle": 2, "through_padding": 0, "too_fast": 1}
    recs = [
        {
            "rta": {
                "extra": {
                    "plans": _plans(9, good, {"obstacle": 2, "speed": 1}),
                    "all_injected_dropped": True,
                }
            },
            "ac": {"extra": {"plans": _plans(9, good, {}), "all_injected_dropped": False}},
        },
        {  # a good plan dropped as well: not exact
            "rta": {
                "extra": {
                    "plans": _plans(5, {"through_padding": 1}, {"padding": 2}, failed=1),
                    "all_injected_dropped": False,
                }
            },
        },
    ]
    text = plans_report(recs)
    rta, ac = text.splitlines()
    assert "14 produced, 4 injected" in rta and "5 dropped (obstacle 2, padding 2, speed 1)" in rta
    assert "1 failed solves" in rta and "exactly the injected ones in 1/2 episodes" in rta
    assert ac.startswith("plans (AC alone, 1 ep)") and "3 bad plans passed on unchecked" in ac


def _explore(margins, clear, near, back=0, stop=0):
    return {
        "takeovers": len(margins),
        "brake_margins": margins,
        "min_sc_clearance": clear,
        "closest_approach": near,
        "handed_back": back,
        "stopped_on_wall": stop,
        "d_fire": 2.5,
    }


def test_exploration_report_counts_a_negative_braking_margin():
    recs = [
        {
            "rta": {"contained": 0, "extra": _explore([0.4, 1.2], 1.5, 1.5, back=2)},
            "ac": {"contained": 0, "extra": _explore([], None, 0.0)},
        },
        {"rta": {"contained": 0, "extra": _explore([-0.05], 0.9, 0.9, stop=1)}},
        # open at the horizon: one held from an AC out of contract, one on the way back
        {"rta": {"contained": 3, "extra": _explore([0.5], 1.0, 1.0)}},
        {"rta": {"contained": 0, "extra": _explore([0.7, 0.8], 1.1, 1.1, back=1)}},
        {"assumptions": False, "rta": {"contained": 0, "extra": _explore([-3.0], 0.1, 0.1)}},
    ]
    p2a, p2b, near = exploration_report(recs).splitlines()
    assert "6 take-overs, 6 braking margins, 1 below 0, the smallest -0.050 m" in p2a
    assert "under the SC 0.900 m" in p2a
    assert "3 handed back" in p2b and "1 braked to a stop" in p2b
    assert "2 open at the horizon: 1 held from an AC whose output" in p2b
    assert "1 on the way back" in p2b
    assert near.endswith("RTA 0.900 m, explorer alone 0.000 m")


def _patrol(patrol, visited, landed, touch, start, ac=1.0, exits=(0, 0), sc=0, back=0, open_=0):
    return {
        "extra": {
            "patrol_steps": patrol,
            "visited": visited,
            "landed": landed,
            "touchdown_charge": touch,
            "landing_start": start,
            "collisions": 0,
            "empty": False,
            "battery_exits": exits[0],
            "motion_exits": exits[1],
            "ac_share_battery": ac,
            "ac_share_motion": ac,
            "sc_episodes": sc,
            "handed_back": back,
            "open_at_end": open_,
        }
    }


def test_patrol_report_gives_each_stacks_mission_and_p2b_per_module():
    recs = [
        {
            "rta": _patrol(500, 1, True, 0.01, 5.0, ac=0.5, sc=3, back=2, open_=1),
            "ac": _patrol(2000, 3, False, None, None, exits=(1, 0)),
            "sc": _patrol(0, 0, True, 0.02, 0.0, ac=0.0),
        },
        {
            "rta": _patrol(1500, 2, False, None, 15.0, sc=1, back=0, open_=1),
            "ac": _patrol(1000, 1, False, None, None),
        },
    ]
    lines = patrol_report(recs, 0.01).splitlines()
    rta = next(ln for ln in lines if ln.strip().startswith("RTA"))
    assert "patrol before the landing 10.00 s" in rta and "waypoints visited 1.50" in rta
    assert "landed 1, touchdown charge min 0.0100" in rta
    ac = next(ln for ln in lines if ln.strip().startswith("AC alone"))
    assert "battery 1 / motion 0" in ac and "patrol before the landing 15.00 s" in ac
    sc = next(ln for ln in lines if ln.strip().startswith("SC alone"))
    assert sc.strip().startswith("SC alone  1 ep: patrol before the landing 0.00 s")
    assert "2 take-overs, 1 flown to touchdown, 1 still descending" in lines[-2]
    assert "4 SC episodes, 2 handed back, 2 open at the end" in lines[-1]
