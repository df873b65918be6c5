"""The planar quadrotor (6D) avoiding obstacles in the vertical x-z plane.

Two rotors at distance ``arm`` from the centre give thrusts ``T1`` (left) and ``T2`` (right); the
body is pitched by ``theta`` (counter-clockwise, 0 at hover)::

    x'   = v_x                       v_x' = -(T1 + T2) sin(theta) / m - drag_v v_x / m + d_x
    z'   = v_z                       v_z' =  (T1 + T2) cos(theta) / m - g - drag_v v_z / m + d_z
    theta' = omega                   omega' = arm (T2 - T1) / I - drag_w omega / I

The model of helperOC's ``Quad6D`` (HJReachability on GitHub) and of the planar-quadrotor examples
of the reachability literature, with its parameter values: m 1.25 kg, I 0.03 kg m^2, arm 0.5 m,
drag 0.25 kg/s and 0.02255 kg m^2/s, each rotor 0 .. 1.5 m g / 2 N (hover at 2/3 of full thrust).
The wind ``d`` bounds unmodelled forces per unit mass.

| index | name  | unit  | grid (`failure_value`'s workspace) |
|-------|-------|-------|------------------------------------|
| 0     | x     | m     | [-5, 5]                            |
| 1     | z     | m     | [0, 4] (ground at 0, ceiling at 4) |
| 2     | theta | rad   | [-pi, pi) periodic                 |
| 3     | v_x   | m/s   | e.g. [-2, 2]                       |
| 4     | v_z   | m/s   | e.g. [-2, 2]                       |
| 5     | omega | rad/s | e.g. [-4, 4]                       |

Inputs: control ``(T1, T2)`` in ``[0, thrust_max]^2`` (N), ``control_mode = "max"``: the control
keeps the value (the distance to the obstacles) large; disturbance ``(d_x, d_z)`` in
``[-wind, wind]^2`` (m/s^2), ``disturbance_mode = "min"``. With the failure set's signed distance
as target, ``solve(..., kind="brt")`` gives the states from which no thrust policy avoids a
collision within the horizon (``V <= 0``) whatever the wind does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from hjreach.sets import Box
from hjreach.solver.system import AffineDynamics

G = 9.81  # m/s^2

#: Obstacles of the default workspace: (x_lo, z_lo, x_hi, z_hi) in m (two pillars and a beam).
OBSTACLES = ((-2.5, 0.0, -1.5, 2.0), (1.5, 2.0, 2.5, 4.0), (-0.5, 1.2, 0.5, 1.6))


@dataclass(frozen=True)
class PlanarQuadrotor(AffineDynamics):
    """Planar quadrotor (module docstring): state (x, z, theta, v_x, v_z, omega), thrusts (T1, T2).

    Parameters: mass (kg), inertia (kg m^2), arm (m), drag_v (kg/s), drag_w (kg m^2/s), g
    (m/s^2), thrust_max per rotor (N; default 1.5 m g / 2), wind (m/s^2, per axis).
    """

    mass: float = 1.25
    inertia: float = 0.03
    arm: float = 0.5
    drag_v: float = 0.25
    drag_w: float = 0.02255
    g: float = G
    thrust_max: float = 1.5 * 1.25 * G / 2
    wind: float = 0.0

    axes = ("x", "z", "theta", "v_x", "v_z", "omega")
    units = ("m", "m", "rad", "m/s", "m/s", "rad/s")
    control_mode = "max"
    disturbance_mode = "min"

    @property
    def control_set(self) -> Box:
        return Box([0.0, 0.0], [self.thrust_max, self.thrust_max])

    @property
    def disturbance_set(self) -> Box | None:
        return Box.symmetric([self.wind, self.wind]) if self.wind > 0 else None

    def drift(self, x):
        m, i = self.mass, self.inertia
        return jnp.stack(
            [
                x[3],
                x[4],
                x[5],
                -self.drag_v * x[3] / m,
                -self.g - self.drag_v * x[4] / m,
                -self.drag_w * x[5] / i,
            ]
        )

    def control_matrix(self, x):
        s, c = jnp.sin(x[2]) / self.mass, jnp.cos(x[2]) / self.mass
        r = self.arm / self.inertia
        z = 0.0 * x[0]
        return jnp.stack(
            [
                jnp.stack([z, z]),
                jnp.stack([z, z]),
                jnp.stack([z, z]),
                jnp.stack([-s, -s]),
                jnp.stack([c, c]),
                jnp.stack([z - r, z + r]),
            ]
        )

    def disturbance_matrix(self, x):
        return jnp.array(
            [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]],
            dtype=x.dtype,
        )


def failure_value(
    states: np.ndarray,
    obstacles=OBSTACLES,
    *,
    ground: float = 0.0,
    ceiling: float | None = 4.0,
    radius: float = 0.2,
) -> np.ndarray:
    """Signed distance (m) from the quadrotor's centre, inflated by ``radius``, to the obstacles
    (boxes ``(x_lo, z_lo, x_hi, z_hi)``), the ground and the ceiling: ``< 0`` in collision.
    ``states`` is ``(..., 6)`` (only x and z are read)."""
    x, z = np.asarray(states)[..., 0], np.asarray(states)[..., 1]
    d = z - ground
    if ceiling is not None:
        d = np.minimum(d, ceiling - z)
    for x_lo, z_lo, x_hi, z_hi in obstacles:
        cx, cz = (x_lo + x_hi) / 2, (z_lo + z_hi) / 2
        hx, hz = (x_hi - x_lo) / 2, (z_hi - z_lo) / 2
        qx, qz = np.abs(x - cx) - hx, np.abs(z - cz) - hz
        box = np.hypot(np.maximum(qx, 0), np.maximum(qz, 0)) + np.minimum(np.maximum(qx, qz), 0)
        d = np.minimum(d, box)
    return d - radius


def workspace_grid(shape, *, v_max: float = 2.0, omega_max: float = 4.0):
    """The default workspace's grid (`hjreach.grid.Grid`): x in [-5, 5], z in [0, 4], theta
    periodic, |v| <= v_max, |omega| <= omega_max."""
    from hjreach.grid import Grid

    lo = (-5.0, 0.0, -math.pi, -v_max, -v_max, -omega_max)
    hi = (5.0, 4.0, math.pi, v_max, v_max, omega_max)
    periodic = (False, False, True, False, False, False)
    return Grid.named(PlanarQuadrotor.axes, PlanarQuadrotor.units, lo, hi, tuple(shape), periodic)
