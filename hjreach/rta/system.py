"""RTA systems: a composition of RTA modules plus plain nodes (SOTER §3.3, §4.1).

    RTASystem(modules=[M0, M1], nodes=[sensor, app], topics=[State, Control, ...])

Modules must be composable: their nodes are disjoint and their outputs are disjoint. Plain nodes
(sensors, a discrete-step plant, application nodes) sit beside the modules; no topic may be
published by two of {a module, a plain node}. Every topic a node names must be declared, either in
`topics` or as a Topic object in a node's subscribes/publishes (two different declarations of one
name are refused). The system's attributes follow §3.3: OS (outputs of all nodes) and IS (inputs
nobody publishes, i.e. environment inputs).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hjreach.errors import ConfigError, WellFormednessError
from hjreach.rta.module import RTAModule
from hjreach.rta.node import Node
from hjreach.rta.topics import Topic


def _same_topic(a: Topic, b: Topic) -> bool:
    return a is b or (a.dtype == b.dtype and a.shape == b.shape
                      and np.array_equal(a.default, b.default) and a.contract == b.contract)


@dataclass(frozen=True)
class RTASystem:
    """A checked composition. Build with `RTASystem(modules, nodes=..., topics=...)`."""

    modules: tuple[RTAModule, ...]
    nodes: tuple[Node, ...]
    topics: Mapping[str, Topic] = field(repr=False)

    def __init__(self, modules: Iterable[RTAModule] = (), *, nodes: Iterable[Node] = (),
                 topics: Iterable[Topic] = ()):
        mods, plain = tuple(modules), tuple(nodes)
        for m in mods:
            if not isinstance(m, RTAModule):
                raise ConfigError("RTASystem.modules", f"expected RTAModule objects (use rta()), got {m!r}")
        for n in plain:
            if not isinstance(n, Node):
                raise ConfigError("RTASystem.nodes", f"expected Node objects (use @node), got {n!r}")
        # composability 1: nodes disjoint (by name: names are identities in the semantics)
        owner: dict[str, str] = {}          # node name -> module name ("" for a plain node)
        for m in mods:
            if sum(o.name == m.name for o in mods) > 1:
                raise WellFormednessError(m.name, "composition", "two modules share this name")
            for nm in m.nodes:
                if nm in owner:
                    raise WellFormednessError(m.name, "composition (disjoint nodes)",
                                              f"node '{nm}' also belongs to module '{owner[nm]}'")
                owner[nm] = m.name
        for n in plain:
            if n.name in owner:
                mod = owner[n.name] or n.name
                raise WellFormednessError(mod, "composition (disjoint nodes)",
                                          f"plain node '{n.name}' is also a node of "
                                          f"{'module ' + repr(owner[n.name]) if owner[n.name] else 'the system'}")
            owner[n.name] = ""
        # composability 2: outputs disjoint (a module is one publisher: AC and SC share O(M))
        publisher: dict[str, str] = {}      # topic -> module name, or "node '<name>'"
        for m in mods:
            for t in m.outputs:
                if t in publisher:
                    raise WellFormednessError(m.name, "composition (disjoint outputs)",
                                              f"topic '{t}' is also published by module '{publisher[t]}'")
                publisher[t] = m.name
        for n in plain:
            for t in n.publishes:
                if t in publisher:
                    raise WellFormednessError(publisher[t], "composition (disjoint outputs)",
                                              f"topic '{t}' is also published by plain node '{n.name}'")
                publisher[t] = f"node '{n.name}'"
        # topic declarations
        decl: dict[str, Topic] = {}

        def add(t: Topic, where: str) -> None:
            if t.name in decl and not _same_topic(decl[t.name], t):
                raise ConfigError(f"topic '{t.name}'", f"declared twice with different types or "
                                  f"contracts (second time by {where})")
            decl.setdefault(t.name, t)

        for t in topics:
            if not isinstance(t, Topic):
                raise ConfigError("RTASystem.topics", f"expected Topic objects, got {t!r}")
            add(t, "topics=")
        all_nodes: list[Node] = [*plain]
        for m in mods:
            all_nodes += [m.ac, m.sc]
        for n in all_nodes:
            for t in n.topics.values():
                add(t, f"node '{n.name}'")
        for m in mods:
            for nm in m.subscribes:
                if nm not in decl:
                    raise ConfigError(f"module '{m.name}'", f"DM reads undeclared topic '{nm}'")
        for n in all_nodes:
            for nm in (*n.subscribes, *n.publishes):
                if nm not in decl:
                    raise ConfigError(f"node '{n.name}'", f"uses undeclared topic '{nm}' "
                                      "(pass it in topics= or as a Topic object)")
        for m in mods:
            m.check_topics(decl)
        object.__setattr__(self, "modules", mods)
        object.__setattr__(self, "nodes", plain)
        object.__setattr__(self, "topics", dict(decl))

    @property
    def outputs(self) -> frozenset[str]:
        """OS: every topic some node of the system publishes."""
        out: set[str] = set()
        for m in self.modules:
            out |= set(m.outputs)
        for n in self.nodes:
            out |= set(n.publishes)
        return frozenset(out)

    @property
    def inputs(self) -> frozenset[str]:
        """IS: topics read by some node (or DM) and published by none (environment inputs)."""
        read: set[str] = set()
        for m in self.modules:
            read |= set(m.subscribes)
        for n in self.nodes:
            read |= set(n.subscribes)
        return frozenset(read - self.outputs)

    def module(self, name: str) -> RTAModule:
        for m in self.modules:
            if m.name == name:
                return m
        raise KeyError(f"no module named '{name}' (have {[m.name for m in self.modules]})")

    def compose(self, other: RTASystem) -> RTASystem:
        """S1 ∪ S2 (§4.1), refused unless all modules are composable."""
        return RTASystem([*self.modules, *other.modules], nodes=[*self.nodes, *other.nodes],
                         topics=[*self.topics.values(), *other.topics.values()])


def system(modules: Sequence[RTAModule] = (), **kwargs) -> RTASystem:
    """Shorthand for `RTASystem(modules, nodes=..., topics=...)`."""
    return RTASystem(modules, **kwargs)
