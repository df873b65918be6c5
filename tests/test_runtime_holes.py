"""Four runtime holes closed (each test fails on the runtime before the fix):
random same-instant order keeps the plant first; nodes can change only their own outputs; a check
that is off says so; the artifact's time unit is checked against the module's periods."""

from __future__ import annotations

import numpy as np
import pytest

from hjreach.errors import WellFormednessError
from hjreach.resources import data_file
from hjreach.rta import RTASystem, Topic, load_artifact, node, rta, simulate
from hjreach.rta.executor import Executor
from hjreach.sets import Box

Count = Topic("Count", default=[0.0])
Cmd = Topic("Cmd", default=[0.0], assumes=Box([-1.0], [1.0]))


def _counting_system(seen: list):
    """A discrete plant node publishing its own step count k at t = k·0.1, and a module whose DM
    and both controllers record what they saw: with the plant first they always see k."""

    @node(period=0.1, publishes=[Count], init=0, name="world", role="plant")
    def world(k, inputs):
        return k + 1, {"Count": [float(k)]}

    def ctrl(name):
        @node(period=0.1, subscribes=[Count], publishes=[Cmd], init=0, name=name)
        def c(k, inputs):
            seen.append((name, k, float(inputs["Count"][0])))
            return k + 1, {"Cmd": [0.0]}

        return c

    def phi_safer(s):
        seen.append(("dm", None, float(s[0])))
        return True

    m = rta(
        "M",
        ctrl("ac"),
        ctrl("sc"),
        0.1,
        phi_safer,
        lambda s: False,
        state_of=lambda inputs: np.asarray(inputs["Count"], float),
    )
    return RTASystem([m], nodes=[world])


@pytest.mark.parametrize("seed", range(6))
def test_random_same_instant_order_still_fires_the_plant_first(seed):
    seen: list = []
    simulate(_counting_system(seen), 3.0, rng=np.random.default_rng(seed))
    ctrl = [(k, c) for name, k, c in seen if name in ("ac", "sc")]
    assert len(ctrl) >= 60
    # controller step k runs at t = k·0.1, right after the plant's step k published k
    assert all(c == k for k, c in ctrl), [x for x in ctrl if x[0] != x[1]][:5]
    dm = [c for name, _, c in seen if name == "dm"]
    assert dm == [float(i) for i in range(len(dm))], (
        "the DM decides on the state of its own instant"
    )


def test_a_node_cannot_forge_another_nodes_view_or_a_topic_default():
    State = Topic("FState", default=[1.0, 2.0])
    Out = Topic("FOut", default=[0.0], assumes=Box([-10.0], [10.0]))
    got = []

    @node(period=0.1, subscribes=[State], publishes=[Out], name="forger")
    def forger(_, inputs):
        a = inputs["FState"]
        try:
            a.setflags(
                write=True
            )  # today's inputs were the topic's own arrays, read-only only by flag
        except ValueError:
            pass
        else:
            a[0] = 99.0
        return None, {"FOut": [0.0]}

    @node(period=0.1, subscribes=[State], publishes=["Seen"], name="reader")
    def reader(_, inputs):
        got.append(float(inputs["FState"][0]))
        return None, {"Seen": [0.0]}

    Seen = Topic("Seen", default=[0.0])
    sysm = RTASystem([], nodes=[forger, reader], topics=[State, Out, Seen])
    Executor(sysm).run(0.5)
    assert got and all(v == 1.0 for v in got), got
    assert State.default[0] == 1.0  # the declaration (shared by later runs) is untouched
    got.clear()
    Executor(RTASystem([], nodes=[reader], topics=[State, Seen])).run(0.2)
    assert got and all(v == 1.0 for v in got)


def test_a_check_that_is_off_says_so():
    seen: list = []
    tr = simulate(_counting_system(seen), 1.0)
    s = tr.summary()
    assert s["violations"] is None and s["phi_safe_checked"] == []
    assert "not checked" in tr.safety_line() and "0 violations" not in tr.safety_line()
    start = tr.of("start_check")
    assert len(start) == 1 and "skipped" in start[0].detail and "M" in start[0].data["skipped"]


def test_the_artifact_time_unit_is_checked_against_the_module_periods():
    art = load_artifact(data_file("mountaincar_default.h5"))
    assert art.time_unit == "step" and art.plant_step == 1.0
    X = Topic("MCState", default=[-0.5, 0.0])
    A = Topic("MCAction", default=[0.0], assumes=Box([-1.0], [1.0]))

    def ctl(name, period):
        @node(period=period, subscribes=[X], publishes=[A], name=name)
        def c(_, inputs):
            return None, {"MCAction": [0.0]}

        return c

    rta("ok", ctl("ac", 1.0), ctl("sc", 1.0), artifact=art)  # Δ = 1 step of 1 s
    with pytest.raises(WellFormednessError, match="whole number"):
        rta("quarter", ctl("ac", 0.25), ctl("sc", 0.25), 1.0, artifact=art)
    with pytest.raises(WellFormednessError, match="plant steps"):
        rta("seconds", ctl("ac", 0.1), ctl("sc", 0.1), 0.1, artifact=art)
