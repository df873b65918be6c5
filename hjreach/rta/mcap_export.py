"""Export a run trace to MCAP (opens in Foxglove): JSON messages with a JSON schema per channel.

Channels:
- `/rta/<kind>` for every event kind present (switch, dropped_publish, violation, ...): messages
  {time, kind, source, detail, state, data};
- `/rta/mode/<module>`: {mode, ac_in_control} at t = 0 and at every switch (plot it as a step);
- `/topics/<name>` for every recorded topic value: {value: [...]} (present when the executor ran with
  record_topics=True).

A metadata record "hjreach.run" holds the run's start, end and horizon (ns, as decimal strings; the
horizon is "" when unknown), the modules with their initial modes, and `Trace.summary()` as JSON, so
a reader can tell the mission's horizon from the overtime that finished an SC episode past it.

log_time and publish_time are the run's integer nanoseconds. `mcap` is imported here only, so the
runtime does not need it unless you export.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hjreach.rta.trace import Trace

EVENT_SCHEMA = {
    "type": "object",
    "title": "hjreach.rta.Event",
    "properties": {
        "time": {"type": "number", "description": "seconds"},
        "time_ns": {"type": "integer"},
        "kind": {"type": "string"},
        "source": {"type": "string"},
        "detail": {"type": "string"},
        "state": {"type": ["array", "null"], "items": {"type": ["number", "string"]}},
        "data": {"type": "object"},
    },
}
MODE_SCHEMA = {
    "type": "object",
    "title": "hjreach.rta.Mode",
    "properties": {
        "mode": {"type": "string", "enum": ["AC", "SC"]},
        "ac_in_control": {"type": "integer", "description": "1 when AC"},
    },
}
TOPIC_SCHEMA = {
    "type": "object",
    "title": "hjreach.rta.TopicValue",
    "properties": {"value": {"type": "array", "items": {"type": "number"}}},
}


def export_mcap(trace: Trace, path: str | Path) -> Path:
    """Write `trace` to `path` as MCAP; returns the path."""
    try:
        from mcap.writer import Writer
    except ImportError as exc:  # pragma: no cover - mcap is a declared dependency
        raise ImportError("MCAP export needs the 'mcap' package: pip install mcap") from exc
    path = Path(path)
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="hjreach")
        ids = {
            name: w.register_schema(
                name=s["title"], encoding="jsonschema", data=json.dumps(s).encode()
            )
            for name, s in (("event", EVENT_SCHEMA), ("mode", MODE_SCHEMA), ("topic", TOPIC_SCHEMA))
        }
        chans: dict[str, int] = {}

        def chan(topic: str, schema: str) -> int:
            if topic not in chans:
                chans[topic] = w.register_channel(
                    topic=topic, message_encoding="json", schema_id=ids[schema]
                )
            return chans[topic]

        w.add_metadata(
            "hjreach.run",
            {
                "start_ns": str(trace.start_ns),
                "end_ns": str(trace.end_ns),
                "horizon_ns": "" if trace.horizon_ns is None else str(trace.horizon_ns),
                "initial_modes": json.dumps(
                    {m: trace.initial_modes.get(m, "SC") for m in trace.modules}
                ),
                "summary": json.dumps(trace.summary()),
            },
        )
        msgs: list[tuple[int, int, bytes]] = []
        for m in trace.modules:
            mode = trace.initial_modes.get(m, "SC")
            msgs.append(
                (
                    trace.start_ns,
                    chan(f"/rta/mode/{m}", "mode"),
                    json.dumps({"mode": mode, "ac_in_control": int(mode == "AC")}).encode(),
                )
            )
        for e in trace.events:
            msgs.append(
                (e.time_ns, chan(f"/rta/{e.kind}", "event"), json.dumps(e.to_dict()).encode())
            )
            if e.kind == "switch":
                to = e.data["to"]
                msgs.append(
                    (
                        e.time_ns,
                        chan(f"/rta/mode/{e.source}", "mode"),
                        json.dumps({"mode": to, "ac_in_control": int(to == "AC")}).encode(),
                    )
                )
        for t_ns, name, value in trace.samples:
            msgs.append(
                (
                    t_ns,
                    chan(f"/topics/{name}", "topic"),
                    json.dumps({"value": [float(v) for v in value]}).encode(),
                )
            )
        msgs.sort(key=lambda r: r[0])  # stable: same-time messages keep their order
        for seq, (t_ns, cid, data) in enumerate(msgs):
            w.add_message(
                channel_id=cid, log_time=int(t_ns), data=data, publish_time=int(t_ns), sequence=seq
            )
        w.finish()
    return path
