"""The quadrotor study on RotorPy (hjreach.studies.quad10d): plant geometry, the model fit, and short
episodes of the three stacks with and without an injected AC fault."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from hjreach.studies.quad10d.ac import Fault, nearest_box_direction
from hjreach.studies.quad10d.fit import fit_attitude, model_step_response
from hjreach.studies.quad10d.plant import (
    IDX,
    PlantConfig,
    RotorPyPlant,
    model_attitude,
    segment_hits_boxes,
    tilt_angles,
    tilt_quaternion,
)
from hjreach.studies.quad10d.scenario import EpisodeSpec, Study

pytestmark = pytest.mark.slow  # pipeline-sized: kept out of the fast subset (-m "not slow")

BOX_LO = np.array([[2.0, 2.0, 0.0]])
BOX_HI = np.array([[6.0, 6.5, 4.0]])
FAULT = Fault("max_tilt_to_building", 0.5)


@pytest.fixture(scope="module")
def study():
    return Study()


# ------------------------------------------------------------------------------------ geometry


def test_segment_test_finds_a_box_crossed_between_samples():
    # both ends outside, the segment crosses the box: a sample-only check would miss it
    assert segment_hits_boxes(np.array([1.0, 4.0, 1.0]), np.array([7.0, 4.0, 1.0]), BOX_LO, BOX_HI)[
        0
    ]
    # passes over the roof (z = 4.1) and beside the corner: no hit
    assert not segment_hits_boxes(
        np.array([1.0, 4.0, 4.1]), np.array([7.0, 4.0, 4.1]), BOX_LO, BOX_HI
    )[0]
    assert not segment_hits_boxes(
        np.array([1.0, 7.0, 1.0]), np.array([7.0, 6.6, 1.0]), BOX_LO, BOX_HI
    )[0]
    # touching a face counts (closed box); a degenerate segment inside counts
    assert segment_hits_boxes(np.array([6.0, 3.0, 1.0]), np.array([8.0, 3.0, 1.0]), BOX_LO, BOX_HI)[
        0
    ]
    assert segment_hits_boxes(np.array([3.0, 3.0, 1.0]), np.array([3.0, 3.0, 1.0]), BOX_LO, BOX_HI)[
        0
    ]


def test_tilt_roundtrip_and_model_omega_matches_theta_dot(study):
    for tx, ty in ((0.1, -0.2), (-0.17, 0.05), (0.0, 0.0)):
        assert np.allclose(tilt_angles(tilt_quaternion(tx, ty)), (tx, ty), atol=1e-12)
    # on a RotorPy flight, omega - d1 theta must equal the finite-difference theta rate
    d1 = 8.0
    plant = RotorPyPlant(PlantConfig(d1=d1), study.map, study.art.axes, cmd_topic="c")
    x = plant.initial_state([10.0, 10.0, 2.0])
    xs = [x]
    for k in range(40):
        u = np.array([math.radians(10) * (1 if k < 20 else -1), math.radians(-5), 9.81 / 0.91])
        x = plant.advance(x, {"c": u}, 0.005)
        xs.append(x)
    att = np.array([model_attitude(s[IDX["q"]], s[IDX["w"]], d1) for s in xs])
    th = att[:, :2]
    thdot_fd = (th[2:] - th[:-2]) / 0.01
    thdot_model = att[1:-1, 2:] - d1 * th[1:-1]
    assert np.max(np.abs(thdot_fd - thdot_model)) < 0.02 * max(1.0, np.max(np.abs(thdot_model)))


def test_nearest_box_direction_points_at_the_closest_house(study):
    d = nearest_box_direction(np.array([9.0, 4.0, 2.0]), study.map)  # house_sw's east face at x = 6
    assert np.allclose(d, [-1.0, 0.0])


# ------------------------------------------------------------------------------------ fit


def test_fit_recovers_known_attitude_parameters():
    dt, truth = 0.01, (250.0, 260.0, 40.0)
    us = [np.r_[np.full(80, a), np.zeros(40)] for a in (0.05, 0.1, -0.17)]
    ths = [model_step_response(*truth, u, dt) for u in us]
    (n0, d0, d1), r = fit_attitude(us, ths, dt)
    assert np.allclose((n0, d0, d1), truth, rtol=1e-3)
    assert np.max(np.abs(r)) < 1e-6


def test_model_step_response_dc_gain():
    th = model_step_response(10.0, 10.0, 8.0, np.full(2000, 0.1), 0.01)
    assert abs(th[-1] - 0.1) < 1e-6  # n0 / d0 = 1


# ------------------------------------------------------------------------------------ episodes


def test_sc_only_is_collision_free_and_tracks_within_the_teb(study):
    r, _ = study.run(EpisodeSpec(stack="sc", start=(10.5, 10.0, 2.0), horizon=20.0))
    assert r.collisions == 0 and r.phi_safe_exits == 0  # phi_safe: the closed form (the monitor)
    assert r.ac_share == 0.0
    assert r.visited >= 1  # the slow mission (0.3 m/s) makes progress (g1 is 5 m away)
    assert r.max_err_xy < r.teb_xy and r.max_err_z < r.teb_z


def test_ac_only_with_max_tilt_fault_collides(study):
    r, _ = study.run(
        EpisodeSpec(
            stack="ac", start=(10.5, 10.0, 2.0), horizon=8.0, fault=FAULT, stop_when_visited=False
        )
    )
    assert r.collisions == 1 and r.collision_time is not None and r.collision_time < 8.0
    assert r.closest_approach == 0.0


def test_rta_with_max_tilt_fault_does_not_collide_and_hands_back(study):
    spec = EpisodeSpec(
        stack="rta",
        start=(10.5, 10.0, 2.0),
        horizon=12.0,
        fault=FAULT,
        stop_when_visited=False,
        overtime=40.0,
    )
    r, trace = study.run(spec)
    assert r.collisions == 0 and r.closest_approach > 1.0 and r.phi_safe_exits == 0
    assert r.switches >= 3 and r.sc_episodes >= 2
    # P2b: every SC episode hands back; one open at the horizon is flown on to its hand-back
    assert r.handed_back == r.sc_episodes
    sw = trace.switches("quad10d")
    assert sw[0].data["to"] == "AC" and [e.data["to"] for e in sw[1:3]] == ["SC", "AC"]
    # cut inside the first SC episode: the run is flown on past the horizon to its hand-back, the
    # same flight up to there; the mission's figures (AC share, switches) are the horizon's
    t_sc, t_back = sw[1].time, sw[2].time
    h = (t_sc + t_back) / 2
    cut, ctrace = study.run(replace(spec, horizon=h))
    csw = ctrace.switches("quad10d")
    assert [(e.time_ns, e.data["to"]) for e in csw] == [(e.time_ns, e.data["to"]) for e in sw[:3]]
    assert ctrace.end_ns == sw[2].time_ns and cut.overtime == pytest.approx(t_back - h)
    assert cut.handed_back == cut.sc_episodes == cut.handed_back_late == 1
    assert cut.switches == 2 and cut.duration == pytest.approx(h)
    assert cut.ac_share == pytest.approx(t_sc / h)


@pytest.mark.parametrize("kind", ["nan", "exception"])
def test_a_transient_fault_ends_and_the_ac_gets_control_back(study, kind):
    # NaN (or a raising AC) over [1.0, 2.0) s: the module contains it, the SC takes over at once; once
    # the AC proposes valid commands again the DM hands back (the guard); a permanent one never does
    spec = EpisodeSpec(stack="rta", start=(10.5, 10.0, 2.0), horizon=6.0, stop_when_visited=False)
    glitch, gtrace = study.run(replace(spec, fault=Fault(kind, 1.0, duration=1.0)))
    broken, trace = study.run(replace(spec, fault=Fault(kind, 1.0)))
    for r in (glitch, broken):
        assert r.collisions == 0 and r.phi_safe_exits == 0 and r.sc_episodes >= 1
    # P2b after the glitch: its SC episode hands back once the NaN is over (later take-overs by the
    # now healthy AC's own route may still be open at the horizon)
    gsw = gtrace.switches("quad10d")
    assert [e.data["to"] for e in gsw[:3]] == ["AC", "SC", "AC"]
    assert 1.0 <= gsw[1].time <= 1.11 and gsw[2].time >= 2.0
    assert glitch.handed_back >= glitch.sc_episodes - 1 >= 0
    assert glitch.ac_share > broken.ac_share + 0.3
    sw = trace.switches("quad10d")
    assert [e.data["to"] for e in sw] == ["AC", "SC"] and 1.0 <= sw[1].time <= 1.11
    # P2b's first half still holds for the broken AC: the SC reaches PhiSafer, the guard withholds
    assert broken.open_in_phi_safer == 1 and trace.withheld_handbacks["quad10d"] > 0


def test_rta_nominal_flight_hands_back_every_episode(study):
    r, _ = study.run(EpisodeSpec(stack="rta", start=(10.5, 10.0, 2.0), horizon=15.0))
    assert r.collisions == 0
    assert r.ac_share > 0.0
    assert r.handed_back >= r.sc_episodes - 1


def test_the_monitor_judges_phi_safe_on_its_closed_form(study):
    """The study's phi_safe is the closed form: it contains the tables' under-approximation, holds
    at a street state the coarse tables cannot decide, and fails in a house, toward a wall and on
    NaN."""
    from synth.quad10d.checks import spec_from_artifact
    from synth.workspace import planar_margin

    art = study.art
    wmap, spec = spec_from_artifact(art.artifact)
    rng = np.random.default_rng(0)
    lo, hi = art.domain()
    X = rng.uniform(lo, hi, size=(400, len(art.axes)))
    X[:, 6:] = 0.0
    for s in X:
        if art.phi_safe(s):
            assert study.phi_safe(s)
    s = np.zeros(len(art.axes))
    s[:3], s[4] = (10.95, 10.0, 2.0), 0.5  # crossroads, heading north at 0.5 m/s
    assert study.phi_safe(s) and planar_margin(s[[0, 1, 3, 4]][None], wmap, spec)[0] > 0
    inside = s.copy()
    inside[:2] = (4.0, 4.0)  # house_sw
    assert not study.phi_safe(inside)
    toward = s.copy()
    toward[:2], toward[3], toward[4] = (7.5, 4.0), -2.0, 0.0  # at the speed limit toward house_sw
    assert not study.phi_safe(toward)
    assert not study.phi_safe(np.full(len(art.axes), np.nan))


def test_rotorpy_worst_attitude_commands_stay_in_the_artifacts_take_over_set(study):
    # RotorPy flown open loop with the fitted loop's worst +-10 deg bang-bang sequence per direction
    # (dynamics.attitude.worst_command, both tilt axes at once), from rest and from hand-back states
    # (an SC swing of +-20 deg, handed back at the first DM tick where the attitude is in the gate):
    # every (theta, omega) it reaches lies in the shipped rotorpy artifact's take-over set, and it
    # leaves the gate set (the model's own reachable set), which is the gap attitude_error_deg closes
    from dynamics.attitude import worst_command
    from hjreach.studies.quad10d.fit import _OPEN
    from hjreach.studies.quad10d.plant import CMD_TOPIC_DEFAULT
    from synth.quad10d.config import gate_set, handover_set

    p = dict(study.art.params)
    assert p["attitude_error_deg"] > 0  # the study flies the artifact made for RotorPy
    take, gate = handover_set(p), gate_set(p)
    n0, d0, d1 = p["n0"], p["d0"], p["d1"]
    u, dt, hover = math.radians(p["ac_theta_max_deg"]), 0.01, 9.81 / p["kT"]
    plant = RotorPyPlant(PlantConfig(kT=p["kT"], d1=d1), _OPEN, study.art.axes)

    def step(x, c):
        x = plant.advance(x, {CMD_TOPIC_DEFAULT: np.array([c, c, hover])}, dt)
        a = model_attitude(x[IDX["q"]], x[IDX["w"]], d1)
        return x, np.stack([a[[0, 2]], a[[1, 3]]])

    starts = [plant.initial_state([0.0, 0.0, 100.0])]
    for tau, sign in ((0.03, 1.0), (0.08, -1.0)):
        x = plant.initial_state([0.0, 0.0, 100.0])
        for k in range(1, 400):
            x, z = step(x, sign * math.radians(p["u_max_deg"]) if k * dt <= tau else 0.0)
            if k * dt > tau and k % 10 == 0 and gate.contains(z).all():
                break
        assert gate.contains(z).all()
        starts.append(x)
    worst_take, worst_gate = -np.inf, -np.inf
    for x0 in starts:
        for ang in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            ell = np.array([math.cos(ang), math.sin(ang) * gate.theta_max / gate.omega_max])
            ell /= np.linalg.norm(ell)
            x = x0.copy()
            for c in worst_command(n0, d0, d1, u, ell / np.linalg.norm(ell), dt, horizon=1.0):
                x, z = step(x, c)
                worst_take = max(worst_take, float(np.max(take.excess(z))))
                worst_gate = max(worst_gate, float(np.max(gate.excess(z))))
    assert worst_take <= 0.0, worst_take
    assert worst_gate > 0.0, worst_gate
