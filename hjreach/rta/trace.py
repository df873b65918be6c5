"""The run trace: every event that matters for assurance, with its time and the state behind it.

Event kinds (`Event.kind`):

==================  ===========================================================================
"switch"            a module's mode changed; data: from, to, reason ("phi_safer", "ttf2d",
                    "ac_fault", "dm_deadline_miss", "non-finite state", ...); state: DM state
"dropped_publish"   a publish refused by the topic contract (old value kept); data: node, topic,
                    value, reason
"refused_input"     an environment input refused by the topic contract; data: topic, value, reason
"deadline_miss"     wall-clock mode: a step finished after its deadline (scheduled time + period);
                    data: node, scheduled_s, lateness_s
"contained_fault"   an AC raised or published out of contract, or a DM could not decide (its
                    state_of / predicate raised or gave no bool, non-finite state); SC in control
"sc_fault"          the SC raised or published out of contract: the run stopped
"violation"         φ_safe left (recorded on entry; data: module, where = "trajectory"|"event")
"violation_end"     back inside φ_safe
"start_check"       the t = 0 check of φ_safe: data: checked (names), skipped (names with no φ_safe)
==================  ===========================================================================

A check that is off says so: `Trace.unchecked` names the modules (and the plant) that have no φ_safe;
`summary()["violations"]` is None when nothing was checked, and `safety_line()` says
"φ_safe not checked" instead of "0 violations".

Times are integer nanoseconds of (simulated or wall-clock) run time; `Event.time` is seconds.
Optionally the trace also holds every accepted topic value (`Trace.samples`, for MCAP export).
`Trace.summary()` gives metrics: time in AC per module, switches, violations, drops, misses.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SWITCH = "switch"
DROPPED_PUBLISH = "dropped_publish"
REFUSED_INPUT = "refused_input"
DEADLINE_MISS = "deadline_miss"
CONTAINED_FAULT = "contained_fault"
SC_FAULT = "sc_fault"
VIOLATION = "violation"
VIOLATION_END = "violation_end"
START_CHECK = "start_check"
KINDS = (
    SWITCH,
    DROPPED_PUBLISH,
    REFUSED_INPUT,
    DEADLINE_MISS,
    CONTAINED_FAULT,
    SC_FAULT,
    VIOLATION,
    VIOLATION_END,
    START_CHECK,
)


def _plain(x: Any) -> Any:
    """JSON-friendly copy (numpy arrays -> lists, non-finite floats -> strings)."""
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if np.isfinite(f) else str(f)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


@dataclass(frozen=True)
class Event:
    """One trace event. `source` is the module or node it concerns."""

    time_ns: int
    kind: str
    source: str
    detail: str
    state: tuple[float, ...] | None = None
    data: Mapping[str, Any] = field(default_factory=dict)

    @property
    def time(self) -> float:
        return self.time_ns / 1e9

    def to_dict(self) -> dict:
        return {
            "time": self.time,
            "time_ns": self.time_ns,
            "kind": self.kind,
            "source": self.source,
            "detail": self.detail,
            "state": None if self.state is None else _plain(list(self.state)),
            "data": _plain(dict(self.data)),
        }


@dataclass
class Trace:
    """Events, optional topic samples and per-module mode history of one run."""

    modules: tuple[str, ...] = ()
    events: list[Event] = field(default_factory=list)
    samples: list[tuple[int, str, tuple]] = field(default_factory=list)
    start_ns: int = 0
    end_ns: int = 0
    ignored_publishes: dict[str, int] = field(default_factory=dict)
    withheld_handbacks: dict[str, int] = field(default_factory=dict)
    #: per module, the time (ns) of the last withheld hand-back: PhiSafer held then (P2b's "φ_safer
    #: reached again") though the AC had not proposed a valid command since its fault
    last_withheld_ns: dict[str, int] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=dict)
    final_topics: dict[str, np.ndarray] = field(default_factory=dict)
    final_states: dict[str, Any] = field(default_factory=dict)
    checked: tuple[str, ...] = ()
    unchecked: tuple[str, ...] = ()
    initial_modes: dict[str, str] = field(
        default_factory=dict
    )  # module -> mode at t = 0 (SC if absent)
    #: the run's requested end (`Executor.run`'s `until`); past it only overtime (None: not known)
    horizon_ns: int | None = None

    def add(
        self, time_ns: int, kind: str, source: str, detail: str, state: Any = None, **data: Any
    ) -> Event:
        st = (
            None
            if state is None
            else tuple(float(v) for v in np.ravel(np.asarray(state, dtype=float)))
        )
        ev = Event(int(time_ns), kind, source, detail, st, data)
        self.events.append(ev)
        return ev

    def of(self, kind: str, source: str | None = None) -> list[Event]:
        """Events of one kind (optionally of one source)."""
        return [e for e in self.events if e.kind == kind and (source is None or e.source == source)]

    def switches(self, module: str | None = None) -> list[Event]:
        """Mode switches (optionally of one module), in time order."""
        return self.of(SWITCH, module)

    @property
    def violations(self) -> list[Event]:
        """Every entry into the outside of φ_safe (module or plant), in time order."""
        return self.of(VIOLATION)

    def mode_intervals(self, module: str) -> Iterator[tuple[int, int, str]]:
        """(start_ns, end_ns, mode) pieces of the run for one module (starting in its initial mode,
        SC unless the run said otherwise)."""
        t, mode = self.start_ns, self.initial_modes.get(module, "SC")
        for e in self.switches(module):
            if e.time_ns > t:
                yield t, e.time_ns, mode
            t, mode = max(t, e.time_ns), e.data["to"]
        if self.end_ns > t:
            yield t, self.end_ns, mode

    def withheld_since(self, module: str, since_ns: int) -> bool:
        """Whether `module`'s DM withheld a hand-back at or after `since_ns` (PhiSafer held but the AC
        had no valid proposal). From a take-over time, False means that SC episode is still "on
        the way" to φ_safer (P2b); a DM decision that withholds does not switch, so no withheld
        hand-back shares its instant with the take-over."""
        return self.last_withheld_ns.get(module, -1) >= since_ns

    def time_in_ac(self, module: str, until_ns: int | None = None) -> float:
        """Seconds module `module` spent with the AC in control (before `until_ns` if given)."""
        end = self.end_ns if until_ns is None else min(self.end_ns, until_ns)
        return (
            sum(min(b, end) - a for a, b, m in self.mode_intervals(module) if m == "AC" and a < end)
            / 1e9
        )

    def summary(self) -> dict:
        """Metrics: duration, per module (time in AC, its fraction, switches each way), counts.

        With a known horizon (`horizon_ns`), also the horizon, the overtime run past it, and per
        module the AC's time and fraction within the horizon (the mission's figures when the run
        went on past it only to finish an SC episode)."""
        dur = (self.end_ns - self.start_ns) / 1e9
        hor = None if self.horizon_ns is None else (self.horizon_ns - self.start_ns) / 1e9
        per = {}
        for m in self.modules:
            sw = self.switches(m)
            tac = self.time_in_ac(m)
            per[m] = {
                "time_in_ac_s": tac,
                "fraction_ac": tac / dur if dur > 0 else 0.0,
                "switches": len(sw),
                "to_ac": sum(e.data["to"] == "AC" for e in sw),
                "to_sc": sum(e.data["to"] == "SC" for e in sw),
            }
            if hor is not None:
                tac_h = self.time_in_ac(m, self.horizon_ns)
                per[m]["time_in_ac_horizon_s"] = tac_h
                per[m]["fraction_ac_horizon"] = tac_h / hor if hor > 0 else 0.0
        return {
            "duration_s": dur,
            "horizon_s": hor,
            "overtime_s": None if hor is None else max(0.0, dur - hor),
            "modules": per,
            "violations": len(self.of(VIOLATION)) if self.checked else None,
            "phi_safe_checked": list(self.checked),
            "phi_safe_unchecked": list(self.unchecked),
            "dropped_publishes": len(self.of(DROPPED_PUBLISH)),
            "refused_inputs": len(self.of(REFUSED_INPUT)),
            "deadline_misses": len(self.of(DEADLINE_MISS)),
            "contained_faults": len(self.of(CONTAINED_FAULT)),
            "sc_faults": len(self.of(SC_FAULT)),
            "ignored_publishes": dict(self.ignored_publishes),
            "withheld_handbacks": dict(self.withheld_handbacks),
        }

    def safety_line(self) -> str:
        """One line on φ_safe that never claims a check that did not run."""
        if not self.checked:
            who = ", ".join(self.unchecked) or "this run"
            return f"φ_safe not checked (no φ_safe given for {who})"
        n = len(self.of(VIOLATION))
        line = (
            f"{n} violation{'s' if n != 1 else ''} of φ_safe (checked: {', '.join(self.checked)})"
        )
        if self.unchecked:
            line += f"; not checked: {', '.join(self.unchecked)}"
        return line

    def to_rows(self) -> list[dict]:
        """The events as a plain table: one dict per event (time, kind, source, detail, state, data)."""
        return [e.to_dict() for e in self.events]

    def to_csv(self, path: str | Path) -> Path:
        """Write the event table as CSV; `state` and `data` columns hold JSON."""
        path = Path(path)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time", "time_ns", "kind", "source", "detail", "state", "data"])
            for r in self.to_rows():
                w.writerow(
                    [
                        repr(r["time"]),
                        r["time_ns"],
                        r["kind"],
                        r["source"],
                        r["detail"],
                        json.dumps(r["state"]),
                        json.dumps(r["data"]),
                    ]
                )
        return path

    def to_mcap(self, path: str | Path) -> Path:
        """Write this trace as MCAP (see `hjreach.rta.mcap_export.export_mcap`)."""
        from hjreach.rta.mcap_export import export_mcap

        return export_mcap(self, path)

    def format(self, kinds: tuple[str, ...] = (SWITCH,)) -> str:
        """Human-readable lines for the events of the given kinds."""
        lines = []
        for e in self.events:
            if e.kind in kinds:
                st = (
                    ""
                    if e.state is None
                    else " state=" + np.array2string(np.asarray(e.state), precision=4)
                )
                lines.append(f"t={e.time:9.4f}s {e.kind:<15} {e.source:<12} {e.detail}{st}")
        return "\n".join(lines)
