"""The cart of examples/minimal_rta.py with its advanced controller in another process (Zenoh).

    python examples/zenoh_two_process.py [--until 6] [--kill-at 2.5]

This process is the RTA process: it simulates the cart (trusted), runs the decision module and the
braking SC, and listens on tcp/127.0.0.1:<free port> with multicast scouting off. It starts the AC
process with the generic AC-side command line,

    python -m hjreach.rta.transport.zenoh serve examples/zenoh_two_process.py:eager \\
        --module cart --connect tcp/127.0.0.1:<port>

which steps `eager` every 20 ms on the state it hears and publishes proposals. The RTA process
forwards a proposal to `Accel` only while the output-enable map allows the AC and the actuator
contract admits it. At --kill-at seconds the AC process is killed: the SC takes over within
2·δ(AC) + tolerance and is never asked to hand back to the dead AC. Prints the switch / fault
trace and the summary (the same Trace as an in-process run).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from hjreach.rta import ContinuousPlant, RTASystem, Topic, node, rta
from hjreach.rta.transport import ZenohLink, ZenohRTA, free_port
from hjreach.sets import Box

A, P, DELTA = 1.0, 10.0, 0.1  # m/s^2, m, s
State = Topic("State", default=[0.0, 0.0])
Accel = Topic("Accel", default=[0.0], assumes=Box([-A], [A]))


def braking_point(s):
    return s[0] + s[1] * abs(s[1]) / (2 * A)


def time_to_failure(s):  # worst case a = +A: exact for this plant
    g = P - braking_point(s)
    return 0.0 if g <= 0 else (np.sqrt(max(s[1], 0.0) ** 2 + A * g) - s[1]) / A


@node(period=0.02, subscribes=[State], publishes=[Accel])
def eager(state, inputs):  # AC (runs in the other process): chase a goal behind the wall
    p, v = inputs["State"]
    return state, {"Accel": [float(np.clip(2.0 * (12.0 - p) - 1.5 * v, -A, A))]}


@node(period=0.05, subscribes=[State], publishes=[Accel])
def brake(state, inputs):  # SC (runs here): brake, then back off slowly
    return state, {"Accel": [-A if inputs["State"][1] > -0.5 else 0.0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--until", type=float, default=6.0, help="run length, s")
    ap.add_argument(
        "--kill-at", type=float, default=2.5, help="kill the AC process at this time, s"
    )
    args = ap.parse_args()

    cart = rta(
        "cart",
        eager,
        brake,
        DELTA,
        phi_safer=lambda s: time_to_failure(s) > 3 * DELTA,
        ttf2d=lambda s: time_to_failure(s) <= 2 * DELTA,
        phi_safe=lambda s: braking_point(s) <= P + 1e-9,
    )
    plant = ContinuousPlant(
        [0.0, 0.0],
        ["Accel"],
        ["State"],
        substep=1e-3,
        advance=lambda x, u, h: [
            x[0] + x[1] * h + 0.5 * u["Accel"][0] * h * h,
            x[1] + u["Accel"][0] * h,
        ],
    )
    port = free_port()
    rt = ZenohRTA(
        RTASystem([cart]),
        remote=["cart"],
        plant=plant,
        tolerance=0.02,
        link=ZenohLink.loopback(port, listen=True),
    )
    ac = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hjreach.rta.transport.zenoh",
            "serve",
            f"{Path(__file__).resolve()}:eager",
            "--module",
            "cart",
            "--connect",
            f"tcp/127.0.0.1:{port}",
            "--until",
            "60",
        ]
    )

    def kill_later() -> None:
        while rt.t0 is None:
            time.sleep(0.01)
        time.sleep(max(0.0, rt.t0 + args.kill_at - time.monotonic()))
        ac.kill()
        print(f"t={time.monotonic() - rt.t0:9.4f}s killed the AC process (pid {ac.pid})")

    threading.Thread(target=kill_later, daemon=True).start()
    try:
        trace = rt.run(args.until, wait_for_ac=15.0)
    finally:
        ac.kill()
        ac.wait()
    print(trace.format(kinds=("switch", "contained_fault", "dropped_publish", "violation")))
    s = trace.summary()
    m = s["modules"]["cart"]
    print(
        f"AC in control {m['time_in_ac_s']:.2f} s of {s['duration_s']:.0f} s, {m['switches']} "
        f"switches, {s['violations']} φ_safe violations, {s['deadline_misses']} deadline misses; "
        f"takeover bound {rt.takeover_bound('cart') * 1e3:.0f} ms; {rt.stats['cart']}"
    )


if __name__ == "__main__":
    main()
