"""An advanced controller in another process, over Zenoh, with output-enable kept in the RTA process.

On a robot the AC is often a separate program (an autopilot bridge, a learned-policy server). The
SOTER rule still has to hold: the untrusted AC never writes the actuator topic. Here it cannot:

* The **RTA process** (`ZenohRTA`) runs the decision module, the safe controller and the plant
  interface with the ordinary `Executor` in wall-clock mode. In place of the AC node it runs a
  proxy (`RemoteAC`) with the AC's declared name, period and topics. At each of the AC's calendar
  instants the proxy (1) puts the AC's input topics on ``{prefix}/{module}/inputs`` and (2) offers
  the latest *fresh* proposal received on ``{prefix}/{module}/proposal`` as the AC's outputs. The
  executor then applies exactly the in-process rules: the outputs are published only while
  OE[AC] holds, and only after the topic's `assumes` contract; an out-of-contract or NaN proposal
  is dropped ("dropped_publish"), traced as "contained_fault" and, if the AC was in control, hands
  control to the SC at once. The trace is the executor's `Trace`, so it reads, summarises and
  exports (CSV, MCAP) as an in-process run does.
* The **AC process** (`serve_ac`, or `ACLink` for custom loops) steps any `node` on its own clock
  on the inputs it last heard and publishes what it returns as proposals.

A silent or late AC counts as unsafe. A proposal is *fresh* while it is at most
``period(AC) + tolerance`` old (age measured on the RTA process's monotonic clock at receipt, so no
clock is shared between processes). The first AC instant without a fresh proposal raises
`ACSilentError` inside the proxy: a "contained_fault", and a switch to SC ("ac_fault") if the AC was
in control. So the SC takes over at most ``2·period(AC) + tolerance`` after the AC's last proposal
arrived (plus the RTA process's own scheduling lateness; `ZenohRTA.takeover_bound`). The DM's
hand-back predicate is gated: SC -> AC only while the AC's latest proposal is fresh, decodable and
admitted by the contracts, so control is not handed to a dead or misbehaving AC. A proposal that
is not a decodable proposal message (garbage bytes, wrong schema) raises `ProposalError` in the
proxy once per message received: traced as "contained_fault" whether or not the AC is in control.
A bad message (undecodable or outside the contracts) is not hidden by a good one that arrives
before the AC's next instant: the first bad message since the last instant is the one offered then,
so a misbehaving AC is contained even when it follows each bad proposal quickly with a good one.

Safety never rests on the AC's liveness: the DM runs in the RTA process every Δ whatever the AC
does, and a held stale command is one of the commands its Reach(s, *, 2Δ) ranged over. Detecting
silence gives progress (the SC brakes instead of the plant coasting on the AC's last command) and
keeps a dead AC from being handed control.

Wire format (UTF-8 JSON; NaN/Infinity as Python's json writes them)::

    {"format": "hjreach.proposal/1", "seq": 17, "outputs": {"Accel": [0.5]}}   # AC -> RTA
    {"format": "hjreach.inputs/1", "seq": 3, "topics": {"State": [0.1, 0.0]}}   # RTA -> AC

`zenoh` (PyPI `eclipse-zenoh`) is imported only when a session opens. Tests and examples keep to
127.0.0.1 with multicast scouting off (`ZenohLink.loopback`).

Command line (the AC side for any node)::

    python -m hjreach.rta.transport.zenoh serve my_pkg.controllers:eager --module cart \\
        --connect tcp/127.0.0.1:7447 [--prefix hjreach/rta] [--until 30]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import re
import runpy
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Self, TextIO

import numpy as np

from hjreach.errors import ConfigError, HjreachError
from hjreach.rta.executor import Executor
from hjreach.rta.module import RTAModule
from hjreach.rta.node import Node
from hjreach.rta.plant import ContinuousPlant
from hjreach.rta.system import RTASystem
from hjreach.rta.topics import Topic
from hjreach.rta.trace import Trace

PROPOSAL_FORMAT = "hjreach.proposal/1"
INPUTS_FORMAT = "hjreach.inputs/1"
DEFAULT_PREFIX = "hjreach/rta"
_CHUNK = re.compile(r"[^/*$?#\s]+")


class TransportError(HjreachError):
    """The transport could not do its job (no session, no AC heard before the run could start)."""


class ACSilentError(HjreachError):
    """Raised inside the AC proxy: no fresh proposal within period + tolerance (contained by the
    executor as an AC fault)."""


class ProposalError(HjreachError):
    """Raised inside the AC proxy: a received message is not a proposal (contained as an AC fault)."""


def _zenoh() -> Any:
    try:
        import zenoh
    except ImportError as exc:  # the optional extra is missing: say which package provides it
        raise TransportError(
            "hjreach.rta.transport.zenoh needs the Zenoh Python bindings: "
            "pip install 'eclipse-zenoh>=1.0' (extra 'transport')"
        ) from exc
    return zenoh


def _check_key(key: str, what: str) -> str:
    chunks = key.split("/")
    if not key or not all(_CHUNK.fullmatch(c) for c in chunks):
        raise ConfigError(
            what,
            f"{key!r} is not a concrete Zenoh key: use '/'-separated non-empty "
            "parts without '*', '$', '?', '#' or spaces",
        )
    return key


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on `host` that was free a moment ago (bind to port 0 and read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


# ----------------------------------------------------------------------------------- link config
@dataclass(frozen=True)
class ZenohLink:
    """How a process joins the Zenoh network, and the key prefix of its topics.

    Attributes:
        listen: endpoints this process listens on (e.g. "tcp/127.0.0.1:7447").
        connect: endpoints this process connects to.
        prefix: key prefix; keys are f"{prefix}/{module}/proposal" and f"{prefix}/{module}/inputs".
        mode: Zenoh session mode, "peer" or "client".
        multicast_scouting: off by default (tests and examples stay on loopback), so give
            `listen` or `connect`.
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    prefix: str = DEFAULT_PREFIX
    mode: str = "peer"
    multicast_scouting: bool = False

    def __post_init__(self) -> None:
        for what in ("listen", "connect"):
            eps = getattr(self, what)
            eps = (eps,) if isinstance(eps, str) else tuple(eps)
            for ep in eps:
                if not isinstance(ep, str) or "/" not in ep or ep.startswith("/"):
                    raise ConfigError(
                        f"ZenohLink.{what}",
                        f"endpoint {ep!r} is not of the form "
                        "'proto/address', e.g. 'tcp/127.0.0.1:7447'",
                    )
            object.__setattr__(self, what, eps)
        if self.mode not in ("peer", "client"):
            raise ConfigError("ZenohLink.mode", f"must be 'peer' or 'client', got {self.mode!r}")
        if not self.listen and not self.connect and not self.multicast_scouting:
            raise ConfigError(
                "ZenohLink",
                "give listen= or connect= endpoints: with multicast "
                "scouting off the processes cannot find each other",
            )
        _check_key(self.prefix, "ZenohLink.prefix")

    @classmethod
    def loopback(
        cls, port: int, *, listen: bool = False, prefix: str = DEFAULT_PREFIX
    ) -> ZenohLink:
        """Peer on tcp/127.0.0.1:`port`, multicast scouting off: the RTA process listens
        (`listen=True`), the AC process connects."""
        if not isinstance(port, int) or not 0 < port < 65536:
            raise ConfigError(
                "ZenohLink.loopback.port", f"must be a TCP port 1..65535, got {port!r}"
            )
        ep = (f"tcp/127.0.0.1:{port}",)
        return cls(listen=ep, prefix=prefix) if listen else cls(connect=ep, prefix=prefix)

    def key(self, module: str, what: str) -> str:
        """The key of one module's channel: what = "proposal" (AC -> RTA) or "inputs" (RTA -> AC)."""
        return _check_key(f"{self.prefix}/{module}/{what}", f"key for module '{module}'")

    def zenoh_config(self) -> Any:
        """A `zenoh.Config` for this link."""
        z = _zenoh()
        conf = z.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.listen:
            conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        return conf

    def open(self) -> Any:
        """Open a Zenoh session (close it, or use it as a context manager)."""
        z = _zenoh()
        try:
            return z.open(self.zenoh_config())
        except Exception as exc:  # zenoh raises its own ZError: name the endpoints
            raise TransportError(
                f"could not open a Zenoh session (listen {list(self.listen)}, "
                f"connect {list(self.connect)}): {exc}"
            ) from exc


# ----------------------------------------------------------------------------------- wire format
def _jsonable(value: Any) -> Any:
    return np.asarray(value).tolist()


def encode_proposal(seq: int, outputs: Mapping[str, Any]) -> bytes:
    """A proposal message: the outputs an AC step returned, numbered by `seq`."""
    return json.dumps(
        {
            "format": PROPOSAL_FORMAT,
            "seq": int(seq),
            "outputs": {str(k): _jsonable(v) for k, v in outputs.items()},
        }
    ).encode()


def decode_proposal(raw: bytes) -> tuple[int, dict[str, Any]]:
    """(seq, outputs) of a proposal message; `ProposalError` saying why when it is not one.

    Only the envelope is checked here; the values are judged by the topics' contracts."""
    try:
        msg = json.loads(bytes(raw).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ProposalError(
            f"not a JSON proposal ({len(raw)} bytes: {bytes(raw[:32])!r}): {exc}"
        ) from None
    if not isinstance(msg, dict) or msg.get("format") != PROPOSAL_FORMAT:
        raise ProposalError(f"not a '{PROPOSAL_FORMAT}' message: {str(msg)[:80]}")
    seq, outputs = msg.get("seq"), msg.get("outputs")
    if not isinstance(seq, int) or isinstance(seq, bool):
        raise ProposalError(f"proposal 'seq' must be an integer, got {seq!r}")
    if not isinstance(outputs, dict):
        raise ProposalError(
            f"proposal 'outputs' must be an object {{topic: value}}, got {outputs!r}"
        )
    return seq, outputs


def encode_inputs(seq: int, topics: Mapping[str, Any]) -> bytes:
    """An inputs message: the AC's input topic values at one of its instants."""
    return json.dumps(
        {
            "format": INPUTS_FORMAT,
            "seq": int(seq),
            "topics": {str(k): _jsonable(v) for k, v in topics.items()},
        }
    ).encode()


def decode_inputs(raw: bytes) -> dict[str, Any]:
    """{topic: value} of an inputs message (TransportError when it is not one)."""
    try:
        msg = json.loads(bytes(raw).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise TransportError(f"not a JSON inputs message: {exc}") from None
    if (
        not isinstance(msg, dict)
        or msg.get("format") != INPUTS_FORMAT
        or not isinstance(msg.get("topics"), dict)
    ):
        raise TransportError(f"not a '{INPUTS_FORMAT}' message: {str(msg)[:80]}")
    return msg["topics"]


# ------------------------------------------------------------------------------- RTA-process side
@dataclass(frozen=True)
class Proposal:
    """One received proposal: receipt number and time (monotonic s), and either its outputs or why
    it is not a proposal; `usable` = decodable, only declared topics, every value admitted."""

    number: int
    received: float
    seq: int | None
    outputs: dict[str, Any] | None
    error: str | None
    usable: bool


@dataclass
class TransportStats:
    """Counters of one remote AC over a run (what the trace does not already hold)."""

    received: int = 0
    undecodable: int = 0
    inadmissible: int = 0
    silent_episodes: int = 0
    max_gap_s: float = 0.0


class RemoteAC:
    """The AC proxy in the RTA process: the AC's declared node, fed by proposals from elsewhere.

    Args:
        module: the RTA module whose AC runs remotely (its `ac` gives name, period and topics).
        topics: the system's topic declarations (contracts of the AC's outputs).
        tolerance: seconds a proposal may be late beyond the AC's period before the AC counts as
            silent (default: one AC period).
        key: where proposals arrive (for messages only).
        send: callable(bytes) that puts an inputs message; None sends nothing.
        clock: monotonic clock in seconds (replaceable in tests).
    """

    def __init__(
        self,
        module: RTAModule,
        topics: Mapping[str, Topic],
        *,
        tolerance: float | None = None,
        key: str = "?",
        send: Callable[[bytes], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        ac = module.ac
        tol = ac.period if tolerance is None else tolerance
        if not (isinstance(tol, (int, float)) and np.isfinite(tol) and tol >= 0):
            raise ConfigError(
                f"remote AC '{ac.name}'.tolerance", f"must be seconds >= 0, got {tol!r}"
            )
        self.module, self.ac, self.key, self.send, self.clock = module, ac, key, send, clock
        self.tolerance = float(tol)
        self.limit_s = ac.period + self.tolerance
        self._topics = {t: topics[t] for t in ac.publishes}
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        """Forget every proposal (a new run starts with the AC unheard)."""
        with self._lock:
            self.latest: Proposal | None = None
            self.stats = TransportStats()
            self._inputs_seq = 0
            self._raised_for = -1  # receipt number of the last undecodable message raised
            self._bad: Proposal | None = None  # first unusable message since the last AC instant
            self._silent = False  # inside a silent episode already reported

    def reset_stats(self) -> None:
        """Zero the counters, keeping the latest proposal."""
        with self._lock:
            self.stats = TransportStats()

    # -- receiving (Zenoh's callback thread)
    def on_bytes(self, raw: bytes, now: float | None = None) -> Proposal:
        """Record one received message as the latest proposal (called per Zenoh sample)."""
        now = self.clock() if now is None else now
        seq, outputs, error = None, None, None
        try:
            seq, outputs = decode_proposal(raw)
        except ProposalError as exc:
            error = str(exc)
        usable = (
            error is None
            and set(outputs) <= set(self._topics)
            and all(self._topics[t].admit(v)[0] is not None for t, v in outputs.items())
        )
        with self._lock:
            st = self.stats
            if self.latest is not None:
                st.max_gap_s = max(st.max_gap_s, now - self.latest.received)
            st.received += 1
            st.undecodable += error is not None
            st.inadmissible += error is None and not usable
            self.latest = Proposal(st.received, now, seq, outputs, error, usable)
            if not usable and self._bad is None:
                self._bad = self.latest
            return self.latest

    def fresh(self, now: float | None = None) -> bool:
        """A proposal arrived within period + tolerance."""
        p, now = self.latest, self.clock() if now is None else now
        return p is not None and now - p.received <= self.limit_s

    def usable(self, now: float | None = None) -> bool:
        """Fresh, decodable and admitted by the contracts: the AC may be handed control."""
        p = self.latest
        return p is not None and p.usable and self.fresh(now)

    def gate(self, phi_safer: Callable[[np.ndarray], Any]) -> Callable[[np.ndarray], Any]:
        """The DM's hand-back predicate, refusing while the AC is silent, late or misbehaving."""

        def gated(s: np.ndarray) -> Any:
            return phi_safer(s) if self.usable() else False

        return gated

    # -- the proxy's transition (the executor's thread)
    def step(self, state: Any, inputs: Mapping[str, np.ndarray]) -> tuple[Any, dict]:
        """Send the AC's inputs; offer the latest fresh proposal as the AC's outputs (see module)."""
        if self.send is not None:
            self._inputs_seq += 1
            self.send(encode_inputs(self._inputs_seq, inputs))
        with self._lock:
            now, p, bad, self._bad = self.clock(), self.latest, self._bad, None
        if p is None or now - p.received > self.limit_s:
            if self._silent:
                return state, {}
            self._silent = True
            self.stats.silent_episodes += 1
            heard = (
                "no proposal yet" if p is None else f"last proposal {now - p.received:.3f} s ago"
            )
            raise ACSilentError(
                f"AC '{self.ac.name}' is silent on '{self.key}': {heard} (limit "
                f"{self.limit_s:.3f} s = period {self.ac.period} s + tolerance "
                f"{self.tolerance} s)"
            )
        self._silent = False
        if bad is not None:
            p = bad  # a bad message since the last instant is this instant's proposal
        if p.error is not None:
            if p.number == self._raised_for:
                return state, {}
            self._raised_for = p.number
            raise ProposalError(f"message #{p.number} on '{self.key}' dropped: {p.error}")
        return state, dict(p.outputs)

    def node(self) -> Node:
        """The proxy as a node with the AC's name, period, role and topic declarations."""
        ac = self.ac
        return Node(
            ac.name,
            ac.period,
            ac.subscribes,
            ac.publishes,
            self.step,
            None,
            ac.role,
            dict(ac.topics),
        )


class ZenohRTA:
    """The RTA process of a system whose listed modules have their AC in another process.

    Args:
        system: the system as declared in-process (the AC nodes give names, periods, topics).
        remote: names of the modules whose AC is remote.
        link: this process's `ZenohLink` (typically listening; `ZenohLink.loopback(port, listen=True)`).
        plant: the continuous plant simulated in this process (trusted), or None.
        tolerance: lateness allowed beyond each remote AC's period (default: one AC period).
        record_topics: keep topic samples in the trace (MCAP export, plots).

    After `run`, `stats` holds each remote AC's `TransportStats` and `t0` the monotonic time the
    run started at (trace times are seconds after it).
    """

    def __init__(
        self,
        system: RTASystem,
        *,
        remote: Iterable[str],
        link: ZenohLink,
        plant: ContinuousPlant | None = None,
        tolerance: float | None = None,
        record_topics: bool = True,
    ):
        if not isinstance(system, RTASystem):
            raise ConfigError("ZenohRTA.system", "expected an RTASystem")
        if not isinstance(link, ZenohLink):
            raise ConfigError("ZenohRTA.link", f"expected a ZenohLink, got {type(link).__name__}")
        names = [remote] if isinstance(remote, str) else list(remote)
        known = [m.name for m in system.modules]
        for n in names:
            if n not in known:
                raise ConfigError("ZenohRTA.remote", f"no module named '{n}' (modules: {known})")
        if not names:
            raise ConfigError("ZenohRTA.remote", "name at least one module whose AC is remote")
        self.link = link
        self.proxies: dict[str, RemoteAC] = {}
        mods = []
        for m in system.modules:
            if m.name in names:
                px = RemoteAC(
                    m, system.topics, tolerance=tolerance, key=link.key(m.name, "proposal")
                )
                self.proxies[m.name] = px
                m = dataclasses.replace(m, ac=px.node(), phi_safer=px.gate(m.phi_safer))
            mods.append(m)
        self.system = RTASystem(mods, nodes=system.nodes, topics=system.topics.values())
        self.plant = plant
        self.executor = Executor(self.system, plant=plant, record_topics=record_topics)
        self.t0: float | None = None

    @property
    def stats(self) -> dict[str, TransportStats]:
        """Per remote module: messages received, undecodable, inadmissible, silences, largest gap."""
        return {name: px.stats for name, px in self.proxies.items()}

    def takeover_bound(self, module: str) -> float:
        """Seconds from a remote AC's last received proposal to the SC's takeover, at most
        (2·period + tolerance), not counting this process's own scheduling lateness."""
        px = self.proxies[module]
        return px.ac.period + px.limit_s

    def _initial_inputs(self, px: RemoteAC, initial: Mapping[str, Any]) -> dict[str, Any]:
        topics = {n: t.default for n, t in self.system.topics.items()}
        topics.update(initial)
        if self.plant is not None:
            topics.update(self.plant.observation(self.plant.initial_state()))
        return {t: topics[t] for t in px.ac.subscribes}

    def run(self, until: float, *, wait_for_ac: float = 10.0, **run_kwargs: Any) -> Trace:
        """Open the session, wait until every remote AC has sent a usable proposal (at most
        `wait_for_ac` seconds, sending it the initial inputs meanwhile), then run the executor in
        wall-clock mode for `until` seconds. Other keyword arguments go to `Executor.run`."""
        if "wall_clock" in run_kwargs:
            raise ConfigError("ZenohRTA.run", "wall_clock is always on (the AC lives in real time)")
        session = self.link.open()
        handles: list[Any] = []
        try:
            for name, px in self.proxies.items():
                px.reset()
                handles.append(
                    session.declare_subscriber(
                        self.link.key(name, "proposal"),
                        lambda sample, _px=px: _px.on_bytes(sample.payload.to_bytes()),
                    )
                )
                pub = session.declare_publisher(self.link.key(name, "inputs"))
                handles.append(pub)
                px.send = pub.put
            self._wait(wait_for_ac, run_kwargs.get("initial_topics") or {})
            for px in self.proxies.values():
                px.reset_stats()  # the run's statistics start with the run
            self.t0 = time.monotonic()
            return self.executor.run(until, wall_clock=True, **run_kwargs)
        finally:
            for px in self.proxies.values():
                px.send = None
            session.close()  # undeclares its subscribers and publishers

    def _wait(self, timeout: float, initial: Mapping[str, Any]) -> None:
        deadline = time.monotonic() + timeout
        pending = dict(self.proxies)
        msgs = {n: encode_inputs(0, self._initial_inputs(px, initial)) for n, px in pending.items()}
        while pending:
            for n in [n for n, px in pending.items() if px.usable()]:
                del pending[n]
            if not pending:
                return
            if time.monotonic() > deadline:
                detail = {
                    n: (
                        "nothing heard"
                        if px.latest is None
                        else px.latest.error or "proposal not admitted by the contracts"
                    )
                    for n, px in pending.items()
                }
                raise TransportError(
                    f"no usable proposal within {timeout} s from the remote AC of "
                    f"{sorted(pending)} on {[self.link.key(n, 'proposal') for n in pending]} "
                    f"(listening on {list(self.link.listen)}, connecting to "
                    f"{list(self.link.connect)}): {detail}"
                )
            for n, px in pending.items():
                px.send(msgs[n])
            time.sleep(min(px.ac.period for px in pending.values()))


# -------------------------------------------------------------------------------- AC-process side
class ACLink:
    """The AC process's end of one module's channel (a context manager).

    `inputs()` gives the latest input topic values heard from the RTA process; `propose(outputs)`
    publishes a proposal; `put_raw(bytes)` publishes anything at all (for fault-injection tests).

    Args:
        link: this process's `ZenohLink` (typically connecting to the RTA process).
        module: the RTA module's name (selects the keys).
        topics: optional declarations to coerce inputs with (name -> Topic).
    """

    def __init__(self, link: ZenohLink, module: str, *, topics: Mapping[str, Topic] | None = None):
        if not isinstance(link, ZenohLink):
            raise ConfigError("ACLink.link", f"expected a ZenohLink, got {type(link).__name__}")
        self.link, self.module, self.topics = link, module, dict(topics or {})
        self.inputs_key, self.proposal_key = (
            link.key(module, "inputs"),
            link.key(module, "proposal"),
        )
        self._latest: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._seq = 0
        self.bad_inputs = 0
        self._session: Any = None
        self._pub: Any = None
        self._sub: Any = None

    def __enter__(self) -> Self:
        self._session = self.link.open()
        self._sub = self._session.declare_subscriber(self.inputs_key, self._on_sample)
        self._pub = self._session.declare_publisher(self.proposal_key)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Undeclare and close the session (idempotent)."""
        if self._session is not None:
            self._session.close()  # undeclares the subscriber and publisher
            self._session = self._pub = self._sub = None

    def _on_sample(self, sample: Any) -> None:
        try:
            topics = decode_inputs(sample.payload.to_bytes())
        except TransportError:
            self.bad_inputs += 1
            return
        with self._lock:
            self._latest = topics

    def inputs(self, names: Iterable[str]) -> dict[str, np.ndarray] | None:
        """The latest values of `names` as read-only arrays; None until all of them were heard."""
        with self._lock:
            latest = self._latest
        if latest is None:
            return None
        out = {}
        for n in names:
            if n not in latest:
                return None
            t = self.topics.get(n)
            arr = t.coerce(latest[n])[0] if t is not None else np.asarray(latest[n], dtype=float)
            if arr is None:
                return None
            arr.setflags(write=False)
            out[n] = arr
        return out

    def propose(self, outputs: Mapping[str, Any]) -> int:
        """Publish one proposal; returns its sequence number."""
        self._seq += 1
        self.put_raw(encode_proposal(self._seq, outputs))
        return self._seq

    def put_raw(self, payload: bytes) -> None:
        """Publish arbitrary bytes on the proposal key."""
        if self._pub is None:
            raise TransportError(
                f"ACLink for module '{self.module}' is not open (use it in a with)"
            )
        self._pub.put(payload)


def serve_ac(
    node: Node,
    *,
    module: str,
    link: ZenohLink,
    until: float | None = None,
    stop: threading.Event | None = None,
    log: TextIO | None = None,
) -> int:
    """Run `node` as the remote AC of `module`: every `node.period` seconds (wall clock) step it on
    the inputs last heard from the RTA process and publish its outputs as a proposal.

    Nothing is proposed until every input topic has been heard once. A step that raises, or
    returns something that cannot be encoded, proposes nothing (the RTA process sees silence).
    Periods missed by a slow step are skipped, not caught up. Runs until `until` seconds have
    passed, `stop` is set, or the process is killed; returns the number of proposals sent."""
    if not isinstance(node, Node):
        raise ConfigError(
            "serve_ac.node", f"expected a Node (use @node), got {type(node).__name__}"
        )
    log = sys.stderr if log is None else log
    sent = 0
    with ACLink(link, module, topics=node.topics) as ac:
        state = node.initial_state()
        period = node.period
        t0 = time.monotonic()
        k = 0
        while stop is None or not stop.is_set():
            due = t0 + k * period
            if until is not None and due - t0 >= until:
                break
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            k = max(k + 1, int((time.monotonic() - t0) / period) + 1)
            inputs = ac.inputs(node.subscribes)
            if inputs is None:
                continue
            try:
                state, outputs = node.step(state, inputs)
                ac.propose(dict(outputs or {}))
                sent += 1
            except Exception as exc:  # noqa: BLE001 (the AC is untrusted: report, propose nothing)
                print(
                    f"serve_ac '{node.name}': step {k} proposes nothing: "
                    f"{type(exc).__name__}: {exc}",
                    file=log,
                    flush=True,
                )
    return sent


def _load_node(target: str) -> Node:
    """'pkg.mod:attr' or 'path/to/file.py:attr' -> the Node object it names."""
    where, sep, attr = target.rpartition(":")
    if not sep or not where or not attr:
        raise ConfigError(
            "serve TARGET", f"expected 'package.module:node' or 'file.py:node', got {target!r}"
        )
    ns = runpy.run_path(where) if where.endswith(".py") else vars(importlib.import_module(where))
    obj = ns.get(attr)
    if not isinstance(obj, Node):
        raise ConfigError(
            "serve TARGET", f"'{attr}' in {where} is {type(obj).__name__}, not a Node"
        )
    return obj


def main(argv: list[str] | None = None) -> int:
    """`python -m hjreach.rta.transport.zenoh serve TARGET --module M --connect EP`."""
    ap = argparse.ArgumentParser(
        prog="python -m hjreach.rta.transport.zenoh",
        description="Run a node as the remote AC of an RTA module.",
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("serve", help="step a node and publish its outputs as proposals")
    sp.add_argument("target", help="package.module:node or path/file.py:node")
    sp.add_argument("--module", required=True, help="the RTA module's name (selects the keys)")
    sp.add_argument(
        "--connect", action="append", default=[], help="endpoint, e.g. tcp/127.0.0.1:7447"
    )
    sp.add_argument("--listen", action="append", default=[], help="endpoint to listen on")
    sp.add_argument("--prefix", default=DEFAULT_PREFIX)
    sp.add_argument("--until", type=float, default=None, help="stop after this many seconds")
    args = ap.parse_args(argv)
    link = ZenohLink(listen=tuple(args.listen), connect=tuple(args.connect), prefix=args.prefix)
    n = serve_ac(_load_node(args.target), module=args.module, link=link, until=args.until)
    print(f"sent {n} proposals", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
