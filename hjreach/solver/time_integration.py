"""Explicit TVD Runge-Kutta steps for ``dV/dtau = L(V)`` (Shu & Osher 1988).

* ``euler``: ``V1 = V + dt L(V)``
* ``rk2`` (Heun, TVD): ``V1 = V + dt L(V)``; ``V' = V/2 + (V1 + dt L(V1))/2``
* ``rk3``: ``V1 = V + dt L(V)``; ``V2 = 3V/4 + (V1 + dt L(V1))/4``;
  ``V' = V/3 + 2 (V2 + dt L(V2))/3``

Each is a convex combination of forward-Euler steps, so it keeps the TVD/monotonicity property of
the Euler step under the same CFL bound. Value post-processing (max with an obstacle or a cost)
is applied by the solver after the whole step, as ToolboxLS and hj_reachability do.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

Array = Any
Rhs = Callable[[Array], Array]


def euler(rhs: Rhs, v: Array, dt) -> Array:
    return v + dt * rhs(v)


def rk2(rhs: Rhs, v: Array, dt) -> Array:
    v1 = v + dt * rhs(v)
    return 0.5 * v + 0.5 * (v1 + dt * rhs(v1))


def rk3(rhs: Rhs, v: Array, dt) -> Array:
    v1 = v + dt * rhs(v)
    v2 = 0.75 * v + 0.25 * (v1 + dt * rhs(v1))
    return v / 3 + (2 / 3) * (v2 + dt * rhs(v2))


INTEGRATORS: dict[str, Callable[[Rhs, Array, Any], Array]] = {
    "euler": euler,
    "rk2": rk2,
    "rk3": rk3,
}
