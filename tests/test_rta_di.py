"""Closed-form 1-D double integrator used by the runtime tests (and checks of its closed forms).

State s = (p, v), input a with |a| <= A, wall at P. Braking function f(p, v) = p + v|v|/(2A):
the position where full braking (a = -A while v > 0) stops. φ_safe = {f <= P} is invariant under
the SC below for any hold of its command (f' = v + |v| a / A is 0 when v > 0, a = -A, and < 0
when v < 0), so P2a holds at any SC period.

Worst case: a = +A maximises f' = v + |v| a/A pointwise (and keeps v largest), so the time to
leave φ_safe is, with g = P - f >= 0,

    T(p, v) = (sqrt(max(v, 0)^2 + A g) - v) / A

(for v >= 0 solve A t^2 + 2 v t = g; for v < 0 add the time -v/A during which f stays constant).
Along the +A trajectory T decreases at exactly rate 1, and along any admissible one at rate <= 1.
TTF2D = {T <= 2Δ}; PhiSafer = {T > kΔ}, k >= 2.

Why 2Δ is enough with a held SC command: the last DM step that kept AC saw T > 2Δ; the next one
(Δ later) sees T > Δ and switches; the plant keeps the last admitted command (|a| <= A, inside the
worst case) until the SC's first publish, at most δ(SC) <= Δ later (0 with the default order when
the SC's calendar hits the DM's instant), when T > Δ - δ(SC) >= 0. From there the SC's invariance
holds. The margin left is Δ - δ(SC) of time-to-failure.
"""

from __future__ import annotations

import numpy as np
import pytest

A, P, VB = 1.0, 10.0, 0.5
TOL = 1e-9


def braking(s) -> float:
    p, v = float(s[0]), float(s[1])
    return p + v * abs(v) / (2 * A)


def ttf(s) -> float:
    """Exact worst-case time to leave φ_safe (0 when already outside)."""
    g = P - braking(s)
    if g <= 0:
        return 0.0
    v = float(s[1])
    return (np.sqrt(max(v, 0.0) ** 2 + A * g) - v) / A


def phi_safe(s) -> bool:
    return braking(s) <= P + TOL


def make_ttf2d(delta: float):
    return lambda s: ttf(s) <= 2 * delta


def make_phi_safer(delta: float, k: float = 3.0):
    return lambda s: ttf(s) > k * delta


def sc_command(v: float) -> float:
    """Brake, then back away from the wall at VB (liveness P2b)."""
    return -A if v > -VB else 0.0


def derivative(x, inputs):
    return np.array([x[1], float(inputs["Accel"][0])])


def state_at_ttf(T: float, v0: float) -> np.ndarray:
    """A state with v = v0 >= 0 whose time to failure is exactly T: g = A T^2 + 2 v0 T."""
    g = A * T * T + 2 * v0 * T
    return np.array([P - v0 * abs(v0) / (2 * A) - g, v0])


@pytest.mark.parametrize("s", [(0.0, 0.0), (5.0, 2.0), (9.0, -1.5), (-3.0, 4.0), (9.9, 0.1)])
def test_ttf_matches_worst_case_rollout(s):
    """T(s) from the closed form equals the time a = +A takes to push f over P (fine Euler-free
    exact rollout), and no bang-bang alternative input fails earlier."""
    T = ttf(s)
    p, v = s
    # exact trajectory under a = +A: p(t) = p + v t + t^2/2, v(t) = v + t
    ts = np.linspace(0, T + 1.0, 20001)
    fs = np.array([braking((p + v * t + A * t * t / 2, v + A * t)) for t in ts])
    first = ts[np.argmax(fs > P + 1e-12)]
    assert abs(first - T) < 2 * (ts[1] - ts[0])
    rng = np.random.default_rng(0)
    for _ in range(50):  # random piecewise-constant admissible inputs never fail sooner
        x, t, h = np.array(s, float), 0.0, 1e-3
        while t < T - 1e-3:
            a = rng.choice([-A, 0.0, A])
            for _ in range(20):
                x = x + h * np.array([x[1] + 0.5 * h * a, a])
                t += h
                assert braking(x) <= P + 1e-9 or t >= T - 1e-3
