"""Trace export (MCAP read back with mcap's reader, CSV, rows), metrics, wall-clock mode, gym plant."""

from __future__ import annotations

import csv
import json
import time

import pytest
import test_rta_di as di
from test_rta_semantics import Accel, State, di_module, di_plant

from hjreach.rta import AC, SC, RTASystem, Topic, gym_node, node, rta, simulate
from hjreach.rta.node import to_ns
from hjreach.sets import Box


@pytest.fixture(scope="module")
def run():
    m = di_module()
    return simulate(RTASystem([m]), 12.0, plant=di_plant([0.0, 0.0], substep=5e-3))


def test_summary_time_in_ac_matches_switch_times(run):
    sw = run.switches("M")
    assert len(sw) >= 4
    t_ac, on = 0.0, None
    for e in sw:
        if e.data["to"] == AC:
            on = e.time
        else:
            t_ac += e.time - on
            on = None
    if on is not None:
        t_ac += 12.0 - on
    s = run.summary()
    assert s["modules"]["M"]["time_in_ac_s"] == pytest.approx(t_ac, abs=1e-12)
    assert s["modules"]["M"]["switches"] == len(sw) and s["violations"] == 0
    assert s["duration_s"] == 12.0


def test_mcap_export_reads_back(run, tmp_path):
    from mcap.reader import make_reader

    path = run.to_mcap(tmp_path / "run.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        assert schemas == {
            "hjreach.rta.Event": "jsonschema",
            "hjreach.rta.Mode": "jsonschema",
            "hjreach.rta.TopicValue": "jsonschema",
        }
        for s in summary.schemas.values():
            json.loads(s.data)  # valid JSON schema text
        msgs = {}
        last = -1
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert channel.message_encoding == "json" and message.log_time >= last
            last = message.log_time
            msgs.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    switches = msgs["/rta/switch"]
    assert [(t, d["data"]["to"]) for t, d in switches] == [
        (e.time_ns, e.data["to"]) for e in run.switches()
    ]
    modes = msgs["/rta/mode/M"]
    assert modes[0][1]["mode"] == SC and len(modes) == len(switches) + 1
    n_state = sum(1 for _, n, _ in run.samples if n == "State")
    assert len(msgs["/topics/State"]) == n_state and len(msgs["/topics/Accel"]) > 0
    _, v = msgs["/topics/State"][5]
    assert len(v["value"]) == 2


def test_csv_and_rows(run, tmp_path):
    rows = run.to_rows()
    assert (
        len(rows) == len(run.events)
        and rows[0]["kind"] == "start_check"
        and rows[1]["kind"] == "switch"
    )
    path = run.to_csv(tmp_path / "events.csv")
    with open(path) as fh:
        back = list(csv.DictReader(fh))
    assert len(back) == len(rows)
    assert json.loads(back[1]["data"])["to"] == AC and float(back[2]["time"]) == rows[2]["time"]
    assert "switch" in run.format()


def test_wall_clock_keeps_periods_and_forces_sc_on_dm_deadline_miss():
    delta = 0.05
    slow = {"on": False}

    def phi_safer(s):
        if slow["on"]:
            time.sleep(0.07)  # the DM step overruns its period
        return di.ttf(s) > 3 * delta

    m0 = di_module(delta=delta, ac_period=0.01, sc_period=0.01, ac_law=lambda s: 0.0)
    m = rta("M", m0.ac, m0.sc, delta, phi_safer, m0.ttf2d, phi_safe=di.phi_safe)
    t0 = time.monotonic()
    tr = simulate(RTASystem([m]), 0.3, plant=di_plant([0.0, 0.0], substep=0.01), wall_clock=True)
    wall = time.monotonic() - t0
    assert 0.28 <= wall < 0.6, f"wall-clock run took {wall} s"
    assert tr.switches()[0].data["to"] == AC and not tr.of("deadline_miss")
    # now make the DM overrun: the decision it took (AC) is overridden to SC and the miss traced
    slow["on"] = True
    tr = simulate(RTASystem([m]), 0.12, plant=di_plant([0.0, 0.0], substep=0.01), wall_clock=True)
    misses = [e for e in tr.of("deadline_miss") if e.source == "M.DM"]
    assert misses and misses[0].time_ns == 0 and misses[0].data["lateness_s"] > 0.01
    sw = tr.switches()
    assert [e.data["reason"] for e in sw[:2]] == ["phi_safer", "dm_deadline_miss"]
    assert sw[1].time_ns == 0


def test_gym_env_as_discrete_plant_node():
    gym = pytest.importorskip("gymnasium")
    env = gym.make("MountainCarContinuous-v0")
    Obs = Topic("Obs", default=[-0.5, 0.0])
    Act = Topic("Act", default=[0.0], assumes=Box([-1.0], [1.0]))
    Done = Topic("Done", default=False, dtype=bool)

    @node(period=1, subscribes=[Obs], publishes=[Act])
    def ac(_, inputs):
        return None, {"Act": [1.0 if inputs["Obs"][1] >= 0 else -1.0]}  # energy pumping

    @node(period=1, subscribes=[Obs], publishes=[Act])
    def sc(_, inputs):
        return None, {"Act": [0.0]}

    m = rta("car", ac, sc, 1, lambda s: True, lambda s: False)
    plant = gym_node(env, action_topic="Act", obs_topic="Obs", seed=0, terminated_topic="Done")
    tr = simulate(
        RTASystem([m], nodes=[plant], topics=[Done]), 500, stop_when=lambda t: bool(t["Done"])
    )
    steps = tr.final_states["env"]["steps"]
    assert tr.final_topics["Done"] and tr.final_topics["Obs"][0] >= 0.45
    assert tr.end_ns == to_ns(steps) and steps < 499
    assert tr.switches()[0].time_ns == 0 and tr.summary()["modules"]["car"]["fraction_ac"] == 1.0
    env.close()


def test_wall_clock_reports_an_ac_deadline_miss_without_forcing_sc():
    """Only a DM miss forces SC; a late AC is reported (node, lateness) and control stays with it."""
    delta = 0.05
    m0 = di_module(delta=delta, ac_period=0.01, sc_period=0.01, ac_law=lambda s: 0.0)

    @node(period=0.01, subscribes=["State"], publishes=["Accel"], init=0, name="AC")
    def slow_ac(n, inputs):
        if n == 3:
            time.sleep(0.03)  # the 4th step (t = 0.03) overruns its 0.01 s period
        return n + 1, {"Accel": [0.0]}

    m = rta("M", slow_ac, m0.sc, delta, m0.phi_safer, m0.ttf2d, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([m]), 0.2, plant=di_plant([0.0, 0.0], substep=0.01), wall_clock=True)
    misses = tr.of("deadline_miss", "AC")
    assert misses and misses[0].time_ns == to_ns(0.03) and misses[0].data["lateness_s"] > 0.015
    assert not tr.of("deadline_miss", "M.DM")
    assert [e.data["reason"] for e in tr.switches()] == ["phi_safer"]
    assert tr.summary()["deadline_misses"] == len(tr.of("deadline_miss"))


# ------------------------------------------------------------------- overtime (P2b past the horizon)
def _sc_intervals(tr):
    return [(a, b) for a, b, mode in tr.mode_intervals("M") if mode == SC and a > 0]


def test_overtime_finishes_the_sc_episode_open_at_the_horizon(run):
    """A run cut inside an SC episode goes on to that episode's hand-back and no further; before the
    cut it is the same run, and the horizon's figures can be taken from it."""
    a, b = _sc_intervals(run)[0]  # an SC episode of the 12 s reference run, handed back at b
    until = (a + b) / 2e9
    tr = simulate(
        RTASystem([di_module()]), until, plant=di_plant([0.0, 0.0], substep=5e-3), overtime=5.0
    )
    assert tr.horizon_ns == to_ns(until) and tr.end_ns == b
    assert [(e.time_ns, e.data["to"]) for e in tr.switches("M")] == [
        (e.time_ns, e.data["to"]) for e in run.switches("M") if e.time_ns <= b
    ]
    assert tr.time_in_ac("M", to_ns(until)) == pytest.approx(run.time_in_ac("M", to_ns(until)))
    # without overtime it stops at the horizon, still in SC
    cut = simulate(RTASystem([di_module()]), until, plant=di_plant([0.0, 0.0], substep=5e-3))
    assert cut.end_ns == to_ns(until) and list(cut.mode_intervals("M"))[-1][2] == SC


def test_overtime_is_unused_when_the_ac_is_in_control_and_bounded_when_none_hands_back(run):
    (_a, b), *_ = _sc_intervals(run)
    t_ac = (b + 0.2e9) / 1e9  # just after a hand-back: the AC flies
    tr = simulate(
        RTASystem([di_module()]), t_ac, plant=di_plant([0.0, 0.0], substep=5e-3), overtime=5.0
    )
    assert tr.end_ns == to_ns(t_ac)
    # PhiSafer never holds after the take-over: the SC keeps control, the run ends at until + overtime
    m = rta("M", di_module().ac, di_module().sc, 0.1, lambda s: s[0] < 0.5, di.make_ttf2d(0.1))
    tr = simulate(RTASystem([m]), 6.0, plant=di_plant([0.0, 0.0], substep=5e-3), overtime=2.0)
    assert [e.data["to"] for e in tr.switches("M")][-1] == SC and tr.end_ns == to_ns(8.0)
    with pytest.raises(Exception, match="overtime"):
        simulate(RTASystem([di_module()]), 1.0, plant=di_plant([0.0, 0.0]), overtime=-1.0)


def test_overtime_ends_at_a_withheld_hand_back():
    """An AC that raises from 1 s on: the SC takes over, reaches PhiSafer, and the guard withholds
    every hand-back; that is the episode's end for the overtime (φ_safer reached, the AC refused)."""

    @node(period=0.01, subscribes=[State], publishes=[Accel], init=0, name="AC")
    def ac(t, inputs):
        if t >= 100:
            raise RuntimeError("broken")
        return t + 1, {"Accel": [di.A]}

    m = di_module()
    m = rta("M", ac, m.sc, 0.1, m.phi_safer, m.ttf2d, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([m]), 1.05, plant=di_plant([0.0, 0.0], substep=5e-3), overtime=30.0)
    to_sc = [e.time_ns for e in tr.switches("M") if e.data["to"] == SC]
    assert to_sc and to_sc[-1] == to_ns(1.0)
    w = tr.last_withheld_ns["M"]
    assert tr.end_ns == w > to_ns(1.05) and tr.withheld_handbacks["M"] == 1
    assert m.phi_safer(tr.final_topics["State"])


def test_summary_and_mcap_carry_the_horizon_and_the_initial_modes(run, tmp_path):
    """A run that went past its horizon says so: the summary gives the horizon's own AC figures and
    the overtime, and the MCAP file carries them with the initial modes, so a reader need not guess."""
    from mcap.reader import make_reader

    a, b = _sc_intervals(run)[0]
    until = (a + b) / 2e9
    tr = simulate(
        RTASystem([di_module()]),
        until,
        plant=di_plant([0.0, 0.0], substep=5e-3),
        overtime=5.0,
        initial_modes={"M": AC},
    )
    s = tr.summary()
    assert s["horizon_s"] == pytest.approx(until) and s["overtime_s"] == pytest.approx(
        b / 1e9 - until
    )
    m = s["modules"]["M"]
    assert m["time_in_ac_horizon_s"] == pytest.approx(tr.time_in_ac("M", to_ns(until)))
    assert m["fraction_ac_horizon"] == pytest.approx(m["time_in_ac_horizon_s"] / until)
    # the overtime is the SC's, up to its hand-back: no AC time past the horizon
    assert s["overtime_s"] > 0 and m["time_in_ac_horizon_s"] == pytest.approx(m["time_in_ac_s"])
    assert run.summary()["horizon_s"] == pytest.approx(12.0)
    path = tr.to_mcap(tmp_path / "ot.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
        modes = [
            json.loads(msg.data)["mode"]
            for _, ch, msg in reader.iter_messages(topics=["/rta/mode/M"], log_time_order=True)
        ]
    run_meta = meta["hjreach.run"]
    assert int(run_meta["horizon_ns"]) == to_ns(until) and int(run_meta["end_ns"]) == b
    assert json.loads(run_meta["initial_modes"]) == {"M": AC} and modes[0] == AC
    assert json.loads(run_meta["summary"])["overtime_s"] == pytest.approx(s["overtime_s"])
