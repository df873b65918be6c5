"""Replay of SOTER's semantics (§3.3, Figures 4, 5) on small systems with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import test_rta_di as di

from hjreach.errors import ConfigError, SafeControllerError, WellFormednessError
from hjreach.rta import (
    AC,
    SC,
    ContinuousPlant,
    Contract,
    Executor,
    NodeError,
    RTASystem,
    Topic,
    UnsafeStartError,
    gym_node,
    node,
    rta,
    simulate,
)
from hjreach.rta.node import to_ns
from hjreach.sets import Ball, Box

State = Topic("State", default=[0.0, 0.0])
Accel = Topic("Accel", default=[0.0], assumes=Box([-di.A], [di.A]))


def di_module(delta=0.1, ac_period=0.01, sc_period=0.01, ac_law=lambda s: di.A, k=3.0, **kw):
    @node(period=ac_period, subscribes=[State], publishes=[Accel], init=0, name="AC")
    def ac(n, inputs):
        return n + 1, {"Accel": [ac_law(inputs["State"])]}

    @node(period=sc_period, subscribes=[State], publishes=[Accel], init=0, name="SC")
    def sc(n, inputs):
        return n + 1, {"Accel": [di.sc_command(inputs["State"][1])]}

    return rta(
        "M",
        ac,
        sc,
        delta,
        di.make_phi_safer(delta, k),
        di.make_ttf2d(delta),
        phi_safe=di.phi_safe,
        **kw,
    )


def di_plant(x0, substep=2e-3):
    return ContinuousPlant(x0, ["Accel"], ["State"], derivative=di.derivative, substep=substep)


# --------------------------------------------------------------------------- Figure 4 / 5
def test_starts_in_sc_and_switches_to_ac_only_inside_phi_safer():
    m = di_module()
    # far from the wall at rest: in φ_safer, so the first DM step (t = 0) hands over
    tr = simulate(RTASystem([m]), 20.0, plant=di_plant([0.0, 0.0]))
    sw = tr.switches("M")
    assert sw and sw[0].data["from"] == SC and sw[0].time_ns == 0
    assert len(sw) >= 3, "AC (accelerating to the wall) must be taken over and handed back"
    for e in sw:
        assert e.time_ns % m.delta_ns == 0, "the DM only decides at its calendar times"
        if e.data["to"] == AC:
            assert e.data["reason"] == "phi_safer" and m.phi_safer(np.array(e.state))
        else:
            assert e.data["reason"] == "ttf2d" and m.ttf2d(np.array(e.state))
    assert not tr.violations
    # OE: while the AC is in control the SC's publishes (always -A here) never reach the topic
    ac_on = [(a, b) for a, b, mode in tr.mode_intervals("M") if mode == AC]
    assert ac_on and tr.ignored_publishes["SC"] > 0
    # ... while both controllers' local states advanced at every one of their 2000 calendar steps
    assert tr.final_states["SC"] == tr.final_states["AC"] == tr.steps["SC"] == 2000
    for t, name, v in tr.samples:
        if name == "Accel" and any(a <= t < b for a, b in ac_on):
            assert v == (di.A,), (t, v)
    s = tr.summary()["modules"]["M"]
    assert 0 < s["time_in_ac_s"] < 20.0 and s["to_ac"] == s["to_sc"] + (
        tr.final_states["M.DM"] == AC
    )


def test_stays_in_sc_when_never_in_phi_safer_and_ac_still_steps():
    m = di_module(ac_law=lambda s: 0.7)
    # at rest 0.05 m from the wall: T = sqrt(0.05) ~ 0.22 s < 3Δ; the SC backs away at VB and
    # hands over after T > 0.3; forbid that by a φ_safer that never holds
    m = rta("M", m.ac, m.sc, 0.1, lambda s: False, m.ttf2d, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([m]), 2.0, plant=di_plant([di.P - 0.05, 0.0]))
    assert not tr.switches()
    assert tr.final_states["M.DM"] == SC
    # AC local state advanced at every one of its 200 calendar steps although disabled
    assert tr.final_states["AC"] == 200 and tr.steps["AC"] == 200
    assert tr.ignored_publishes["AC"] == 200
    assert all(v != (0.7,) for t, name, v in tr.samples if name == "Accel")
    assert tr.final_topics["Accel"][0] in (0.0, -di.A)


def test_switches_to_sc_when_ttf2d_holds():
    delta = 0.1
    m = di_module(delta)
    x0 = di.state_at_ttf(0.55, 1.0)  # T = 0.55 > 3Δ: handed over at t = 0
    tr = simulate(RTASystem([m]), 1.0, plant=di_plant(x0))
    sw = tr.switches()
    assert [e.data["to"] for e in sw[:2]] == [AC, SC]
    # T decreases at rate 1 under +A: T(0.3) = 0.25 > 0.2 stays, T(0.4) = 0.15 <= 2Δ switches
    assert sw[1].time_ns == to_ns(0.4)
    assert abs(di.ttf(sw[1].state) - 0.15) < 1e-9


def test_exact_calendar_periods_coincide():
    m = di_module(delta=0.1, ac_period=0.01, sc_period=0.03)
    tr = simulate(
        RTASystem([m]), 10.0, plant=di_plant([0.0, 0.0], substep=0.01), record_topics=False
    )
    assert tr.steps["AC"] == 1000 and tr.steps["M.DM"] == 100 and tr.steps["SC"] == 334


# --------------------------------------------------------------------------- contracts
def _sensor_system(values):
    Out = Topic("Out", default=[0.0], assumes=Box([-1.0], [1.0]))
    seq = list(values)

    @node(period=0.1, publishes=[Out], init=0, role="sensor")
    def src(k, inputs):
        return k + 1, ({"Out": [seq[k]]} if k < len(seq) else {})

    return RTASystem([], nodes=[src])


def test_contract_drops_bad_publish_and_old_value_stays():
    tr = simulate(_sensor_system([0.5, 3.0, float("nan"), -0.25, 1.5]), 1.0)
    dropped = tr.of("dropped_publish")
    assert [round(e.time, 9) for e in dropped] == [0.1, 0.2, 0.4]
    assert "outside the declared set" in dropped[0].data["reason"]
    assert "non-finite" in dropped[1].data["reason"]
    vals = [(round(t / 1e9, 9), v[0]) for t, name, v in tr.samples if name == "Out"]
    assert vals == [(0.0, 0.5), (0.3, -0.25)]
    assert tr.final_topics["Out"][0] == -0.25


def test_predicate_contract_and_environment_inputs():
    Goal = Topic("Goal", default=[0.0], assumes=Ball([0.0], 5.0), predicate=lambda v: v[0] >= 0)
    Echo = Topic("Echo", default=[0.0])

    @node(period=0.1, subscribes=[Goal], publishes=[Echo])
    def echo(_, inputs):
        return None, {"Echo": inputs["Goal"]}

    sysm = RTASystem([], nodes=[echo])
    assert sysm.inputs == {"Goal"}
    tr = simulate(
        sysm,
        1.0,
        inputs=[
            (0.25, "Goal", [2.0]),
            (0.45, "Goal", [-1.0]),
            (0.55, "Goal", [7.0]),
            (0.65, "Goal", [float("nan")]),
        ],
    )
    refused = tr.of("refused_input")
    assert [round(e.time, 9) for e in refused] == [0.45, 0.55, 0.65]
    assert "predicate" in refused[0].data["reason"]
    assert tr.final_topics["Echo"][0] == 2.0
    with pytest.raises(Exception, match="not an environment input"):
        simulate(sysm, 1.0, inputs=[(0.1, "Echo", [1.0])])
    # a predicate that answers with a float (bool(nan) is True) or raises admits nothing
    for pred in (lambda v: float("nan"), lambda v: 1 / 0, lambda v: np.array([True, True])):
        assert "predicate" in Contract(None, pred).violation(np.array([1.0]))
    assert Contract(None, lambda v: np.True_).violation(np.array([1.0])) is None
    # a lossy cast is a refusal, not a rounding
    Count = Topic("Count", default=[0], dtype=np.int64)
    Flag = Topic("Flag", default=False, dtype=bool)
    for topic_, bad in ((Count, [0.7]), (Count, np.array([np.nan])), (Flag, 0.5)):
        arr, why = topic_.admit(bad)
        assert arr is None and "not exactly representable" in why, (topic_.name, bad, why)
    assert Count.admit([3.0])[0].tolist() == [3] and Flag.admit(1.0)[0]


def test_nan_publish_by_ac_is_contained_and_sc_takes_over_at_that_event():
    calls = {"n": 0}

    def law(s):
        calls["n"] += 1
        return float("nan") if calls["n"] == 25 else 0.0

    m = di_module(ac_law=law)
    tr = simulate(RTASystem([m]), 1.0, plant=di_plant([0.0, 0.0]))
    faults = tr.of("contained_fault")
    assert len(faults) == 1 and faults[0].time_ns == to_ns(0.24)
    sw = tr.switches()
    assert sw[1].data == {"from": AC, "to": SC, "reason": "ac_fault"} and sw[1].time_ns == to_ns(
        0.24
    )
    assert sw[2].data["to"] == AC and sw[2].time_ns == to_ns(0.3)  # handed back at the next DM step
    assert np.all(np.isfinite(tr.final_topics["Accel"]))
    assert not any(np.isnan(v[0]) for t, n, v in tr.samples if n == "Accel")


def test_ac_exception_contained_sc_takes_over():
    def law(s):
        if s[0] > 1.0:
            raise RuntimeError("policy crashed")
        return di.A

    m = di_module(ac_law=law)
    tr = simulate(RTASystem([m]), 3.0, plant=di_plant([0.0, 0.0]))
    faults = tr.of("contained_fault")
    assert faults and "RuntimeError: policy crashed" in faults[0].detail
    first = faults[0]
    sw = [e for e in tr.switches() if e.data["reason"] == "ac_fault"]
    assert sw and sw[0].time_ns == first.time_ns
    assert not tr.violations


def test_sc_exception_stops_the_run_loudly():
    @node(period=0.01, subscribes=[State], publishes=[Accel], name="AC")
    def ac(_, inputs):
        return None, {"Accel": [0.0]}

    @node(period=0.01, subscribes=[State], publishes=[Accel], init=0, name="SC")
    def sc(n, inputs):
        if n == 7:
            raise ZeroDivisionError("bad gain")
        return n + 1, {"Accel": [0.0]}

    m = rta("M", ac, sc, 0.1, lambda s: False, lambda s: True, phi_safe=di.phi_safe)
    with pytest.raises(SafeControllerError, match="SC.*bad gain") as ei:
        simulate(RTASystem([m]), 1.0, plant=di_plant([0.0, 0.0]))
    tr = ei.value.trace
    assert tr.of("sc_fault")[0].time_ns == to_ns(0.07) and tr.end_ns == to_ns(0.07)


def test_plain_node_exception_is_an_error_with_trace():
    @node(period=0.1, publishes=["X"], init=0)
    def boom(k, inputs):
        if k == 3:
            raise ValueError("sensor unplugged")
        return k + 1, {"X": [1.0]}

    with pytest.raises(NodeError, match="sensor unplugged") as ei:
        simulate(RTASystem([], nodes=[boom], topics=[Topic("X", [0.0])]), 1.0)
    assert ei.value.trace.end_ns == to_ns(0.3)


def test_refuses_start_outside_phi_safe():
    m = di_module()
    with pytest.raises(UnsafeStartError, match="outside φ_safe"):
        simulate(RTASystem([m]), 1.0, plant=di_plant([di.P - 0.1, 1.0]))  # f = P + 0.4
    simulate(RTASystem([m]), 0.05, plant=di_plant([di.P - 0.5, 1.0]))  # f = P: allowed


# --------------------------------------------------------------------------- well-formedness
def _pair(ac_period=0.01, sc_period=0.01, ac_pub=("Accel",), sc_pub=("Accel",)):
    ac = node(period=ac_period, subscribes=["State"], publishes=list(ac_pub), name="AC")(
        lambda s, i: (s, {})
    )
    sc = node(period=sc_period, subscribes=["State"], publishes=list(sc_pub), name="SC")(
        lambda s, i: (s, {})
    )
    return ac, sc


def test_p1a_and_p1b_violations_refused():
    f = lambda s: True
    with pytest.raises(WellFormednessError, match="'Mod' violates P1a.*AC"):
        rta("Mod", *_pair(ac_period=0.2), 0.1, f, f)
    with pytest.raises(WellFormednessError, match="'Mod' violates P1a.*SC"):
        rta("Mod", *_pair(sc_period=0.11), 0.1, f, f)
    with pytest.raises(WellFormednessError, match="'Mod' violates P1b"):
        rta("Mod", *_pair(sc_pub=("Accel", "Other")), 0.1, f, f)
    rta("Mod", *_pair(ac_period=0.1, sc_period=0.05), 0.1, f, f)  # δ = Δ is allowed


def test_node_inputs_outputs_disjoint():
    with pytest.raises(NodeError, match="disjoint"):
        node(period=0.1, subscribes=["A"], publishes=["A"])(lambda s, i: (s, {}))


class FakeArtifact:
    """Duck-typed LoadedArtifact (the fields rta() checks)."""

    def __init__(self, delta=0.1, ac_period=0.01, sc_period=0.01, input_set=None):
        input_set = Box([-1.0], [1.0]) if input_set is None else input_set
        self.delta, self.ac_period, self.sc_period, self.input_set = (
            delta,
            ac_period,
            sc_period,
            input_set,
        )
        self.phi_safer = self.ttf2d = self.phi_safe = lambda s: True


def test_artifact_consistency_checked():
    ac = node(period=0.01, subscribes=[State], publishes=[Accel], name="AC")(lambda s, i: (s, {}))
    sc = node(period=0.02, subscribes=[State], publishes=[Accel], name="SC")(lambda s, i: (s, {}))
    ok = rta("Mod", ac, sc, artifact=FakeArtifact(sc_period=0.02))
    assert ok.delta == 0.1
    with pytest.raises(WellFormednessError, match="artifact Δ"):
        rta("Mod", ac, sc, 0.3, artifact=FakeArtifact())  # run with a larger Δ than synthesized
    with pytest.raises(WellFormednessError, match="artifact SC period"):
        rta("Mod", ac, sc, artifact=FakeArtifact(sc_period=0.01))
    with pytest.raises(WellFormednessError, match="artifact AC period"):
        rta("Mod", ac, sc, artifact=FakeArtifact(ac_period=0.005, sc_period=0.02))
    with pytest.raises(WellFormednessError, match="artifact Δ"):
        rta("Mod", ac, sc, 0.1 + 1e-6, artifact=FakeArtifact(sc_period=0.02))  # equal means equal
    # a raw record's input set (to_dict() plus "topic") is understood too
    raw = FakeArtifact(
        sc_period=0.02, input_set={"type": "box", "lo": [-0.5], "hi": [0.5], "topic": "Accel"}
    )
    with pytest.raises(WellFormednessError, match="not inside"):
        rta("Mod", ac, sc, artifact=raw)
    # an artifact that encodes no phi_safe set gives the module none (instead of a predicate that
    # raises and so refuses every start)
    no_safe = FakeArtifact(sc_period=0.02)
    no_safe.sets = ("phi_safer", "ttf2d")
    assert rta("Mod", ac, sc, artifact=no_safe).phi_safe is None
    assert ok.phi_safe is not None
    with pytest.raises(WellFormednessError, match="not inside the artifact's input set"):
        rta("Mod", ac, sc, artifact=FakeArtifact(sc_period=0.02, input_set=Box([-0.5], [0.5])))
    # names only: the set check waits for the system, which knows the Topic
    ac2, sc2 = _pair(sc_period=0.02)
    m = rta("Mod", ac2, sc2, artifact=FakeArtifact(sc_period=0.02, input_set=Ball([0.0], 0.5)))
    with pytest.raises(WellFormednessError, match="not inside"):
        RTASystem([m], topics=[State, Accel])


# --------------------------------------------------------------------------- composition
def test_composition_refuses_overlapping_outputs_and_shared_nodes():
    f = lambda s: False
    ac, sc = _pair()
    m1 = rta("M1", ac, sc, 0.1, f, f)
    ac2 = node(period=0.01, subscribes=["State"], publishes=["Accel"], name="AC2")(
        lambda s, i: (s, {})
    )
    sc2 = node(period=0.01, subscribes=["State"], publishes=["Accel"], name="SC2")(
        lambda s, i: (s, {})
    )
    m2 = rta("M2", ac2, sc2, 0.1, f, f)
    with pytest.raises(WellFormednessError, match="disjoint outputs"):
        RTASystem([m1, m2], topics=[State, Accel])
    m3 = rta(
        "M3",
        ac,
        node(period=0.01, subscribes=["State"], publishes=["Accel"], name="SC3")(
            lambda s, i: (s, {})
        ),
        0.1,
        f,
        f,
    )
    with pytest.raises(WellFormednessError, match="disjoint nodes"):
        RTASystem([m1, m3], topics=[State, Accel])
    pl = node(period=0.1, publishes=["Accel"], name="Other")(lambda s, i: (s, {}))
    with pytest.raises(WellFormednessError, match="disjoint outputs"):
        RTASystem([m1], nodes=[pl], topics=[State, Accel])
    # disjoint modules compose, and IS/OS follow §3.3
    B = Topic("B", [0.0])
    ac4 = node(period=0.01, subscribes=["State"], publishes=[B], name="AC4")(lambda s, i: (s, {}))
    sc4 = node(period=0.01, subscribes=["State"], publishes=[B], name="SC4")(lambda s, i: (s, {}))
    both = RTASystem([m1], topics=[State, Accel]).compose(
        RTASystem([rta("M4", ac4, sc4, 0.1, f, f)], topics=[State])
    )
    assert both.outputs == {"Accel", "B"} and both.inputs == {"State"}


def test_random_same_instant_orders_are_reproducible_and_safe():
    m = di_module()
    sysm = RTASystem([m])
    a = simulate(sysm, 5.0, plant=di_plant([0.0, 0.0]), rng=np.random.default_rng(3))
    b = simulate(sysm, 5.0, plant=di_plant([0.0, 0.0]), rng=np.random.default_rng(3))
    assert [e.to_dict() for e in a.events] == [e.to_dict() for e in b.events]
    assert not a.violations and a.switches()


def test_trajectory_check_finds_breach_between_events():
    """A plain controller (no RTA) drives into the wall; the violation is found on a sub-step
    before the next event, at the closed-form time T(x0)."""

    @node(period=0.5, subscribes=[State], publishes=[Accel], role="app")
    def push(_, inputs):
        return None, {"Accel": [di.A]}

    dummy_sc = node(period=0.5, subscribes=[State], publishes=["Dummy"], name="dsc")(
        lambda s, i: (s, {})
    )
    dummy_ac = node(period=0.5, subscribes=[State], publishes=["Dummy"], name="dac")(
        lambda s, i: (s, {})
    )
    m = rta("W", dummy_ac, dummy_sc, 0.5, lambda s: False, lambda s: True, phi_safe=di.phi_safe)
    x0 = di.state_at_ttf(0.73, 0.5)
    tr = simulate(
        RTASystem([m], nodes=[push], topics=[Topic("Dummy", [0.0])]),
        2.0,
        plant=di_plant(x0, substep=1e-3),
    )
    v = tr.violations[0]
    assert v.data["where"] == "trajectory" and abs(v.time - 0.73) <= 1.5e-3


def test_class_node_and_closed_form_advance_plant():
    """A node declared as a small class; a plant given by its exact flow map instead of f."""

    class Counter:
        def init(self):
            return 0

        def step(self, n, inputs):
            return n + 1, {"Accel": [di.A if inputs["State"][0] < 5 else 0.0]}

    ac = node(period=0.05, subscribes=[State], publishes=[Accel], name="AC")(Counter())
    assert ac.initial_state() == 0 and ac.period_ns == 50_000_000
    sc = node(period=0.05, subscribes=[State], publishes=[Accel], name="SC")(
        lambda s, i: (s, {"Accel": [di.sc_command(i["State"][1])]})
    )
    m = rta("M", ac, sc, 0.1, di.make_phi_safer(0.1), di.make_ttf2d(0.1), phi_safe=di.phi_safe)

    def flow(x, u, dt):
        a = u["Accel"][0]
        return [x[0] + x[1] * dt + a * dt * dt / 2, x[1] + a * dt]

    plant = ContinuousPlant([0.0, 0.0], ["Accel"], ["State"], advance=flow, substep=0.05)
    tr = simulate(RTASystem([m]), 2.0, plant=plant)
    assert tr.final_states["AC"] == 40
    # accelerating at A from rest while p < 5: exact p(t) = t^2/2 at the event times (AC in control)
    p1 = next(v[0] for t, n, v in tr.samples if n == "State" and t == to_ns(1.0))
    assert p1 == pytest.approx(0.5, abs=1e-12)


# --------------------------------------------------------------------------- unsound corners
def test_same_instant_order_plant_then_dm_then_controllers():
    """Default order at a shared instant: the plant's observation is written, the DM decides on it,
    then the controllers act: the AC's first command is published at the very instant of hand-over."""
    m = di_module()
    tr = simulate(RTASystem([m]), 0.05, plant=di_plant([0.0, 0.0]))
    assert tr.switches()[0].time_ns == 0
    first = [(t, v) for t, n, v in tr.samples if n == "Accel"]
    assert first[0] == (0, (di.A,))  # AC (enabled at t = 0 by the DM) published at t = 0
    assert tr.samples[0][:2] == (0, "State")  # the plant wrote first


@pytest.mark.parametrize("bad", [float("nan"), 0.5, np.array([True, True])])
def test_predicate_answers_that_are_not_one_bool_count_as_unsafe(bad):
    """bool(nan) is True: a predicate returning a float (or several values) must not hand over, and
    a ttf2d returning one must take over. Each refusal is traced as a contained fault."""
    m = di_module()
    never = rta("M", m.ac, m.sc, 0.1, lambda s: bad, m.ttf2d, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([never]), 0.35, plant=di_plant([0.0, 0.0]))
    assert not tr.switches() and tr.final_states["M.DM"] == SC
    faults = tr.of("contained_fault", "M.DM")
    assert len(faults) == 4
    assert ("not a bool" in faults[0].detail) or ("2 values" in faults[0].detail)
    takeover = rta("M", m.ac, m.sc, 0.1, m.phi_safer, lambda s: bad, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([takeover]), 0.15, plant=di_plant([0.0, 0.0]))
    assert [(e.time_ns, e.data["to"]) for e in tr.switches()] == [(0, AC), (to_ns(0.1), SC)]


def test_dm_predicate_exception_in_sc_mode_is_traced():
    m = di_module()

    def boom(s):
        raise KeyError("table missing")

    mod = rta("M", m.ac, m.sc, 0.1, boom, m.ttf2d, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([mod]), 0.25, plant=di_plant([0.0, 0.0]))
    assert not tr.switches()
    faults = tr.of("contained_fault", "M.DM")
    assert [e.time_ns for e in faults] == [0, to_ns(0.1), to_ns(0.2)]
    assert "KeyError" in faults[0].detail and faults[0].state == (0.0, 0.0)


def test_refuses_start_when_plant_observation_is_refused_or_nan():
    Bounded = Topic("State", default=[0.0, 0.0], assumes=Box([-20.0, -2.0], [20.0, 2.0]))

    @node(period=0.01, subscribes=[Bounded], publishes=[Accel], name="AC")
    def ac(_, inputs):
        return None, {"Accel": [0.0]}

    @node(period=0.01, subscribes=[Bounded], publishes=[Accel], name="SC")
    def sc(_, inputs):
        return None, {"Accel": [-di.A]}

    m = rta("M", ac, sc, 0.1, lambda s: False, lambda s: True, phi_safe=di.phi_safe)
    # v0 = -3 violates the topic contract: the DM would otherwise decide on the default (0, 0)
    with pytest.raises(
        UnsafeStartError, match="initial observation on 'State' that the topic contract refuses"
    ):
        simulate(RTASystem([m]), 0.1, plant=di_plant([0.0, -3.0]))
    m2 = di_module()
    with pytest.raises(
        UnsafeStartError, match="initial observation on 'State' that the topic contract refuses"
    ):
        simulate(RTASystem([m2]), 0.1, plant=di_plant([float("nan"), 0.0]))
    nan_phi = ContinuousPlant(
        [0.0, 0.0], ["Accel"], ["State"], derivative=di.derivative, phi_safe=lambda x: float("nan")
    )
    with pytest.raises(UnsafeStartError, match="plant"):
        simulate(RTASystem([m2]), 0.1, plant=nan_phi)


def test_ac_returning_undeclared_topic_is_contained_and_its_state_advances():
    @node(period=0.01, subscribes=[State], publishes=[Accel], init=0, name="AC")
    def ac(n, inputs):
        return n + 1, {"Accel": [0.0], "Steer": [1.0]}

    m0 = di_module()
    m = rta("M", ac, m0.sc, 0.1, m0.phi_safer, m0.ttf2d, phi_safe=di.phi_safe)
    tr = simulate(RTASystem([m]), 0.05, plant=di_plant([0.0, 0.0]))
    assert tr.final_states["AC"] == 5
    assert "undeclared topics ['Steer']" in tr.of("contained_fault", "AC")[0].detail
    assert [e.data["reason"] for e in tr.switches()] == ["phi_safer", "ac_fault"]


def test_environment_input_before_start_refused():
    Goal = Topic("Goal", default=[0.0])
    Echo = Topic("Echo", default=[0.0])
    echo = node(period=0.1, subscribes=[Goal], publishes=[Echo])(
        lambda s, i: (s, {"Echo": i["Goal"]})
    )
    with pytest.raises(ConfigError, match="before the run starts"):
        simulate(RTASystem([], nodes=[echo]), 1.0, inputs=[(-0.1, "Goal", [1.0])])


def test_refused_plant_observation_means_unknown_state_and_sc():
    """A discrete plant (env node) whose observation turns NaN: the publish is dropped and the topic
    keeps its old value, but that value is stale: the DM takes over and φ_safe counts as left,
    instead of both judging the last good state."""

    class Env:
        k = 0

        def reset(self, seed=None):
            self.k = 0
            return np.array([0.0, 0.0]), {}

        def step(self, a):
            self.k += 1
            obs = np.array([np.nan, 0.0]) if self.k == 3 else np.array([0.1 * self.k, 0.0])
            return obs, 0.0, False, False, {}

    m0 = di_module(delta=0.1, ac_period=0.1, sc_period=0.1, ac_law=lambda s: 0.0)
    plant = gym_node(Env(), action_topic="Accel", obs_topic="State", period=0.1)
    tr = simulate(RTASystem([m0], nodes=[plant]), 0.65)
    assert [round(e.time, 9) for e in tr.of("dropped_publish", "env")] == [0.3]
    sw = [(round(e.time, 9), e.data["to"]) for e in tr.switches()]
    assert sw == [(0.0, AC), (0.3, SC), (0.4, AC)]
    assert "state unknown" in tr.switches()[1].data["reason"]
    v = tr.violations
    assert len(v) == 1 and round(v[0].time, 9) == 0.3 and "state unknown" in v[0].data["where"]
    assert [round(e.time, 9) for e in tr.of("violation_end")] == [0.4]


def test_plant_that_raises_stops_the_run_with_its_trace():
    def f(x, u):
        if x[0] > 0.5:
            raise FloatingPointError("model blew up")
        return di.derivative(x, u)

    plant = ContinuousPlant([0.0, 0.0], ["Accel"], ["State"], derivative=f, substep=1e-2)
    with pytest.raises(NodeError, match="plant.*dynamics raised FloatingPointError") as ei:
        simulate(RTASystem([di_module()]), 5.0, plant=plant)
    assert ei.value.trace.switches()[0].data["to"] == AC and ei.value.trace.end_ns > 0


# --------------------------------------------------------------------------- AC-only contract
def _wide_module(ac_law, sc_value, ac_box):
    Wide = Topic("Wide", default=[0.0], assumes=Box([-2.0], [2.0]))
    Obs = Topic("Obs", default=[0.0])

    @node(period=0.1, subscribes=[Obs], publishes=[Wide], init=0, name="wAC")
    def ac(n, inputs):
        return n + 1, {"Wide": [ac_law(n)]}

    @node(period=0.1, subscribes=[Obs], publishes=[Wide], init=0, name="wSC")
    def sc(n, inputs):
        return n + 1, {"Wide": [sc_value]}

    m = rta(
        "W",
        ac,
        sc,
        0.1,
        lambda s: True,
        lambda s: False,
        state_of=lambda tp: tp["Obs"],
        ac_assumes={"Wide": ac_box},
    )
    return RTASystem([m], topics=[Wide, Obs])


def test_ac_contract_refuses_what_the_topic_admits_and_the_sc_may_still_send_it():
    # the AC sends 1.5 from its 4th step on: inside the topic's [-2, 2], outside its own [-1, 1]
    sys_ = _wide_module(lambda n: 0.5 if n < 3 else 1.5, 1.8, Box([-1.0], [1.0]))
    tr = simulate(sys_, 1.0)
    dropped = tr.of("dropped_publish")
    assert dropped and all("AC contract" in e.data["reason"] for e in dropped)
    assert {e.source for e in dropped} == {"wAC"}
    assert round(dropped[0].time, 9) == 0.3
    # the contained fault hands control to the SC, whose 1.8 (outside the AC's box) is admitted
    vals = {round(t / 1e9, 9): v[0] for t, name, v in tr.samples if name == "Wide"}
    assert vals[0.0] == 0.5 and vals[0.3] == 1.8
    assert all(v in (0.5, 1.8) for v in vals.values())


def test_ac_contract_must_name_an_output_and_be_a_set():
    with pytest.raises(ConfigError, match="not an output"):
        Obs = Topic("Obs", default=[0.0])
        Wide = Topic("Wide", default=[0.0])

        @node(period=0.1, subscribes=[Obs], publishes=[Wide], name="a")
        def a(_, i):
            return None, {}

        @node(period=0.1, subscribes=[Obs], publishes=[Wide], name="b")
        def b(_, i):
            return None, {}

        rta("X", a, b, 0.1, lambda s: True, lambda s: False, ac_assumes={"Other": Box([0], [1])})


@pytest.mark.parametrize("fault", ["raise", "nan", "out_of_contract"])
def test_a_faulty_ac_is_not_handed_control_back_until_it_proposes_a_valid_command(fault):
    """The hand-back guard: after an AC fault φ_safer alone does not hand back; the AC must first
    make a valid proposal. An AC faulty over [0.2, 1.2) s, at rest deep inside φ_safer (every DM
    step there would hand back by Figure 4 alone), gets control back only at the first DM step
    after its first valid proposal."""
    calls = {"n": 0}
    bad = {"raise": None, "nan": float("nan"), "out_of_contract": 2 * di.A}[fault]

    def law(s):
        calls["n"] += 1  # call k runs at t = (k - 1) * 0.01 s
        if 21 <= calls["n"] <= 120:
            if bad is None:
                raise RuntimeError("policy crashed")
            return bad
        return 0.0

    tr = simulate(RTASystem([di_module(ac_law=law)]), 2.0, plant=di_plant([0.0, 0.0]))
    sw = tr.switches()
    assert [e.data["to"] for e in sw] == [AC, SC, AC]
    assert sw[1].time_ns == to_ns(0.2) and sw[1].data["reason"] == "ac_fault"
    # the first valid proposal is the step at 1.2 s; the DM at 1.2 s decides before it (default
    # order: DMs, then controllers), so the hand-back is the DM step at 1.3 s
    assert sw[2].time_ns == to_ns(1.3) and sw[2].data["reason"] == "phi_safer"
    assert tr.withheld_handbacks == {"M": 10}  # the DM steps at 0.3 .. 1.2 s
    assert not tr.violations
    # a disabled AC's raise is still traced; its out-of-contract proposals are not publishes
    faults = tr.of("contained_fault", "AC")
    assert len(faults) == (100 if fault == "raise" else 1)


def test_a_module_may_start_in_ac_only_where_ttf2d_is_false():
    """initial_modes resumes a mission mid-way: the AC drives from t = 0 (its time counts from
    0), the DM still takes over when TTF2D fires; a start in AC inside TTF2D is refused."""
    m = di_module(ac_law=lambda s: di.A)  # accelerates toward the wall
    x0 = [0.0, 0.0]
    assert not m.ttf2d(np.array(x0))
    tr = Executor(RTASystem([m]), plant=di_plant(x0)).run(20.0, initial_modes={"M": AC})
    sw = tr.switches()
    assert sw and sw[0].data == {"from": AC, "to": SC, "reason": "ttf2d"}
    assert tr.initial_modes == {"M": AC}
    first = next(tr.mode_intervals("M"))
    assert first == (0, sw[0].time_ns, AC)
    assert not tr.violations
    near = di.state_at_ttf(0.15, 1.0)  # T = 0.15 s <= 2Δ: inside TTF2D
    assert m.ttf2d(np.asarray(near))
    with pytest.raises(UnsafeStartError, match="starts in AC mode where TTF2D holds"):
        Executor(RTASystem([m]), plant=di_plant(list(near))).run(1.0, initial_modes={"M": AC})
    with pytest.raises(ConfigError, match="no module named 'X'"):
        Executor(RTASystem([m]), plant=di_plant(x0)).run(1.0, initial_modes={"X": AC})
