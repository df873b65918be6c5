"""Battery model for SOTER §5.2: charge b and altitude h of a ~1 kg quadrotor, momentum-theory power.

Rotor power from actuator-disk momentum theory (e.g. Leishman, *Principles of Helicopter
Aerodynamics*, ch. 2): a rotor system of total disk area A producing thrust T in hover induces
v_h = sqrt(T / (2ρA)) and absorbs the ideal power T·v_h = T^{3/2} / sqrt(2ρA). In axial climb at
rate V_c ≥ 0 the ideal power is T·(V_c/2 + sqrt(V_c²/4 + v_h²)). Electrical power divides by the
drive efficiency η (figure of merit × motor × ESC) and adds the avionics' constant draw:

    P(T, V_c) = T·(V_c/2 + sqrt(V_c²/4 + T/(2ρA))) / η + P_avionics          [W]
    ḃ = -P / E                                                                 [1/s]

with E the usable battery energy [J] and b ∈ [0, 1] the charge fraction. In descent (V_c < 0)
momentum theory does not hold (vortex-ring state) and descent lowers the induced power in
practice; the model *drops* that benefit and uses the hover expression P(T, 0), which can only
overestimate the energy of a landing (the conservative side for "charge needed to land").

Landing contract of the safe controller (a certified vertical landing, SOTER's N_sc):
thrust within [landing_thrust_min, landing_thrust_max]·m·g changing at most landing_thrust_rate·m·g
per second, descent speed at most
`max_descent_rate` (stays below 0.5·v_h ≈ 2.2 m/s, away from the vortex-ring state), touchdown at
most `touchdown_speed`, and the descent never slower than the ramp min(min_descent_rate,
landing_accel·t) — the *slowest admissible landing* accelerates at landing_accel to
min_descent_rate and keeps it to the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hjreach.errors import ConfigError


@dataclass(frozen=True)
class BatteryQuad:
    """Charge and altitude of a 1 kg quadrotor (F450-class frame, 10-inch props, 3S 3000 mAh LiPo).

    ## State
    | index | name | unit | bounds |
    |-------|------|------|--------|
    | 0     | b    | 1 (charge fraction) | [0, 1] |
    | 1     | h    | m (altitude)        | [0, h_max] |

    ## Inputs
    The AC's thrust T ∈ [0, thrust_to_weight·m·g] and climb rate up to `max_climb_rate` (what
    cost* ranges over); the SC's landing (contract in the module docstring).

    ## Parameters (defaults, and what they are typical of)
    | name | default | note |
    |------|---------|------|
    | mass | 1.0 kg | F450-class quad with a 3S pack |
    | rotor_diameter | 0.254 m | 10-inch propellers |
    | n_rotors | 4 | disk area A = 4·π·0.127² = 0.203 m² |
    | air_density | 1.225 kg/m³ | ISA sea level |
    | efficiency | 0.5 | η = figure of merit (~0.65) × motor (~0.8) × ESC (~0.95) |
    | avionics_power | 5 W | flight controller, radio, companion board |
    | capacity_wh | 33.3 Wh | 3S (11.1 V) 3000 mAh LiPo, E = 119.9 kJ |
    | thrust_to_weight | 2.0 | T_hi = 2 m g, typical of such frames |
    | max_climb_rate | 3.0 m/s | a typical autopilot climb limit (PX4's MPC_Z_VEL_MAX_UP defaults to 3 m/s) |
    | max_descent_rate | 2.0 m/s | below 0.5 v_h (vortex-ring state) |
    | min_descent_rate | 0.5 m/s | the slowest admissible landing |
    | landing_accel | 1.0 m/s² | ramp to the minimum descent rate |
    | landing_thrust_min/max | 0.7 / 1.3 | SC thrust band during landing, × m g |
    | landing_thrust_rate | 5.0 /s | thrust slew limit during landing, × m g per second (motor and
      attitude-loop bandwidth: the full band in 0.12 s) |
    | touchdown_speed | 0.5 m/s | |
    With these numbers hover draws P(mg, 0) = 43.6/0.5 + 5 = 92 W: 21.7 min of hover on a full
    pack, in line with this class of vehicle (15-25 min).
    """

    mass: float = 1.0
    rotor_diameter: float = 0.254
    n_rotors: float = 4.0
    air_density: float = 1.225
    efficiency: float = 0.5
    avionics_power: float = 5.0
    capacity_wh: float = 33.3
    thrust_to_weight: float = 2.0
    max_climb_rate: float = 3.0
    max_descent_rate: float = 2.0
    min_descent_rate: float = 0.5
    landing_accel: float = 1.0
    landing_thrust_min: float = 0.7
    landing_thrust_max: float = 1.3
    landing_thrust_rate: float = 5.0
    touchdown_speed: float = 0.5
    g: float = 9.81

    axes: tuple[str, ...] = ("b", "h")
    units: tuple[str, ...] = ("1", "m")

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if (
                isinstance(v, (int, float))
                and not isinstance(v, bool)
                and (not math.isfinite(v) or v < 0 or (v == 0 and f.name != "avionics_power"))
            ):
                raise ConfigError(
                    f"battery.{f.name}", f"must be finite and > 0 (avionics_power >= 0), got {v}"
                )
        if self.efficiency > 1:
            raise ConfigError("battery.efficiency", f"must be in (0, 1], got {self.efficiency}")
        if not self.landing_thrust_min < 1 < self.landing_thrust_max <= self.thrust_to_weight:
            raise ConfigError(
                "battery.landing_thrust_min/max",
                f"need landing_thrust_min < 1 < landing_thrust_max <= thrust_to_weight, got "
                f"{self.landing_thrust_min}, {self.landing_thrust_max}, {self.thrust_to_weight}",
            )
        if self.landing_accel > (1 - self.landing_thrust_min) * self.g:
            raise ConfigError(
                "battery.landing_accel",
                f"the ramp needs downward acceleration {self.landing_accel} m/s², more than the "
                f"thrust band allows ({(1 - self.landing_thrust_min) * self.g:.3g} m/s²)",
            )
        if not self.min_descent_rate <= self.max_descent_rate:
            raise ConfigError(
                "battery.min_descent_rate",
                f"must be <= max_descent_rate {self.max_descent_rate}, got {self.min_descent_rate}",
            )
        if self.touchdown_speed < self.min_descent_rate:
            raise ConfigError(
                "battery.touchdown_speed",
                f"must be >= min_descent_rate {self.min_descent_rate} (else no admissible landing "
                f"touches down), got {self.touchdown_speed}",
            )

    # --------------------------------------------------------------------------------- physics
    @property
    def disk_area(self) -> float:
        """Total rotor disk area A [m²]."""
        return self.n_rotors * math.pi * (self.rotor_diameter / 2) ** 2

    @property
    def energy(self) -> float:
        """Usable battery energy E [J]."""
        return self.capacity_wh * 3600.0

    @property
    def weight(self) -> float:
        return self.mass * self.g

    @property
    def max_thrust(self) -> float:
        return self.thrust_to_weight * self.weight

    def hover_induced_velocity(self, thrust: Any) -> np.ndarray:
        """v_h = sqrt(T / (2ρA)) [m/s]."""
        return np.sqrt(np.asarray(thrust, dtype=float) / (2 * self.air_density * self.disk_area))

    def power(self, thrust: Any, climb_rate: Any = 0.0) -> np.ndarray:
        """Electrical power P(T, V_c) [W] (module docstring); descent (V_c < 0) uses V_c = 0."""
        T = np.asarray(thrust, dtype=float)
        vc = np.maximum(np.asarray(climb_rate, dtype=float), 0.0)
        vh2 = T / (2 * self.air_density * self.disk_area)
        ideal = T * (vc / 2 + np.sqrt(vc**2 / 4 + vh2))
        return ideal / self.efficiency + self.avionics_power

    def cost(self, thrust: Any, duration: Any, climb_rate: Any = 0.0) -> np.ndarray:
        """cost(u, t): charge fraction used holding u = (T, V_c) for `duration` seconds: P·t/E."""
        return self.power(thrust, climb_rate) * np.asarray(duration, dtype=float) / self.energy

    def max_power(self) -> float:
        """max over the AC's inputs of P: full thrust at the maximum climb rate (P increases in both)."""
        return float(self.power(self.max_thrust, self.max_climb_rate))

    def slowest_landing_time(self, h: Any) -> np.ndarray:
        """Duration of the slowest admissible landing from rest at altitude h [s]:
        ramp at landing_accel to min_descent_rate, then constant rate: h/V + V/(2a) (h ≥ V²/(2a));
        sqrt(2h/a) for lower altitudes (the ground comes during the ramp)."""
        h = np.maximum(np.asarray(h, dtype=float), 0.0)
        V, a = self.min_descent_rate, self.landing_accel
        return np.where(h >= V * V / (2 * a), h / V + V / (2 * a), np.sqrt(2 * h / a))

    def constant_rate_landing_charge(self, h: Any) -> np.ndarray:
        """Charge for the slowest admissible landing flown as the nominal profile (closed form):
        thrust m(g - a) during the ramp, m g at constant rate. A lower bound on T_max(h)."""
        h = np.maximum(np.asarray(h, dtype=float), 0.0)
        V, a = self.min_descent_rate, self.landing_accel
        t_ramp = np.minimum(V / a, np.sqrt(2 * h / a))
        t_total = self.slowest_landing_time(h)
        e = self.power(self.mass * (self.g - a)) * t_ramp + self.power(self.weight) * (
            t_total - t_ramp
        )
        return e / self.energy

    def landing_charge_upper_bound(self, h: Any) -> np.ndarray:
        """A closed-form bound on the charge of *any* admissible landing from rest at altitude h.

        Any admissible landing ends by the slowest landing's time t_land(h) (its descent is never
        slower than the ramp), and its mean thrust is at most m g (∫T dt = m(g t_f + w(t_f)) with
        w(t_f) ≤ 0). P is convex in T, so over thrusts in [T_lo, T_hi] with mean ≤ m g the mean power
        is at most the chord value λ P(T_hi) + (1 - λ) P(T_lo), λ = (m g - T_lo)/(T_hi - T_lo).
        """
        lo = self.landing_thrust_min * self.weight
        hi = self.landing_thrust_max * self.weight
        lam = (self.weight - lo) / (hi - lo)
        chord = lam * self.power(hi) + (1 - lam) * self.power(lo)
        return chord * self.slowest_landing_time(h) / self.energy


def from_params(params: dict[str, Any]) -> BatteryQuad:
    """A BatteryQuad from a dict of field overrides (unknown names raise ConfigError)."""
    names = {f.name for f in fields(BatteryQuad) if f.name not in ("axes", "units")}
    unknown = sorted(set(params) - names)
    if unknown:
        raise ConfigError(
            f"battery parameter {unknown[0]!r}",
            f"unknown; valid parameters: {', '.join(sorted(names))}",
        )
    return BatteryQuad(**{k: float(v) for k, v in params.items()})
