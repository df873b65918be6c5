"""Workspace models for the motion-primitive DM: position and velocity under the AC's acceleration bound.

The decision module asks "can some admissible input drive the drone out of phi_safe within t?"
(Reach(s, *, t) in artifacts/FORMAT.md). Any command the AC's output contract admits (tilt |theta| <= theta_max
per axis, thrust in [u_T_min, u_T_max]) produces an acceleration of at most g tan(theta_max) per
horizontal axis and kT u_T - g vertically, plus the model disturbance. Both the AC's input and the
disturbance cooperate in this reach problem: `control_mode = disturbance_mode = "min"` with the
convention l < 0 outside phi_safe.

The planar part treats houses as full-height columns; the vertical part handles ground and ceiling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp

from hjreach.sets import Box
from hjreach.solver.system import AffineDynamics

G = 9.81


@dataclass(frozen=True)
class PlanarWorkspace(AffineDynamics):
    """Horizontal position and velocity of the drone under any input the AC contract admits.

    Dynamics::

        d/dt p_x = v_x + d_px     d/dt v_x = a_x + d_vx
        d/dt p_y = v_y + d_py     d/dt v_y = a_y + d_vy

    | index | name | unit | meaning        |
    |-------|------|------|----------------|
    | 0     | p_x  | m    | position x     |
    | 1     | p_y  | m    | position y     |
    | 2     | v_x  | m/s  | velocity x     |
    | 3     | v_y  | m/s  | velocity y     |

    Input (the AC, "min": cooperates in leaving phi_safe): (a_x, a_y), |a_i| <= a_max with
    a_max = g tan(theta_max) (3.57 m/s^2 at 20 deg, the AC's tilt contract).
    Disturbance ("min" too): (d_px, d_py, d_vx, d_vy), |d_p| <= d_p_max (m/s), |d_v| <= d_v_max (m/s^2)
    (the 10D model's disturbance, helperOC +-0.1).
    """

    g: float = G
    theta_max: float = math.pi / 9
    d_p_max: float = 0.1
    d_v_max: float = 0.1

    axes = ("p_x", "p_y", "v_x", "v_y")
    units = ("m", "m", "m/s", "m/s")
    control_mode = "min"
    disturbance_mode = "min"

    @property
    def a_max(self) -> float:
        """Largest horizontal acceleration per axis the AC can command, g tan(theta_max) (m/s^2)."""
        return self.g * math.tan(self.theta_max)

    @property
    def control_set(self) -> Box:
        return Box.symmetric([self.a_max, self.a_max])

    @property
    def disturbance_set(self) -> Box:
        return Box.symmetric([self.d_p_max, self.d_p_max, self.d_v_max, self.d_v_max])

    def drift(self, x):
        return jnp.array([x[2], x[3], 0.0 * x[0], 0.0 * x[0]])

    def control_matrix(self, x):
        return jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], dtype=x.dtype)

    def disturbance_matrix(self, x):
        return jnp.eye(4, dtype=x.dtype)


@dataclass(frozen=True)
class VerticalWorkspace(AffineDynamics):
    """Altitude and vertical speed under any thrust the AC contract admits.

    Dynamics::

        d/dt z   = v_z + d_z
        d/dt v_z = a_z + d_vz,   a_z = kT u_T - g in [a_z_min, a_z_max]

    | index | name | unit | meaning          |
    |-------|------|------|------------------|
    | 0     | z    | m    | altitude         |
    | 1     | v_z  | m/s  | vertical speed   |

    Input ("min"): a_z (m/s^2), the AC's thrust contract u_T in [(g + a_z_min)/kT, (g + a_z_max)/kT]
    (default +-2 m/s^2 around hover; the full fastrack range [0, 1.5 g] would allow free fall, which
    leaves every state of a 6 m high map within 0.3 s). Disturbance ("min"): (d_z, d_vz).
    """

    a_z_min: float = -2.0
    a_z_max: float = 2.0
    d_p_max: float = 0.1
    d_v_max: float = 0.1

    axes = ("z", "v_z")
    units = ("m", "m/s")
    control_mode = "min"
    disturbance_mode = "min"

    @property
    def a_range(self) -> tuple[float, float]:
        """(lowest, highest) vertical acceleration the AC can command (m/s^2)."""
        return (self.a_z_min, self.a_z_max)

    @property
    def control_set(self) -> Box:
        return Box([self.a_z_min], [self.a_z_max])

    @property
    def disturbance_set(self) -> Box:
        return Box.symmetric([self.d_p_max, self.d_v_max])

    def drift(self, x):
        return jnp.array([x[1], 0.0 * x[0]])

    def control_matrix(self, x):
        return jnp.array([[0.0], [1.0]], dtype=x.dtype)

    def disturbance_matrix(self, x):
        return jnp.eye(2, dtype=x.dtype)
