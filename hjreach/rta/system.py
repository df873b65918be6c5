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

from hjreach.errors import ConfigError, WellFormednessError
from hjreach.rta.module import RTAModule
from hjreach.rta.node import Node
from hjreach.rta.topics import Topic


@dataclass(frozen=True)
class RTASystem:
    """A checked composition. Build with `RTASystem(modules, nodes=..., topics=...)`."""

    modules: tuple[RTAModule, ...]
    nodes: tuple[Node, ...]
    topics: Mapping[str, Topic] = field(repr=False)

    def __init__(
        self,
        modules: Iterable[RTAModule] = (),
        *,
        nodes: Iterable[Node] = (),
        topics: Iterable[Topic] = (),
    ):
        mods, plain = tuple(modules), tuple(nodes)
        for m in mods:
            if not isinstance(m, RTAModule):
                raise ConfigError(
                    "RTASystem.modules", f"expected RTAModule objects (use rta()), got {m!r}"
                )
        for n in plain:
            if not isinstance(n, Node):
                raise ConfigError(
                    "RTASystem.nodes", f"expected Node objects (use @node), got {n!r}"
                )
        # composability (§3.3): nodes disjoint and outputs disjoint, by name (names are identities
        # in the semantics). A module is one publisher (AC and SC share O(M)); a plain node is another.
        if len({m.name for m in mods}) != len(mods):
            dup = sorted({m.name for m in mods if sum(o.name == m.name for o in mods) > 1})
            raise WellFormednessError(dup[0], "composition", "two modules share this name")
        units = [(m.name, f"module '{m.name}'", m.nodes, m.outputs) for m in mods]
        units += [(n.name, f"plain node '{n.name}'", (n.name,), n.publishes) for n in plain]
        owner: dict[str, tuple[str, str]] = {}  # node name -> (unit name, unit label)
        publisher: dict[str, tuple[str, str]] = {}  # topic -> (unit name, unit label)
        for name, label, node_names, outs in units:
            for nm in node_names:
                if nm in owner:
                    raise WellFormednessError(
                        owner[nm][0],
                        "composition (disjoint nodes)",
                        f"node '{nm}' of {owner[nm][1]} is also a node of {label}",
                    )
                owner[nm] = (name, label)
            for t in outs:
                if t in publisher:
                    raise WellFormednessError(
                        publisher[t][0],
                        "composition (disjoint outputs)",
                        f"topic '{t}' is published by {publisher[t][1]} and also by {label}",
                    )
                publisher[t] = (name, label)
        # topic declarations
        decl: dict[str, Topic] = {}

        def add(t: Topic, where: str) -> None:
            if t.name in decl and decl[t.name] != t:
                raise ConfigError(
                    f"topic '{t.name}'",
                    f"declared twice with different types or contracts (second time by {where})",
                )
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
                    raise ConfigError(
                        f"node '{n.name}'",
                        f"uses undeclared topic '{nm}' (pass it in topics= or as a Topic object)",
                    )
        for m in mods:
            m.check_topics(decl)
        object.__setattr__(self, "modules", mods)
        object.__setattr__(self, "nodes", plain)
        object.__setattr__(self, "topics", dict(decl))

    def _publishers(self) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
        """(inputs, outputs) of every publisher: each module (its DM's inputs, O(M)) and plain node."""
        return (
            *((m.subscribes, m.outputs) for m in self.modules),
            *((n.subscribes, n.publishes) for n in self.nodes),
        )

    @property
    def outputs(self) -> frozenset[str]:
        """OS: every topic some node of the system publishes."""
        return frozenset(t for _, outs in self._publishers() for t in outs)

    @property
    def inputs(self) -> frozenset[str]:
        """IS: topics read by some node (or DM) and published by none (environment inputs)."""
        return frozenset(t for ins, _ in self._publishers() for t in ins) - self.outputs

    def module(self, name: str) -> RTAModule:
        """The module called `name` (KeyError listing the modules otherwise)."""
        for m in self.modules:
            if m.name == name:
                return m
        raise KeyError(f"no module named '{name}' (have {[m.name for m in self.modules]})")

    def compose(self, other: RTASystem) -> RTASystem:
        """S1 ∪ S2 (§4.1), refused unless all modules are composable."""
        return RTASystem(
            [*self.modules, *other.modules],
            nodes=[*self.nodes, *other.nodes],
            topics=[*self.topics.values(), *other.topics.values()],
        )


def system(modules: Sequence[RTAModule] = (), **kwargs) -> RTASystem:
    """Shorthand for `RTASystem(modules, nodes=..., topics=...)`."""
    return RTASystem(modules, **kwargs)
