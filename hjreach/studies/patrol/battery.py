"""Battery safety at run time (SOTER §5.2): the charge drained in flight, the battery module's nodes.

**Drain.** The battery artifact's power model (`dynamics.battery.BatteryQuad`, parameters from the
artifact) is the 1 kg quadrotor's: P(T, V_c) with T its collective thrust and V_c the climb rate.
The RotorPy plant is a 30 g Crazyflie, so the drain is the 1 kg vehicle's *at the same specific
thrust and climb rate*: T = m_battery · a_T with a_T = kT u_T / b3_z the specific thrust the plant
applies (`hjreach.studies.quad10d.plant`), V_c the mean vertical speed over the step. The charge is
integrated beside RotorPy's state (`BatteryPlant`):

    ḃ = −f · P(m a_T, V_c) / E

with `Drain.factor` f. The artifact's model is the *bound* on the true drain (its efficiency 0.5
is the low end of figure of merit × motor × ESC), so f ≤ 1 is within the assumptions: nominal
flight uses f = `NOMINAL_DRAIN` (0.85: a vehicle 15 % better than the bound), the "faster drain
than modelled" fault draws f up to 1, and f > 1 is outside the assumptions (its own campaign row).

**Nodes.** The battery module (`rta("battery", ...)`) sits between the planner and the motion
primitives. Its AC forwards the planner's plan; its SC sends a landing plan: a rest-in-PhiSafer
point of the motion artifact at the landing altitude near the drone (`LandingSpots`, `LandingSC`). Its DM reads ``battery/state`` = (b, h), h the altitude (m), on the battery artifact's
axes, with one of `RULES`:

- ``paper``: TTF2D ⇔ b − cost* < T_max(h_max) (set ``ttf2d``), the constant reserve for the
  highest altitude;
- ``altitude``: TTF2D ⇔ b − cost* < T_max(h) (set ``ttf2d_altitude``), the reserve by altitude;

φ_safer b > 0.85 and φ_safe b ≥ T_max(h) for both. The battery module's commands are plans, not
thrust: the thrust the artifact's cost* ranged over is the motion module's, checked by
`check_thrust_bound` when the stack is built.

**Touchdown.** The motion artifact's φ_safe keeps the drone above the ground by its TEB and braking
room, so the landing is flown to a spot at `LandingSpots.z` (1 m: the lowest altitude where PhiSafer
holds at rest on the shipped artifact) and the last metre is the certified final descent: the
charge at touchdown is b at the spot minus T_max(z) (the slowest landing from there, the artifact's
``t_max`` table): `touchdown_charge`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from dynamics.battery import BatteryQuad
from hjreach.errors import ConfigError
from hjreach.studies.patrol.planner import LANDING
from hjreach.studies.quad10d.plant import IDX, rotation_matrix
from hjreach.studies.quad10d.sc import rest_points

BATTERY_TOPIC = "battery/state"
RULES: dict[str, str] = {"paper": "ttf2d", "altitude": "ttf2d_altitude"}
NOMINAL_DRAIN = 0.85
#: `hjreach synth battery --delta 0.1 --resolution coarse --set min_descent_rate=0.25
#: --set landing_accel=0.5`: the reserve of a landing that may be twice as slow as the one flown
#: (0.5 m/s, `hjreach.studies.patrol.motion.FLOWN`), so a landing the motion module's SC interrupts
#: (a take-over near a house while descending) still lands inside it
DEFAULT_BATTERY_ARTIFACT = "battery_patrol.h5"


def power_model(battery_art) -> BatteryQuad:
    """The artifact's vehicle (`BatteryQuad` with the artifact's parameters)."""
    names = {f.name for f in fields(BatteryQuad)} - {"axes", "units"}
    p = battery_art.params
    return BatteryQuad(**{k: float(p[k]) for k in names if k in p})


@dataclass(frozen=True)
class Drain:
    """True power over the artifact's model power (module docstring)."""

    factor: float = NOMINAL_DRAIN

    def __post_init__(self) -> None:
        if not (math.isfinite(self.factor) and self.factor > 0):
            raise ConfigError("drain.factor", f"must be > 0, got {self.factor}")


def check_thrust_bound(model: BatteryQuad, kT: float, cmd_box, battery_art) -> float:
    """The largest 1 kg thrust the motion module's command set can produce (N); refused when it
    exceeds the thrust cost* ranged over (the battery artifact's input set)."""
    th = float(np.max(np.abs(np.r_[cmd_box.lo[:2], cmd_box.hi[:2]])))
    t_max = model.mass * kT * float(cmd_box.hi[2]) * math.sqrt(2 * math.tan(th) ** 2 + 1)
    hi = float(np.max(battery_art.input_set.hi))
    if t_max > hi * (1 + 1e-9):
        raise ConfigError(
            "battery artifact",
            f"the motion commands reach {t_max:.3g} N of 1 kg thrust, above the {hi:.3g} N its "
            "cost* ranged over",
            source=str(battery_art.path),
        )
    return t_max


class BatteryPlant:
    """`RotorPyPlant` plus the charge: state = RotorPy's vector (`IDX`) followed by b."""

    def __init__(self, inner, model: BatteryQuad, drain: Drain, kT: float):
        self.inner, self.model, self.drain, self.kT = inner, model, drain, float(kT)
        self.energy = float(model.energy)

    def initial_state(self, x_inner: np.ndarray, b0: float) -> np.ndarray:
        return np.r_[x_inner, float(b0)]

    def rate(self, x: np.ndarray, y: np.ndarray) -> float:
        """db/dt over the step from x to y (RotorPy vectors): the applied command's thrust."""
        u = y[IDX["u"]]
        b3z = float(rotation_matrix(x[IDX["q"]])[2, 2])
        a_t = self.kT * float(u[2]) / max(b3z, 1e-6)
        vc = 0.5 * (float(x[IDX["v"]][2]) + float(y[IDX["v"]][2]))
        p = float(self.model.power(self.model.mass * max(a_t, 0.0), vc))
        return -self.drain.factor * p / self.energy

    def advance(self, x: np.ndarray, inputs: Mapping[str, np.ndarray], dt: float) -> np.ndarray:
        xi = x[:-1]
        yi = self.inner.advance(xi, inputs, dt)
        return np.r_[yi, float(x[-1]) + self.rate(xi, yi) * dt]

    def collided(self, x: np.ndarray) -> bool:
        return self.inner.collided(x[:-1])

    def observe(self, x: np.ndarray) -> dict[str, np.ndarray]:
        out = self.inner.observe(x[:-1])
        out[BATTERY_TOPIC] = np.array([float(x[-1]), float(x[IDX["x"]][2])])
        return out

    def continuous_plant(self, x0: np.ndarray, name: str = "rotorpy"):
        from hjreach.rta import ContinuousPlant

        base = self.inner.continuous_plant(x0[:-1], name=name)
        return ContinuousPlant(
            x0,
            list(base.subscribes),
            [*base.publishes, BATTERY_TOPIC],
            advance=self.advance,
            observe=self.observe,
            phi_safe=lambda s: not self.collided(s),
            substep=base.substep,
            name=name,
        )


class LandingSpots:
    """Rest-in-PhiSafer points of the motion artifact at altitude ``z`` (lattice in m)."""

    def __init__(self, motion_art, z: float = 1.0, lattice: float = 0.25):
        self.z = float(z)
        self.points = rest_points(motion_art, self.z, lattice)
        if not len(self.points):
            raise ConfigError(
                "landing altitude",
                f"PhiSafer holds nowhere at rest at z = {z} m",
                source=str(motion_art.path),
            )

    def nearest(self, p: np.ndarray) -> np.ndarray:
        d = np.sum((self.points[:, :2] - np.asarray(p, float)[None, :2]) ** 2, axis=1)
        return self.points[int(np.argmin(d))]


def touchdown_charge(battery_art, b: float, z: float) -> float:
    """b minus the artifact's T_max at altitude z (the slowest landing's charge from there)."""
    t = battery_art.tables["t_max"]
    g = t.grid
    hs = np.linspace(g.lo[0], g.hi[0], g.shape[0])
    return float(b - np.interp(z, hs, np.asarray(t.values, float).ravel()))


class ForwardPlan:
    """The battery AC: forwards the planner's plan."""

    def __init__(self, plan_topic: str, out_topic: str):
        self.plan_topic, self.out_topic = plan_topic, out_topic

    def step(self, st: Any, inputs: Mapping[str, np.ndarray]) -> tuple[Any, dict]:
        return st, {self.out_topic: np.asarray(inputs[self.plan_topic], float)}


class LandingSC:
    """The battery SC: a landing plan at a spot near the drone (module docstring). A node cannot
    read its own output topic, so it cannot tell when its plan is applied; it keeps its spot while
    the drone is within ``keep`` metres of it horizontally and re-picks the nearest one otherwise,
    so the plan is fixed during a landing and at a take-over lands the drone within ``keep`` m."""

    def __init__(
        self,
        spots: LandingSpots,
        ip: list[int],
        *,
        state_topic: str,
        out_topic: str,
        keep: float = 1.5,
    ):
        self.spots, self.ip, self.keep = spots, ip, float(keep)
        self.state_topic, self.out_topic = state_topic, out_topic

    def init(self) -> dict:
        return {"spot": None}

    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        p = np.asarray(inputs[self.state_topic], float)[self.ip]
        spot = st["spot"]
        if spot is None or np.linalg.norm(p[:2] - np.asarray(spot)[:2]) > self.keep:
            spot = self.spots.nearest(p)
        return {"spot": spot}, {self.out_topic: np.r_[spot, LANDING]}
