"""hjreach.rta: SOTER-style runtime assurance (numpy only; h5py for artifacts; never jax).

Declare topics and nodes (Figure 3), wrap an AC and an SC into an RTA module (Figure 7), compose
modules with plain nodes into a system, and run it with the discrete-event executor (Figure 5)::

    from hjreach.rta import Topic, node, rta, RTASystem, ContinuousPlant, simulate
    from hjreach.sets import Box

    State = Topic("State", default=[0.0, 0.0])
    Accel = Topic("Accel", default=[0.0], assumes=Box([-1.0], [1.0]))

    @node(period=0.01, subscribes=[State], publishes=[Accel])
    def ac(state, inputs): return state, {"Accel": [1.0]}

    @node(period=0.01, subscribes=[State], publishes=[Accel])
    def sc(state, inputs): return state, {"Accel": [-1.0]}

    m = rta("M", ac, sc, 0.1, phi_safer, ttf2d, phi_safe=phi_safe)
    trace = simulate(RTASystem([m]), 10.0, plant=ContinuousPlant(x0, ["Accel"], ["State"], derivative=f))
    print(trace.format()); trace.summary(); trace.to_mcap("run.mcap"); trace.to_csv("run.csv")

Modules: topics (Topic, Contract), node (Node, @node), module (rta, RTAModule), system
(RTASystem), plant (ContinuousPlant, gym_node), executor (Executor, simulate), trace (Trace,
Event), mcap_export (export_mcap), lookup (load_artifact: artifact tables as PhiSafer/TTF2D).
"""

from __future__ import annotations

from hjreach.rta.executor import Executor as Executor
from hjreach.rta.executor import UnsafeStartError as UnsafeStartError
from hjreach.rta.executor import simulate as simulate
from hjreach.rta.module import AC as AC
from hjreach.rta.module import SC as SC
from hjreach.rta.module import RTAModule as RTAModule
from hjreach.rta.module import rta as rta
from hjreach.rta.node import Node as Node
from hjreach.rta.node import NodeError as NodeError
from hjreach.rta.node import node as node
from hjreach.rta.plant import ContinuousPlant as ContinuousPlant
from hjreach.rta.plant import gym_node as gym_node
from hjreach.rta.system import RTASystem as RTASystem
from hjreach.rta.topics import Contract as Contract
from hjreach.rta.topics import Topic as Topic
from hjreach.rta.topics import topic as topic
from hjreach.rta.trace import Event as Event
from hjreach.rta.trace import Trace as Trace

__all__ = [
    "AC",
    "SC",
    "ContinuousPlant",
    "Contract",
    "Event",
    "Executor",
    "Node",
    "NodeError",
    "RTAModule",
    "RTASystem",
    "Topic",
    "Trace",
    "UnsafeStartError",
    "gym_node",
    "load_artifact",
    "node",
    "rta",
    "simulate",
    "topic",
]


def __getattr__(name: str):
    # lookup.py (artifact helper) imports h5py: load it only when asked for
    if name in ("load_artifact", "LoadedArtifact"):
        from hjreach.rta import lookup

        return getattr(lookup, name)
    raise AttributeError(f"module 'hjreach.rta' has no attribute {name!r}")
