"""Minimal RTA example: a cart in front of a wall, an eager AC, a braking SC, one module.

State (p [m], v [m/s]), command a [m/s^2] with |a| <= A; the wall is at P. φ_safe is the set the
SC can hold: the braking point p + v|v|/(2A) is not past the wall. The worst-case time to leave
it, T(p, v), is closed-form, so TTF2D = {T <= 2Δ} and PhiSafer = {T > 3Δ} are written by hand
(an artifact's `.ttf2d` / `.phi_safer` would slot in the same way).
Run: python examples/minimal_rta.py
"""

import numpy as np

from hjreach.rta import ContinuousPlant, RTASystem, Topic, node, rta, simulate
from hjreach.sets import Box

A, P, DELTA = 1.0, 10.0, 0.1  # m/s^2, m, s

State = Topic("State", default=[0.0, 0.0])  # (p, v), written by the plant
Accel = Topic("Accel", default=[0.0], assumes=Box([-A], [A]))  # the actuator contract


def braking_point(s):
    return s[0] + s[1] * abs(s[1]) / (2 * A)


def time_to_failure(s):  # worst case: a = +A
    g = P - braking_point(s)
    return 0.0 if g <= 0 else (np.sqrt(max(s[1], 0.0) ** 2 + A * g) - s[1]) / A


@node(period=0.02, subscribes=[State], publishes=[Accel])
def eager(state, inputs):  # AC: chase a goal behind the wall
    p, v = inputs["State"]
    return state, {"Accel": [float(np.clip(2.0 * (12.0 - p) - 1.5 * v, -A, A))]}


@node(period=0.05, subscribes=[State], publishes=[Accel])
def brake(state, inputs):  # SC: brake, then back off slowly
    return state, {"Accel": [-A if inputs["State"][1] > -0.5 else 0.0]}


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
    subscribes=["Accel"],
    publishes=["State"],
    derivative=lambda x, u: [x[1], u["Accel"][0]],
    substep=1e-3,
)

trace = simulate(RTASystem([cart]), 10.0, plant=plant)
print(trace.format())
s = trace.summary()
print(
    f"AC in control {s['modules']['cart']['time_in_ac_s']:.2f} s of {s['duration_s']:.0f} s, "
    f"{s['modules']['cart']['switches']} switches, {s['violations']} φ_safe violations"
)
