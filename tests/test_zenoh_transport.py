"""The AC in another process over Zenoh, output-enable enforced in the RTA process.

Plant: a cart (double integrator, |a| <= A) in front of a wall at P, simulated in the RTA process
with its closed-form flow. phi_safe = {braking point p + v|v|/2A <= P}; the worst case under any
admissible command is a = +A, so the time to leave phi_safe has a closed form T(s) and the DM's
TTF2D = {T <= 2Δ}, PhiSafer = {T > 3Δ} are exact (checked against rollouts below), which makes
"no violation" a real check: both ACs used here leave phi_safe when left alone.

Two-process runs on 127.0.0.1, multicast scouting off, a free port chosen at run time:
(a) the AC process is killed (SIGKILL) mid-run while in control: the SC takes over within
    2·δ(AC) + tolerance (<= Δ) plus LOAD_SLACK of scheduling lateness, the DM never hands back to
    the dead AC, phi_safe holds throughout;
(b) an AC process interleaves good proposals with NaN, out-of-contract, wrong-shape, undeclared-topic,
    malformed and garbage messages: each is dropped and recorded, none reaches the actuator, safe.

Wall-clock periods: AC 25 ms, SC 50 ms, DM Δ = 100 ms; tolerance 25 ms.
Run as a script, this file is the AC process: `python tests/test_zenoh_transport.py reckless PORT`.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hjreach.errors import ConfigError
from hjreach.rta import ContinuousPlant, RTASystem, Topic, Trace, node, rta
from hjreach.rta.transport.zenoh import (
    ACLink,
    ACSilentError,
    ProposalError,
    RemoteAC,
    TransportError,
    ZenohLink,
    ZenohRTA,
    decode_proposal,
    encode_proposal,
    free_port,
    serve_ac,
)
from hjreach.rta.transport.zenoh import _load_node as load_node
from hjreach.sets import Box

A, P, DELTA = 1.0, 10.0, 0.1  # m/s^2, m, s
AC_PERIOD, SC_PERIOD, TOL = 0.025, 0.05, 0.025
LOAD_SLACK = 0.15  # s: stated allowance for the RTA process's own lateness on a loaded machine
X0 = (3.0, 0.0)
REPO = Path(__file__).resolve().parents[1]
needs_zenoh = pytest.mark.skipif(
    importlib.util.find_spec("zenoh") is None,
    reason="eclipse-zenoh is not installed (extra 'transport')",
)

State = Topic("State", default=[0.0, 0.0])
Accel = Topic("Accel", default=[0.0], assumes=Box([-A], [A]))


def braking_point(s) -> float:
    return s[0] + s[1] * abs(s[1]) / (2 * A)


def time_to_failure(s) -> float:
    """Worst case (a = +A) time until the braking point passes P; exact (see test below)."""
    g = P - braking_point(s)
    return 0.0 if g <= 0 else (np.sqrt(max(s[1], 0.0) ** 2 + A * g) - s[1]) / A


def chase(p: float, v: float) -> float:
    """PD towards a goal 2 m behind the wall, clipped to the actuator box."""
    return float(np.clip(2.0 * (12.0 - p) - 1.5 * v, -A, A))


@node(period=AC_PERIOD, subscribes=[State], publishes=[Accel])
def reckless(state, inputs):  # AC: full throttle at the wall
    return state, {"Accel": [A]}


@node(period=AC_PERIOD, subscribes=[State], publishes=[Accel])
def chaser(state, inputs):  # AC: chase the goal behind the wall
    p, v = inputs["State"]
    return state, {"Accel": [chase(p, v)]}


@node(period=SC_PERIOD, subscribes=[State], publishes=[Accel])
def brake(state, inputs):  # SC: brake, then back off slowly
    return state, {"Accel": [-A if inputs["State"][1] > -0.5 else 0.0]}


def cart_system(ac) -> RTASystem:
    return RTASystem(
        [
            rta(
                "cart",
                ac,
                brake,
                DELTA,
                phi_safer=lambda s: time_to_failure(s) > 3 * DELTA,
                ttf2d=lambda s: time_to_failure(s) <= 2 * DELTA,
                phi_safe=lambda s: braking_point(s) <= P + 1e-9,
            )
        ]
    )


def flow(x, u, h):
    a = float(u["Accel"][0])
    return [x[0] + x[1] * h + 0.5 * a * h * h, x[1] + a * h]


def cart_plant() -> ContinuousPlant:
    return ContinuousPlant(X0, ["Accel"], ["State"], advance=flow, substep=0.005)


# ------------------------------------------------------------------ the AC processes (script mode)
BAD = {  # kind -> payload builder (seq -> bytes)
    "nan": lambda k: encode_proposal(k, {"Accel": [float("nan")]}),
    "out_of_contract": lambda k: encode_proposal(k, {"Accel": [50.0]}),
    "wrong_shape": lambda k: encode_proposal(k, {"Accel": [1.0, 1.0]}),
    "undeclared_topic": lambda k: encode_proposal(k, {"Brakes": [1.0]}),
    "bad_schema": lambda k: json.dumps({"format": "hjreach.proposal/1", "seq": "x"}).encode(),
    "garbage": lambda k: b"\xff\x00garbage",
}
BAD_EVERY = 8  # every 8th proposal is a bad one, kinds in turn


def faulty_ac(port: int, until: float = 60.0) -> None:
    """Good `chaser` proposals, with one bad message (kinds of BAD in turn) every BAD_EVERY steps."""
    kinds = list(BAD)
    with ACLink(ZenohLink.loopback(port), "cart", topics={"State": State}) as ac:
        t0, k, nbad = time.monotonic(), 0, 0
        while time.monotonic() - t0 < until:
            time.sleep(max(0.0, t0 + k * AC_PERIOD - time.monotonic()))
            k += 1
            inputs = ac.inputs(["State"])
            if inputs is None:
                continue
            if k % BAD_EVERY == 0:
                ac.put_raw(BAD[kinds[nbad % len(kinds)]](k))
                nbad += 1
            else:
                p, v = inputs["State"]
                ac.propose({"Accel": [chase(p, v)]})


def spawn_ac(kind: str, port: int, log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen(
        [sys.executable, __file__, kind, str(port)],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=log.open("w"),
    )


def mode_at(trace: Trace, module: str, t: float) -> str:
    t_ns = round(t * 1e9)
    for a, b, m in trace.mode_intervals(module):
        if a <= t_ns < b:
            return m
    raise AssertionError(f"t = {t} s is outside the run")


# --------------------------------------------------------------------------- the closed form
def test_time_to_failure_is_exact_and_plus_a_is_the_worst_case():
    """T(s) equals the first exit time under a = +A, and no other bang-bang signal exits sooner."""
    rng = np.random.default_rng(0)
    h = 1e-3
    for _ in range(40):
        s0 = np.array([rng.uniform(0.0, 9.5), rng.uniform(-3.0, 3.0)])
        if braking_point(s0) > P:
            continue
        T = time_to_failure(s0)
        x, t = s0.copy(), 0.0
        while braking_point(x) <= P:
            x, t = np.array(flow(x, {"Accel": [A]}, h)), t + h
        assert abs(t - T) <= 2 * h
        for _ in range(5):  # random switching signals never leave phi_safe before T
            x, t = s0.copy(), 0.0
            while t < T - 2 * h:
                u = A if rng.random() < 0.5 else -A
                for _ in range(20):
                    x, t = np.array(flow(x, {"Accel": [u]}, h)), t + h
                    if t >= T - 2 * h:
                        break
                    assert braking_point(x) <= P + 1e-9


@pytest.mark.parametrize("policy", [lambda p, v: A, chase])
def test_each_ac_alone_leaves_phi_safe(policy):
    """Without the RTA both ACs cross the braking-point limit within the runs' length."""
    x = np.array(X0)
    for k in range(int(3.0 / AC_PERIOD)):
        x = np.array(flow(x, {"Accel": [policy(*x)]}, AC_PERIOD))
        if braking_point(x) > P:
            return
    pytest.fail("the AC alone stayed safe: the runs below would not test anything")


# ------------------------------------------------------------------- in-process unit checks
def test_importing_the_runtime_or_the_transport_does_not_import_zenoh():
    code = (
        "import sys, hjreach.rta, hjreach.rta.transport, hjreach.rta.transport.zenoh; "
        "assert 'zenoh' not in sys.modules, 'zenoh imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_link_configuration_is_checked():
    with pytest.raises(ConfigError, match="cannot find each other"):
        ZenohLink()
    with pytest.raises(ConfigError, match="proto/address"):
        ZenohLink(listen=("127.0.0.1:7447",))
    with pytest.raises(ConfigError, match="concrete Zenoh key"):
        ZenohLink(connect=("tcp/127.0.0.1:7447",), prefix="rta/*")
    with pytest.raises(ConfigError, match="TCP port"):
        ZenohLink.loopback(0)
    link = ZenohLink.loopback(7447, listen=True, prefix="lab/bench")
    assert link.listen == ("tcp/127.0.0.1:7447",) and not link.multicast_scouting
    assert link.key("cart", "proposal") == "lab/bench/cart/proposal"
    with pytest.raises(ConfigError, match="no module named 'kart'"):
        ZenohRTA(cart_system(reckless), remote=["kart"], link=link)


def test_proposal_envelope_round_trip_and_refusals():
    seq, out = decode_proposal(encode_proposal(4, {"Accel": np.array([float("nan")])}))
    assert seq == 4 and np.isnan(out["Accel"][0])  # NaN travels; the contract judges it
    for raw, why in [
        (b"\xff\x00", "not a JSON"),
        (b"[1, 2]", "not a 'hjreach.proposal/1'"),
        (
            json.dumps({"format": "hjreach.proposal/1", "seq": 1, "outputs": [1]}).encode(),
            "'outputs' must be",
        ),
        (
            json.dumps({"format": "hjreach.proposal/1", "seq": True, "outputs": {}}).encode(),
            "'seq' must be an integer",
        ),
    ]:
        with pytest.raises(ProposalError, match=why):
            decode_proposal(raw)


def test_proxy_freshness_gate_and_fault_reporting_with_a_fake_clock():
    now = [100.0]
    m = cart_system(reckless).module("cart")
    px = RemoteAC(m, {"Accel": Accel, "State": State}, tolerance=TOL, key="k", clock=lambda: now[0])
    gated = px.gate(lambda s: True)
    assert px.limit_s == pytest.approx(AC_PERIOD + TOL)
    with pytest.raises(ACSilentError, match="no proposal yet"):
        px.step(None, {"State": State.default})
    assert px.step(None, {}) == (None, {}) and not gated(np.zeros(2))  # reported once per silence
    px.on_bytes(encode_proposal(1, {"Accel": [0.5]}))
    assert px.usable() and gated(np.zeros(2)) is True
    assert px.step(None, {})[1] == {"Accel": [0.5]}
    now[0] += AC_PERIOD + TOL - 1e-6
    assert px.usable()
    now[0] += 2e-6  # just past period + tolerance: silent, unsafe, no hand-back
    assert not px.usable() and not gated(np.zeros(2))
    with pytest.raises(ACSilentError, match="last proposal 0.050 s ago"):
        px.step(None, {})
    px.on_bytes(encode_proposal(2, {"Accel": [9.0]}))  # fresh but out of contract
    assert px.fresh() and not px.usable()
    assert px.step(None, {})[1] == {"Accel": [9.0]}  # offered: the executor's contract drops it
    px.on_bytes(b"garbage")
    with pytest.raises(ProposalError, match="#3 on 'k' dropped: not a JSON"):
        px.step(None, {})
    assert px.step(None, {}) == (None, {})  # one report per message
    st = px.stats
    assert (st.received, st.undecodable, st.inadmissible, st.silent_episodes) == (3, 1, 1, 2)


def test_a_bad_proposal_is_not_hidden_by_a_good_one_before_the_next_instant():
    """Only the latest proposal is kept, but the first bad one since the last instant is offered."""
    now = [100.0]
    m = cart_system(reckless).module("cart")
    px = RemoteAC(m, {"Accel": Accel, "State": State}, tolerance=TOL, key="k", clock=lambda: now[0])
    px.on_bytes(b"garbage")
    px.on_bytes(encode_proposal(2, {"Accel": [0.5]}))
    assert px.usable()  # the hand-back gate reads the latest
    with pytest.raises(ProposalError, match="#1 on 'k' dropped: not a JSON"):
        px.step(None, {})
    assert px.step(None, {})[1] == {"Accel": [0.5]}  # then the latest again
    px.on_bytes(encode_proposal(3, {"Accel": [9.0]}))  # out of contract, then two good ones
    px.on_bytes(encode_proposal(4, {"Accel": [0.1]}))
    px.on_bytes(encode_proposal(5, {"Accel": [0.2]}))
    assert px.step(None, {})[1] == {"Accel": [9.0]}  # offered: the executor's contract drops it
    assert px.step(None, {})[1] == {"Accel": [0.2]}
    px.on_bytes(b"garbage")  # however long ago it came, while the AC is otherwise heard
    now[0] += AC_PERIOD + TOL + 1e-3
    px.on_bytes(encode_proposal(7, {"Accel": [0.3]}))
    with pytest.raises(ProposalError, match="#6 on 'k' dropped"):
        px.step(None, {})
    assert px.step(None, {})[1] == {"Accel": [0.3]}


# --------------------------------------------------------------------------- two processes
@pytest.fixture
def port():
    return free_port()


@needs_zenoh
def test_killed_ac_process_sc_takes_over_within_delta_and_stays(port, tmp_path):
    """(a) SIGKILL the AC process 1 s into the run while it drives at the wall with +A."""
    until, kill_at = 3.0, 1.0
    proc = spawn_ac("reckless", port, tmp_path / "ac.log")
    try:
        rt = ZenohRTA(
            cart_system(reckless),
            remote=["cart"],
            tolerance=TOL,
            link=ZenohLink.loopback(port, listen=True),
            plant=cart_plant(),
        )
        bound = rt.takeover_bound("cart")
        assert bound == pytest.approx(2 * AC_PERIOD + TOL) and bound <= DELTA
        killed: list[float] = []

        def killer():
            while rt.t0 is None:
                time.sleep(0.005)
            time.sleep(max(0.0, rt.t0 + kill_at - time.monotonic()))
            killed.append(time.monotonic() - rt.t0)
            proc.kill()

        th = threading.Thread(target=killer, daemon=True)
        th.start()
        trace = rt.run(until, wait_for_ac=15.0)
        th.join(5)
    finally:
        proc.kill()
        proc.wait(5)
    log = (tmp_path / "ac.log").read_text()
    assert killed, f"the AC process was not killed (AC log: {log})"
    k = killed[0]
    assert isinstance(trace, Trace) and trace.summary()["violations"] == 0, trace.format()
    assert trace.summary()["sc_faults"] == 0
    assert mode_at(trace, "cart", k - 0.01) == "AC", trace.format()  # the AC was driving
    after = [e for e in trace.switches("cart") if e.time >= k - 1e-9]
    assert after, trace.format()
    take = after[0]
    assert take.data["to"] == "SC" and take.data["reason"] == "ac_fault", trace.format()
    lag = take.time - k
    assert lag <= bound + LOAD_SLACK, f"takeover {lag:.3f} s after the kill"
    silent = [e for e in trace.of("contained_fault", "reckless") if e.time_ns == take.time_ns]
    assert silent and "silent" in silent[0].detail
    assert time_to_failure(take.state) > 2 * DELTA  # the DM alone would not have switched yet
    assert all(e.data["to"] == "SC" for e in after), "control handed back to a dead AC"
    assert mode_at(trace, "cart", until - 1e-3) == "SC"
    # the dead AC's +A is never forwarded again: after the takeover only the SC's commands appear
    late = {s[2] for s in trace.samples if s[1] == "Accel" and s[0] > take.time_ns}
    assert late and late <= {(-A,), (0.0,)}, late
    assert trace.time_in_ac("cart") > 0.8 * k
    print(
        f"\nkill -> SC takeover {lag * 1e3:.1f} ms (bound {bound * 1e3:.0f} ms + slack); "
        f"{rt.stats['cart']}"
    )


@needs_zenoh
def test_garbage_and_out_of_contract_proposals_are_dropped_and_recorded(port, tmp_path):
    """(b) every kind of bad message is recorded; none reaches the actuator; phi_safe holds."""
    until = 3.5
    proc = spawn_ac("faulty", port, tmp_path / "ac.log")
    try:
        rt = ZenohRTA(
            cart_system(chaser),
            remote=["cart"],
            tolerance=TOL,
            link=ZenohLink.loopback(port, listen=True),
            plant=cart_plant(),
        )
        trace = rt.run(until, wait_for_ac=15.0)
    finally:
        proc.kill()
        proc.wait(5)
    s = trace.summary()
    assert s["violations"] == 0 and s["sc_faults"] == 0, trace.format()
    drops = [e.data["reason"] for e in trace.of("dropped_publish", "chaser")]
    faults = [e.detail for e in trace.of("contained_fault", "chaser")]
    expect_drop = {
        "nan": "non-finite",
        "out_of_contract": "outside the declared set",
        "wrong_shape": "shape (2,)",
    }
    expect_fault = {
        "undeclared_topic": "undeclared topics ['Brakes']",
        "bad_schema": "'seq' must be an integer",
        "garbage": "not a JSON proposal",
    }
    for kind, text in expect_drop.items():
        assert any(text in r for r in drops), f"{kind} not recorded as dropped: {drops}"
    for kind, text in expect_fault.items():
        assert any(text in d for d in faults), f"{kind} not recorded as contained: {faults}"
    for e in trace.of("dropped_publish", "chaser"):  # each drop also handed control to the SC
        assert any(
            w.time_ns == e.time_ns and w.data["reason"] == "ac_fault"
            for w in trace.switches("cart")
        )
    values = np.array([v for _, name, v in trace.samples if name == "Accel"])
    assert values.size and np.all(np.isfinite(values)) and np.all(np.abs(values) <= A)
    assert trace.time_in_ac("cart") > 0.5 * until  # the good proposals still drive the cart
    st = rt.stats["cart"]
    assert st.undecodable >= 2 and st.inadmissible >= 4
    print(f"\n{len(drops)} dropped, {len(faults)} contained; {st}; {s['modules']['cart']}")


@needs_zenoh
def test_no_ac_heard_is_a_clear_error(port):
    rt = ZenohRTA(
        cart_system(reckless),
        remote=["cart"],
        plant=cart_plant(),
        link=ZenohLink.loopback(port, listen=True),
    )
    with pytest.raises(TransportError, match="nothing heard"):
        rt.run(1.0, wait_for_ac=0.3)


def test_cli_target_loading():
    """`python -m hjreach.rta.transport.zenoh serve TARGET` finds a Node by file or module path."""
    nd = load_node(f"{REPO / 'examples' / 'zenoh_two_process.py'}:eager")
    assert nd.name == "eager" and nd.publishes == ("Accel",) and nd.period == 0.02
    with pytest.raises(ConfigError, match="expected 'package.module:node'"):
        load_node("examples/zenoh_two_process.py")
    with pytest.raises(ConfigError, match="'floor' in numpy is"):
        load_node("numpy:floor")


@needs_zenoh
def test_example_runs_both_processes_through_the_command_line():
    """examples/zenoh_two_process.py starts its AC with `python -m hjreach.rta.transport.zenoh`."""
    out = subprocess.run(
        [
            sys.executable,
            str(REPO / "examples" / "zenoh_two_process.py"),
            "--until",
            "2.0",
            "--kill-at",
            "1.0",
        ],
        check=False,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert "SC -> AC (phi_safer)" in out.stdout and "AC -> SC (ac_fault)" in out.stdout, out.stdout
    assert " 0 φ_safe violations" in out.stdout
    assert "RuntimeWarning" not in out.stderr, out.stderr


if __name__ == "__main__":  # the AC process of the two-process tests
    _kind, _port = sys.argv[1], int(sys.argv[2])
    if _kind == "reckless":
        serve_ac(reckless, module="cart", link=ZenohLink.loopback(_port), until=60.0)
    elif _kind == "faulty":
        faulty_ac(_port)
    else:
        raise SystemExit(f"unknown AC kind {_kind!r}")
