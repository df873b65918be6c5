"""The 10D near-hover quadrotor, decomposed per axis, relative to a reference (FaSTrack).

Two reference models, each split into an x subsystem (4D, reused for y) and a z subsystem (2D):

* FaSTrack's kinematic point-mass planner (`PlannerTrackingX`, `PlannerTrackingZ`): the planner's
  velocity b is a maximizing input, so the relative velocity is the drone's absolute velocity. Used
  for the planner's obstacle padding, as in the FaSTrack paper.
* A double-integrator reference with bounded acceleration |a_ref| <= a_ref_max
  (`ReferenceTrackingX`, `ReferenceTrackingZ`): the relative state per axis is (x_r, v_r, theta,
  omega), so resetting the reference to the drone's position and velocity at an SC takeover gives the
  hand-over state (0, 0, theta, omega).

Sources: helperOC `dynSys/@Q10D_Q3D_Rel/dynamics.m` and fastrack `precomputation/Q10D_Q3D.m`
(HJReachability on GitHub); the parameter values (n0 = 10, d1 = 8, d0 = 10 from helperOC; kT = 0.91; tracker angle command +-20 deg and thrust
[0, 1.5 g] from fastrack; planner speed +-0.5 m/s; disturbance +-0.1 per axis from helperOC).
The decomposition is exact (Chen, Herbert, Vashishtha, Bansal, Tomlin, IEEE TAC 2018): the
subsystems share no state and no control.

In every tracking game the tracker (control) minimizes and the reference/planner plus the
disturbance (the "disturbance" input vector) maximize: `control_mode = "min"`,
`disturbance_mode = "max"`. Cost l = x_r**2 (z_r**2 for z), solved with V <- max(V, l).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp

from hjreach.sets import Box
from hjreach.solver.system import AffineDynamics

G = 9.81  # m/s^2


@dataclass(frozen=True)
class _AttitudeAxis(AffineDynamics):
    """The tracker half of an x (or y) subsystem: position error, velocity, pitch, pitch rate.

    Shared drift and control of both x models (they differ only in their disturbance inputs)::

        d/dt x_r = v,  d/dt v = g tan(theta),  d/dt theta = -d1 theta + omega,
        d/dt omega = -d0 theta + n0 u,    |u| <= u_max (tracker, minimizes)

    Parameters: n0, d1, d0 (1/s^2, 1/s, 1/s^2; helperOC defaults 10, 8, 10), g (m/s^2),
    u_max (rad, fastrack: 20 deg).
    """

    n0: float = 10.0
    d1: float = 8.0
    d0: float = 10.0
    g: float = G
    u_max: float = math.pi / 9

    control_mode = "min"
    disturbance_mode = "max"

    @property
    def control_set(self) -> Box:
        return Box([-self.u_max], [self.u_max])

    def drift(self, x):
        return jnp.array([x[1], self.g * jnp.tan(x[2]), -self.d1 * x[2] + x[3], -self.d0 * x[2]])

    def control_matrix(self, x):
        return jnp.array([[0.0], [0.0], [0.0], [self.n0]], dtype=x.dtype)


@dataclass(frozen=True)
class _ThrustAxis(AffineDynamics):
    """The tracker half of a z subsystem: d/dt z_r = v_z, d/dt v_z = kT u_T - g, with the thrust
    command u_T in [u_T_min, u_T_max] (tracker, minimizes; fastrack: [0, 1.5 g]), kT = 0.91."""

    kT: float = 0.91
    g: float = G
    u_T_min: float = 0.0
    u_T_max: float = 1.5 * G

    control_mode = "min"
    disturbance_mode = "max"

    @property
    def control_set(self) -> Box:
        return Box([self.u_T_min], [self.u_T_max])

    def drift(self, x):
        return jnp.array([x[1], -self.g + 0.0 * x[0]])

    def control_matrix(self, x):
        return jnp.array([[0.0], [self.kT]], dtype=x.dtype)


@dataclass(frozen=True)
class PlannerTrackingX(_AttitudeAxis):
    """x subsystem of the 10D quadrotor relative to FaSTrack's kinematic planner.

    Dynamics (per point, SI units)::

        d/dt x_r   = v - b + d_x
        d/dt v     = g tan(theta)
        d/dt theta = -d1 theta + omega
        d/dt omega = -d0 theta + n0 u

    | index | name  | unit  | meaning                                    |
    |-------|-------|-------|--------------------------------------------|
    | 0     | x_r   | m     | drone x minus planner x                    |
    | 1     | v     | m/s   | drone x velocity (the planner has none)    |
    | 2     | theta | rad   | pitch                                      |
    | 3     | omega | rad/s | pitch rate                                 |

    Control (tracker, minimizes): u, the pitch command, |u| <= u_max (rad).
    Disturbance (maximizes): (b, d_x): planner speed |b| <= b_max (m/s) and position-rate
    disturbance |d_x| <= d_x_max (m/s).

    Parameters: those of the attitude loop (n0, d1, d0, g, u_max), b_max (m/s, 0.5),
    d_x_max (m/s, 0.1, helperOC).
    """

    b_max: float = 0.5
    d_x_max: float = 0.1

    axes = ("x_r", "v", "theta", "omega")
    units = ("m", "m/s", "rad", "rad/s")

    @property
    def disturbance_set(self) -> Box:
        return Box([-self.b_max, -self.d_x_max], [self.b_max, self.d_x_max])

    def disturbance_matrix(self, x):
        return jnp.array([[-1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], dtype=x.dtype)


@dataclass(frozen=True)
class PlannerTrackingZ(_ThrustAxis):
    """z subsystem of the 10D quadrotor relative to FaSTrack's kinematic planner.

    Dynamics::

        d/dt z_r = v_z - b_z + d_z
        d/dt v_z = kT u_T - g

    | index | name | unit | meaning                  |
    |-------|------|------|--------------------------|
    | 0     | z_r  | m    | drone z minus planner z  |
    | 1     | v_z  | m/s  | drone vertical velocity  |

    Control (tracker, minimizes): thrust command u_T in [u_T_min, u_T_max] (fastrack: [0, 1.5 g]).
    Disturbance (maximizes): (b_z, d_z), |b_z| <= b_z_max, |d_z| <= d_z_max (m/s).
    Parameters: kT = 0.91 (thrust gain), g (m/s^2).
    """

    b_z_max: float = 0.5
    d_z_max: float = 0.1

    axes = ("z_r", "v_z")
    units = ("m", "m/s")

    @property
    def disturbance_set(self) -> Box:
        return Box([-self.b_z_max, -self.d_z_max], [self.b_z_max, self.d_z_max])

    def disturbance_matrix(self, x):
        return jnp.array([[-1.0, 1.0], [0.0, 0.0]], dtype=x.dtype)


@dataclass(frozen=True)
class ReferenceTrackingX(_AttitudeAxis):
    """x subsystem of the 10D quadrotor relative to a double-integrator reference (RTA hand-over).

    The reference is (x_ref, v_ref) with d/dt v_ref = a_ref, |a_ref| <= a_ref_max; x_r and v_r are
    drone minus reference. At an SC takeover the reference is reset to the drone's position and
    velocity, so the relative state is (0, 0, theta, omega).

    Dynamics::

        d/dt x_r   = v_r + d_x
        d/dt v_r   = g tan(theta) - a_ref + d_v
        d/dt theta = -d1 theta + omega
        d/dt omega = -d0 theta + n0 u

    | index | name  | unit  | meaning                          |
    |-------|-------|-------|----------------------------------|
    | 0     | x_r   | m     | drone x minus reference x        |
    | 1     | v_r   | m/s   | drone minus reference velocity   |
    | 2     | theta | rad   | pitch                            |
    | 3     | omega | rad/s | pitch rate                       |

    Control (tracker, minimizes): u, |u| <= u_max (rad).
    Disturbance (maximizes): (a_ref, d_x, d_v) with |a_ref| <= a_ref_max (m/s^2, project choice,
    default 0.5, well below g tan 20 deg = 3.57), |d_x| <= d_x_max (m/s), |d_v| <= d_v_max (m/s^2).
    """

    a_ref_max: float = 0.5
    d_x_max: float = 0.1
    d_v_max: float = 0.1

    axes = ("x_r", "v_r", "theta", "omega")
    units = ("m", "m/s", "rad", "rad/s")

    @property
    def disturbance_set(self) -> Box:
        return Box(
            [-self.a_ref_max, -self.d_x_max, -self.d_v_max],
            [self.a_ref_max, self.d_x_max, self.d_v_max],
        )

    def disturbance_matrix(self, x):
        return jnp.array(
            [[0.0, 1.0, 0.0], [-1.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=x.dtype
        )


@dataclass(frozen=True)
class ReferenceTrackingZ(_ThrustAxis):
    """z subsystem relative to a double-integrator reference (RTA hand-over).

    Dynamics::

        d/dt z_r  = v_zr + d_z
        d/dt v_zr = kT u_T - g - a_ref + d_v

    | index | name | unit | meaning                              |
    |-------|------|------|--------------------------------------|
    | 0     | z_r  | m    | drone z minus reference z            |
    | 1     | v_zr | m/s  | drone minus reference vertical speed |

    Control (tracker, minimizes): thrust u_T in [u_T_min, u_T_max].
    Disturbance (maximizes): (a_ref, d_z, d_v), |a_ref| <= a_ref_max, |d_z| <= d_z_max,
    |d_v| <= d_v_max. The hand-over state is (0, 0): there is no attitude lag in z.
    """

    a_ref_max: float = 0.5
    d_z_max: float = 0.1
    d_v_max: float = 0.1

    axes = ("z_r", "v_zr")
    units = ("m", "m/s")

    @property
    def disturbance_set(self) -> Box:
        return Box(
            [-self.a_ref_max, -self.d_z_max, -self.d_v_max],
            [self.a_ref_max, self.d_z_max, self.d_v_max],
        )

    def disturbance_matrix(self, x):
        return jnp.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 1.0]], dtype=x.dtype)


def hover_thrust(kT: float = 0.91, g: float = G) -> float:
    """Thrust command that holds altitude: kT u_T = g."""
    return g / kT
