"""The runtime against a real artifact (artifacts/mountaincar_default.h5) and gymnasium's car."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hjreach.errors import WellFormednessError
from hjreach.rta import AC, RTASystem, Topic, gym_node, load_artifact, node, rta, simulate
from hjreach.sets import Box

ART = Path(__file__).resolve().parents[1] / "artifacts" / "mountaincar_default.h5"


@pytest.fixture(scope="module")
def art():
    if not ART.exists():
        pytest.skip(f"{ART} not built")
    return load_artifact(ART)


def _nodes(art, box):
    State = Topic("State", default=[-0.5, 0.0])
    Act = Topic(art.input_topic or "Act", default=[0.0], assumes=box)

    @node(period=art.ac_period, subscribes=[State], publishes=[Act], name="AC")
    def ac(_, inputs):  # pushes left toward the cliff: the worst case for this model
        return None, {Act.name: [-1.0]}

    @node(period=art.sc_period, subscribes=[State], publishes=[Act], name="SC")
    def sc(_, inputs):
        return None, {Act.name: np.asarray(art.control(inputs["State"]), float).reshape(-1)}

    return State, Act, ac, sc


def test_from_artifact_checks_and_runs(art):
    _, Act, ac, sc = _nodes(art, Box([-1.0], [1.0]))
    m = rta("car", ac, sc, artifact=art)
    assert m.delta == art.delta and m.phi_safe is not None
    with pytest.raises(WellFormednessError, match="artifact Δ"):
        rta("car", ac, sc, 2 * art.delta, artifact=art)
    _, _, ac2, sc2 = _nodes(art, Box([-1.5], [1.5]))
    with pytest.raises(WellFormednessError, match="not inside the artifact's input set"):
        rta("car", ac2, sc2, artifact=art)
    gym = pytest.importorskip("gymnasium")
    env = gym.make("MountainCarContinuous-v0")
    plant = gym_node(env, action_topic=Act.name, obs_topic="State", seed=1)
    tr = simulate(RTASystem([m], nodes=[plant]), 60, record_topics=False)
    assert len(tr.switches()) >= 2, "the cliff-bound AC must be handed control and taken over"
    assert not tr.violations  # φ_safe (the artifact's, margin applied) held at every plant step
    for e in tr.switches():
        s = np.array(e.state)
        assert art.phi_safer(s) if e.data["to"] == AC else art.ttf2d(s)
    env.close()


def test_minimal_example_runs_and_prints_its_switch_trace():
    """examples/minimal_rta.py (the README's example): 10 s simulated, switches printed, no breach."""
    import subprocess
    import sys

    ex = Path(__file__).resolve().parents[1] / "examples" / "minimal_rta.py"
    out = subprocess.run(
        [sys.executable, str(ex)], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    lines = out.strip().splitlines()
    assert "SC -> AC (phi_safer)" in lines[0] and any("AC -> SC (ttf2d)" in x for x in lines)
    assert lines[-1].endswith("0 φ_safe violations") and "of 10 s" in lines[-1]
