"""RotorPy's multirotor as the plant of the quadrotor study, in the city map the artifact was made for.

**Vehicle and control abstraction.** Bitcraze Crazyflie 2.0 parameters
(`rotorpy.vehicles.crazyflie_params`, 30 g) with RotorPy's ``cmd_ctatt`` abstraction (collective
thrust + attitude quaternion, its on-board PD attitude loop kp_att = 310, kd_att = 57), ``aero=True``
(rotor drag, induced inflow; the crazyflie has no parasitic drag terms). Why not the others:
crazyflie + SE3 + ``cmd_ctbr`` diverges (measured: 16 m off after 3 s of hover); the Hummingbird
(`hummingbird_params`, 0.5 kg) flies stably with ``cmd_ctatt`` but its rotor drag is a linear drag
of 1.4 m/s² per m/s (4 k_d ω_hover / m), so a 10° tilt holds only 1.2 m/s and the drag at the
φ_safe speed limit (2 m/s, 2.8 m/s²) exceeds what a ±10° tracker can command (g tan 10° = 1.73):
measured by `fit.py`, translational residual 1.34 m/s² against 0.38 for the crazyflie.

**The command topic** is the artifact's input topic (``quad10d/attitude_thrust_cmd``, channels
``pitch_cmd_rad, roll_cmd_rad, thrust_cmd``) with the artifact's input set as its contract:

- ``pitch_cmd_rad`` = θ_x, the tilt of the thrust axis toward +x, ``roll_cmd_rad`` = θ_y, toward +y
  (both the 10D model's per-axis angle: v̇_x = g tan θ_x, v̇_y = g tan θ_y); yaw is held at 0;
- ``thrust_cmd`` = u_T in the model's units (kT u_T is the vertical specific force): the plant applies
  the collective thrust T = m kT u_T / b3_z (tilt-compensated, b3 the body z axis), so the vertical
  acceleration is kT u_T − g and the horizontal ones are kT u_T tan θ as in the model.

The commanded attitude is R_des = [b1 b2 b3] with b3 ∝ (tan θ_x, tan θ_y, 1), b2 = b3 × e1 / |.|,
b1 = b2 × b3 (RotorPy's SE3 convention at yaw 0). The input is held between events (zero-order hold)
and integrated with RotorPy's ``Multirotor.step`` (solve_ivp RK45) over each interval.

**The model's (θ, ω) per axis** (what the tracking tables take). RotorPy's state is the attitude
quaternion q (xyzw) and the body rates w. With R = R(q) and b3 = R e3,

    θ_x = atan2(b3_x, b3_z),   θ_y = atan2(b3_y, b3_z)     (so tan θ = horizontal/vertical thrust)
    ḃ3 = R (w × e3) = R (w_y, −w_x, 0)
    θ̇_x = (ḃ3_x b3_z − b3_x ḃ3_z) / (b3_x² + b3_z²)   (and y alike)
    ω_x = θ̇_x + d1 θ_x                                 (the model's θ̇ = −d1 θ + ω, d1 from the artifact)

so ω is *not* a body rate: it is the state of the model's attitude loop that makes θ̇ = −d1 θ + ω hold
exactly along the flown trajectory.

**Collisions** are checked against the map's true boxes (not the TEB-inflated ones), treating the
drone as a point: at every plant step the segment from the previous to the new position is tested
against each box (slab test), so a box crossed between two samples is found. Over a 10 ms step the
chord deviates from the flown arc by at most |a|max dt²/8 ≈ 0.1 mm (|a| ≤ 10 m/s²): far below any
clearance we report. The ground (z ≤ 0) counts as a collision too.

**Wind** comes from RotorPy's wind models (`NoWind`, `ConstantWind`, `SinusoidWind`), evaluated at
the plant's time and position before every step and injected through RotorPy's state dict. (The
Dryden gust model needs torch and is not used.)

The plant state is one flat float vector (`IDX` below) so that `hjreach.rta.ContinuousPlant` can
hold it: time, RotorPy's 16 states + rotor speeds, the previous position (segment test), the command
applied over the last interval (published as ``quad10d/applied_cmd``: the SC compares it with its own
last output to detect a take-over) and the running closest approach to a true box.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hjreach.errors import ConfigError

G = 9.81

# topic names
STATE_TOPIC = "quad10d/state"  # the DM's state, in the artifact's state_axes order
ATTITUDE_TOPIC = "quad10d/attitude"  # (theta_x, theta_y, omega_x, omega_y) in the model's terms
ODOM_TOPIC = "quad10d/odometry"  # (x, v, q xyzw, w body) = 13 numbers, for the SE3 controller
APPLIED_TOPIC = "quad10d/applied_cmd"  # the command the plant held over the last interval
CMD_TOPIC_DEFAULT = "quad10d/attitude_thrust_cmd"

# plant state vector layout
_LAYOUT = (
    ("t", 1),
    ("x", 3),
    ("v", 3),
    ("q", 4),
    ("w", 3),
    ("wind", 3),
    ("rotor", 4),
    ("x_prev", 3),
    ("u", 3),
    ("clear_min", 1),
)
IDX: dict[str, slice] = {}
_k = 0
for _name, _n in _LAYOUT:
    IDX[_name] = slice(_k, _k + _n)
    _k += _n
STATE_SIZE = _k


# ------------------------------------------------------------------------------------------ geometry


@dataclass(frozen=True)
class CityMap:
    """The map the artifact was made for (from its meta): bounds and the true obstacle boxes (m)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    boxes: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]
    names: tuple[str, ...]
    waypoints: tuple[tuple[float, float, float], ...] = ()

    @classmethod
    def from_meta(cls, m: Mapping[str, Any], source: str = "artifact meta 'map'") -> CityMap:
        """Parse the artifact's ``meta["map"]`` (artifacts/maps/city.json format)."""
        try:
            lo = tuple(float(v) for v in m["bounds"]["min"])
            hi = tuple(float(v) for v in m["bounds"]["max"])
            boxes = tuple(
                (tuple(float(v) for v in o["min"]), tuple(float(v) for v in o["max"]))
                for o in m["obstacles"]
            )
            names = tuple(str(o.get("name", f"box{i}")) for i, o in enumerate(m["obstacles"]))
            wps = tuple(tuple(float(v) for v in w) for w in m.get("waypoints", ()))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                "map", f"cannot read bounds/obstacles: {exc}", source=source
            ) from None
        if len(lo) != 3 or len(hi) != 3 or any(len(b[0]) != 3 or len(b[1]) != 3 for b in boxes):
            raise ConfigError("map", "bounds and obstacle corners must be 3D", source=source)
        return cls(lo, hi, boxes, names, wps)

    @property
    def box_lo(self) -> np.ndarray:
        return np.array([b[0] for b in self.boxes], float).reshape(-1, 3)

    @property
    def box_hi(self) -> np.ndarray:
        return np.array([b[1] for b in self.boxes], float).reshape(-1, 3)


def segment_hits_boxes(
    p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Does the segment p0 -> p1 meet each closed box [lo_k, hi_k]? (slab test) -> bool (K,).

    Per axis the segment is inside the slab for t in [t_in, t_out]; it meets the box iff the
    intersection of the three intervals with [0, 1] is non-empty. A zero direction component needs
    p0 inside that slab.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    t_lo = np.zeros(lo.shape[0])
    t_hi = np.ones(lo.shape[0])
    for i in range(3):
        if abs(d[i]) < 1e-15:
            inside = (p0[i] >= lo[:, i]) & (p0[i] <= hi[:, i])
            t_hi = np.where(inside, t_hi, -1.0)
        else:
            a = (lo[:, i] - p0[i]) / d[i]
            b = (hi[:, i] - p0[i]) / d[i]
            t_lo = np.maximum(t_lo, np.minimum(a, b))
            t_hi = np.minimum(t_hi, np.maximum(a, b))
    return t_lo <= t_hi


def clearance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Euclidean distance from point p to the nearest box (0 inside one); +inf with no boxes."""
    if lo.shape[0] == 0:
        return math.inf
    gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return float(np.min(np.sqrt(np.sum(gap * gap, axis=1))))


# ------------------------------------------------------------------------------------------ attitude


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """R from a unit quaternion in RotorPy's order (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method, w >= 0)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def tilt_quaternion(theta_x: float, theta_y: float) -> np.ndarray:
    """Attitude (yaw 0) whose thrust axis b3 ∝ (tan θ_x, tan θ_y, 1)."""
    b3 = np.array([math.tan(theta_x), math.tan(theta_y), 1.0])
    b3 /= np.linalg.norm(b3)
    b2 = np.cross(b3, np.array([1.0, 0.0, 0.0]))
    b2 /= np.linalg.norm(b2)
    b1 = np.cross(b2, b3)
    return quaternion(np.stack([b1, b2, b3], axis=1))


def tilt_angles(q: np.ndarray) -> tuple[float, float]:
    """(θ_x, θ_y) = (atan2(b3_x, b3_z), atan2(b3_y, b3_z)) of the attitude q (xyzw)."""
    b3 = rotation_matrix(q)[:, 2]
    return math.atan2(b3[0], b3[2]), math.atan2(b3[1], b3[2])


def model_attitude(q: np.ndarray, w: np.ndarray, d1: float) -> np.ndarray:
    """(θ_x, θ_y, ω_x, ω_y) of the 10D model from RotorPy's quaternion and body rates (module doc)."""
    R = rotation_matrix(q)
    b3 = R[:, 2]
    b3dot = R @ np.array([w[1], -w[0], 0.0])
    out = []
    for i in (0, 1):
        th = math.atan2(b3[i], b3[2])
        thdot = (b3dot[i] * b3[2] - b3[i] * b3dot[2]) / (b3[i] ** 2 + b3[2] ** 2)
        out.append((th, thdot + d1 * th))
    return np.array([out[0][0], out[1][0], out[0][1], out[1][1]])


def state_vector(
    axes: Sequence[str], p: np.ndarray, v: np.ndarray, att: np.ndarray | None = None
) -> np.ndarray:
    """The DM state in the artifact's `state_axes` order, mapped by name (p_x.., v_x.., and the
    model attitude theta_x, theta_y, omega_x, omega_y of `model_attitude` when given)."""
    src = {"p_x": p[0], "p_y": p[1], "p_z": p[2], "v_x": v[0], "v_y": v[1], "v_z": v[2]}
    if att is not None:
        src.update(theta_x=att[0], theta_y=att[1], omega_x=att[2], omega_y=att[3])
    try:
        return np.array([src[a] for a in axes], float)
    except KeyError as exc:
        raise ConfigError(
            "state_axes",
            f"the plant publishes {sorted(src)}; the artifact asks for {exc.args[0]!r}",
        ) from None


# ------------------------------------------------------------------------------------------ wind


@dataclass(frozen=True)
class Wind:
    """RotorPy wind: ``kind`` "none", "constant" (``vector`` m/s) or "sinusoid" (``vector`` the
    amplitudes, ``frequency`` Hz per axis, ``phase`` rad per axis)."""

    kind: str = "none"
    vector: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency: tuple[float, float, float] = (0.5, 0.5, 0.5)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in ("none", "constant", "sinusoid"):
            raise ConfigError("wind.kind", f"must be none, constant or sinusoid, got {self.kind!r}")

    def make(self) -> Any:
        """The RotorPy wind object (has ``update(t, position) -> (3,)``)."""
        from rotorpy.wind.default_winds import ConstantWind, NoWind, SinusoidWind

        if self.kind == "none":
            return NoWind()
        if self.kind == "constant":
            return ConstantWind(*self.vector)
        return SinusoidWind(
            amplitudes=np.array(self.vector),
            frequencies=np.array(self.frequency),
            phase=np.array(self.phase),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able (a campaign record's "wind")."""
        return {
            "kind": self.kind,
            "vector": list(self.vector),
            "frequency": list(self.frequency),
            "phase": list(self.phase),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> Wind:
        """Inverse of `to_dict`; a missing record or field is the default (no wind)."""
        d = d or {"kind": "none"}
        return cls(
            str(d["kind"]),
            tuple(float(x) for x in d.get("vector", (0.0, 0.0, 0.0))),
            tuple(float(x) for x in d.get("frequency", (0.5, 0.5, 0.5))),
            tuple(float(x) for x in d.get("phase", (0.0, 0.0, 0.0))),
        )

    @property
    def max_speed(self) -> float:
        """Largest wind speed this model produces (m/s)."""
        return 0.0 if self.kind == "none" else float(np.linalg.norm(self.vector))


# ------------------------------------------------------------------------------------------ plant


@dataclass(frozen=True)
class PlantConfig:
    """The RotorPy plant: vehicle, abstraction, model constants for the command mapping, wind."""

    vehicle: str = "crazyflie"
    control_abstraction: str = "cmd_ctatt"
    aero: bool = True
    kT: float = 0.91  # the artifact's thrust gain (kT u_T = specific force)
    d1: float = 8.0  # the artifact's d1 (defines the published omega)
    period: float = 0.01  # plant step (s)
    wind: Wind = field(default_factory=Wind)

    def __post_init__(self) -> None:
        if self.vehicle not in ("hummingbird", "crazyflie"):
            raise ConfigError("vehicle", f"must be hummingbird or crazyflie, got {self.vehicle!r}")
        if self.control_abstraction != "cmd_ctatt":
            raise ConfigError(
                "control_abstraction",
                "the study's command topic is collective thrust + "
                f"attitude: only cmd_ctatt, got {self.control_abstraction!r}",
            )
        if not self.period > 0:
            raise ConfigError("period", f"must be > 0 s, got {self.period}")

    def params(self) -> dict:
        """RotorPy's parameter dict of the vehicle (a copy)."""
        if self.vehicle == "hummingbird":
            from rotorpy.vehicles.hummingbird_params import quad_params
        else:
            from rotorpy.vehicles.crazyflie_params import quad_params
        return dict(quad_params)


class RotorPyPlant:
    """Steps RotorPy's Multirotor with the held command; see the module docstring.

    `initial_state(p0, v0, yaw=0)` builds the flat state; `advance(x, inputs, dt)` is the
    `ContinuousPlant` flow map; `observe(x)` the topics; `collided(x)` the segment test of the
    last step against the true boxes.
    """

    def __init__(
        self,
        cfg: PlantConfig,
        cmap: CityMap,
        state_axes: Sequence[str],
        *,
        cmd_topic: str = CMD_TOPIC_DEFAULT,
    ):
        from rotorpy.vehicles.multirotor import Multirotor

        self.cfg, self.map, self.axes, self.cmd_topic = cfg, cmap, tuple(state_axes), cmd_topic
        self.qp = cfg.params()
        self.mass = float(self.qp["mass"])
        self.hover_speed = math.sqrt(self.mass * G / (4 * self.qp["k_eta"]))
        self._lo, self._hi = cmap.box_lo, cmap.box_hi
        s0 = self._dict(self.initial_state([10.0, 10.0, 2.0]))
        self.vehicle = Multirotor(
            self.qp, initial_state=s0, control_abstraction=cfg.control_abstraction, aero=cfg.aero
        )
        self.wind = cfg.wind.make()
        self.steps = 0

    @property
    def hover_cmd(self) -> np.ndarray:
        """(0, 0, g / kT): level attitude, hover thrust."""
        return np.array([0.0, 0.0, G / self.cfg.kT])

    def initial_state(
        self,
        p0: Sequence[float],
        v0: Sequence[float] = (0.0, 0.0, 0.0),
        attitude: Sequence[float] = (0.0, 0.0),
    ) -> np.ndarray:
        """Flat state at t = 0: position, velocity, tilt (θ_x, θ_y), zero body rates, hover rotors."""
        x = np.zeros(STATE_SIZE)
        x[IDX["x"]] = p0
        x[IDX["v"]] = v0
        x[IDX["q"]] = tilt_quaternion(*attitude)
        x[IDX["rotor"]] = self.hover_speed
        x[IDX["x_prev"]] = p0
        x[IDX["u"]] = [attitude[0], attitude[1], G / self.cfg.kT]
        x[IDX["clear_min"]] = clearance(np.asarray(p0, float), self._lo, self._hi)
        return x

    @staticmethod
    def _dict(x: np.ndarray) -> dict:
        return {
            "x": x[IDX["x"]].copy(),
            "v": x[IDX["v"]].copy(),
            "q": x[IDX["q"]].copy(),
            "w": x[IDX["w"]].copy(),
            "wind": x[IDX["wind"]].copy(),
            "rotor_speeds": x[IDX["rotor"]].copy(),
        }

    def rotorpy_control(self, cmd: np.ndarray, q: np.ndarray) -> dict:
        """The cmd_ctatt dict for a (θ_x, θ_y, u_T) command at the current attitude q."""
        b3z = rotation_matrix(q)[2, 2]
        thrust = self.mass * self.cfg.kT * float(cmd[2]) / max(b3z, 0.2)
        return {"cmd_thrust": thrust, "cmd_q": tilt_quaternion(float(cmd[0]), float(cmd[1]))}

    def advance(self, x: np.ndarray, inputs: Mapping[str, np.ndarray], dt: float) -> np.ndarray:
        """One RotorPy step of length dt with the command held; the ContinuousPlant flow map."""
        cmd = np.asarray(inputs[self.cmd_topic], float)
        s = self._dict(x)
        t = float(x[IDX["t"]][0])
        s["wind"] = np.asarray(self.wind.update(t, s["x"]), float)
        s = self.vehicle.step(s, self.rotorpy_control(cmd, s["q"]), dt)
        self.steps += 1
        y = np.empty(STATE_SIZE)
        y[IDX["t"]] = t + dt
        for k, key in (
            ("x", "x"),
            ("v", "v"),
            ("q", "q"),
            ("w", "w"),
            ("wind", "wind"),
            ("rotor", "rotor_speeds"),
        ):
            y[IDX[k]] = s[key]
        y[IDX["x_prev"]] = x[IDX["x"]]
        y[IDX["u"]] = cmd
        y[IDX["clear_min"]] = min(
            float(x[IDX["clear_min"]][0]), clearance(y[IDX["x"]], self._lo, self._hi)
        )
        return y

    def collided(self, x: np.ndarray) -> bool:
        """The last step's segment meets a true box, or the drone is at or below the ground."""
        p0, p1 = x[IDX["x_prev"]], x[IDX["x"]]
        if min(p0[2], p1[2]) <= self.map.lo[2]:
            return True
        return bool(self._lo.shape[0] and segment_hits_boxes(p0, p1, self._lo, self._hi).any())

    def observe(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Topic values: DM state, model attitude, odometry (for SE3) and the applied command."""
        p, v, q, w = x[IDX["x"]], x[IDX["v"]], x[IDX["q"]], x[IDX["w"]]
        att = model_attitude(q, w, self.cfg.d1)
        return {
            STATE_TOPIC: state_vector(self.axes, p, v, att),
            ATTITUDE_TOPIC: att,
            ODOM_TOPIC: np.concatenate([p, v, q, w]),
            APPLIED_TOPIC: x[IDX["u"]].copy(),
        }

    def continuous_plant(self, x0: np.ndarray, name: str = "rotorpy"):
        """This plant as an `hjreach.rta.ContinuousPlant` (one RotorPy step per event interval;
        the plant's φ_safe is "no collision with a true box", judged after every step)."""
        from hjreach.rta import ContinuousPlant

        return ContinuousPlant(
            x0,
            [self.cmd_topic],
            [STATE_TOPIC, ATTITUDE_TOPIC, ODOM_TOPIC, APPLIED_TOPIC],
            advance=self.advance,
            observe=self.observe,
            phi_safe=lambda s: not self.collided(s),
            substep=self.cfg.period,
            name=name,
        )


def odometry_dict(odom: np.ndarray) -> dict:
    """RotorPy's state dict from the 13-number odometry topic (x, v, q, w)."""
    o = np.asarray(odom, float)
    return {"x": o[0:3], "v": o[3:6], "q": o[6:10], "w": o[10:13]}
