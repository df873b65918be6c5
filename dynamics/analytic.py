"""Small analytic models with known reachable sets, used by tests and benchmarks.

* `DoubleIntegrator`: x'' = u, the minimum-time problem has a closed-form switching curve.
* `DubinsCar`: constant speed, bounded turn rate.
* `Air3D`: relative dynamics of two Dubins cars (evader controls, pursuer disturbs), the Level Set
  Toolbox's classic example, as in hj_reachability `systems/air3d.py` (speeds 5, turn rates 1,
  collision radius 5, domain [-6, 20] x [-10, 10] x [0, 2 pi), horizon 2.8 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from hjreach.sets import Box
from hjreach.solver.system import AffineDynamics


@dataclass(frozen=True)
class DoubleIntegrator(AffineDynamics):
    """x' = v, v' = u + d.

    | index | name | unit |
    |-------|------|------|
    | 0     | x    | m    |
    | 1     | v    | m/s  |

    Control: |u| <= u_max (m/s^2), role `control_mode` ("min" reaches the target, "max" avoids it).
    Disturbance: |d| <= d_max (m/s^2) on the velocity rate, role `disturbance_mode`.
    Closed form (d_max = 0): the minimum time to reach the origin is
    T(x, v) = v/u + 2 sqrt(x/u + v^2/(2 u^2)) for x + v|v|/(2u) > 0 (mirror otherwise).
    """

    u_max: float = 1.0
    d_max: float = 0.0
    control_mode: str = "min"
    disturbance_mode: str = "max"

    axes = ("x", "v")
    units = ("m", "m/s")

    @property
    def control_set(self) -> Box:
        return Box([-self.u_max], [self.u_max])

    @property
    def disturbance_set(self) -> Box:
        return Box([-self.d_max], [self.d_max])

    def drift(self, x):
        return jnp.array([x[1], 0.0 * x[0]])

    def control_matrix(self, x):
        return jnp.array([[0.0], [1.0]], dtype=x.dtype)

    def disturbance_matrix(self, x):
        return jnp.array([[0.0], [1.0]], dtype=x.dtype)


def double_integrator_min_time(x, v, u_max: float = 1.0):
    """Closed-form minimum time (s) for x' = v, v' = u, |u| <= u_max, to reach (0, 0) (numpy)."""
    import numpy as np

    x, v = np.asarray(x, float), np.asarray(v, float)
    s = np.where(x + v * np.abs(v) / (2 * u_max) > 0, 1.0, -1.0)  # side of the switching curve
    xs, vs = s * x, s * v
    return vs / u_max + 2.0 * np.sqrt(np.maximum(xs / u_max + vs**2 / (2 * u_max**2), 0.0))


@dataclass(frozen=True)
class DubinsCar(AffineDynamics):
    """x' = speed cos(psi) + d_x, y' = speed sin(psi) + d_y, psi' = u.

    | index | name | unit | bounds          |
    |-------|------|------|-----------------|
    | 0     | x    | m    |                 |
    | 1     | y    | m    |                 |
    | 2     | psi  | rad  | periodic [0, 2pi) |

    Control: |u| <= turn_rate (rad/s). Disturbance: |d_x|, |d_y| <= d_max (m/s).
    """

    speed: float = 1.0
    turn_rate: float = 1.0
    d_max: float = 0.0
    control_mode: str = "min"
    disturbance_mode: str = "max"

    axes = ("x", "y", "psi")
    units = ("m", "m", "rad")

    @property
    def control_set(self) -> Box:
        return Box([-self.turn_rate], [self.turn_rate])

    @property
    def disturbance_set(self) -> Box:
        return Box.symmetric([self.d_max, self.d_max])

    def drift(self, x):
        return jnp.array([self.speed * jnp.cos(x[2]), self.speed * jnp.sin(x[2]), 0.0 * x[0]])

    def control_matrix(self, x):
        return jnp.array([[0.0], [0.0], [1.0]], dtype=x.dtype)

    def disturbance_matrix(self, x):
        return jnp.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], dtype=x.dtype)


@dataclass(frozen=True)
class Air3D(AffineDynamics):
    """Pursuer relative to evader, in the evader's frame (Mitchell, Bayen, Tomlin 2005).

        x'   = -v_e + v_p cos(psi) + u y
        y'   =  v_p sin(psi) - u x
        psi' =  d - u

    | index | name | unit | bounds (benchmark)   |
    |-------|------|------|----------------------|
    | 0     | x    | m    | [-6, 20]             |
    | 1     | y    | m    | [-10, 10]            |
    | 2     | psi  | rad  | [0, 2 pi) periodic   |

    Control: the evader's turn rate |u| <= evader_turn_rate, "max" (it avoids the collision set
    {x^2 + y^2 <= collision_radius^2}). Disturbance: the pursuer's turn rate |d| <= pursuer_turn_rate,
    "min". Speeds v_e = evader_speed, v_p = pursuer_speed (5 m/s), turn rates 1 rad/s.
    """

    evader_speed: float = 5.0
    pursuer_speed: float = 5.0
    evader_turn_rate: float = 1.0
    pursuer_turn_rate: float = 1.0
    collision_radius: float = 5.0

    axes = ("x", "y", "psi")
    units = ("m", "m", "rad")
    control_mode = "max"
    disturbance_mode = "min"

    @property
    def control_set(self) -> Box:
        return Box([-self.evader_turn_rate], [self.evader_turn_rate])

    @property
    def disturbance_set(self) -> Box:
        return Box([-self.pursuer_turn_rate], [self.pursuer_turn_rate])

    def drift(self, x):
        return jnp.array(
            [
                -self.evader_speed + self.pursuer_speed * jnp.cos(x[2]),
                self.pursuer_speed * jnp.sin(x[2]),
                0.0 * x[0],
            ]
        )

    def control_matrix(self, x):
        return jnp.array([[x[1]], [-x[0]], [-1.0 + 0.0 * x[0]]])

    def disturbance_matrix(self, x):
        return jnp.array([[0.0], [0.0], [1.0]], dtype=x.dtype)
