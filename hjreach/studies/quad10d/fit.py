"""Fit the 10D model's attitude loop and thrust gain to RotorPy, and size its disturbance bound.

The model per horizontal axis (dynamics/quad10d.py) is

    θ̇ = −d1 θ + ω,   ω̇ = −d0 θ + n0 u      ⇔   θ̈ + d1 θ̇ + d0 θ = n0 u,
    v̇ = g tan θ (+ d_v),                          v̇_z = kT u_T − g (+ d_v)

**Attitude fit.** From hover, the plant (`plant.RotorPyPlant`, cmd_ctatt) is given tilt steps u on
the x axis (held `hold` seconds, then back to 0), one run per amplitude; θ_x(t) is recorded at the
plant rate. (n0, d0, d1) minimize the sum of squared errors between RotorPy's θ_x(t) and the model's
exact zero-order-hold response from θ = ω = 0 (output error, `scipy.optimize.least_squares`, the
discrete model by the matrix exponential). Only θ is compared: ω is a model state.

**Thrust fit.** At level attitude the plant is given thrust steps u_T (±5 %, ±10 % around hover);
kT = least squares of (v̇_z + g) on u_T over all samples (v̇_z by central differences).

**Disturbance bound** on v̇ (m/s²), the model's d_v, from two residuals measured on the plant:

- attitude-model residual: g |tan θ_rotorpy − tan θ_model| over the fit runs (the fitted model's θ
  error seen as an acceleration error);
- translational residual: |v̇ − kT u_T tan θ| per horizontal axis (|v̇_z − (kT u_T − g)| vertically)
  with the *measured* θ, during open-loop tilt doublets that reach about the speed limit, in each
  wind case: drag, rotor drag, induced inflow and wind.

d_v = max attitude residual + max translational residual over the winds flown (a sum of sup bounds,
conservative). The position-rate disturbance d_x is 0 on RotorPy (the velocity is exact).

Run ``python -m hjreach.studies.quad10d.fit`` to print the table (the parameters of a future
``hjreach synth quad10d --preset rotorpy``).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from hjreach.studies.quad10d.plant import (
    CMD_TOPIC_DEFAULT,
    IDX,
    CityMap,
    PlantConfig,
    RotorPyPlant,
    Wind,
    tilt_angles,
)

G = 9.81
#: open map for the fit runs (no boxes: nothing to hit)
_OPEN = CityMap((-1e3, -1e3, -1e3), (1e3, 1e3, 1e3), (), ())
_AXES = ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z")


@dataclass(frozen=True)
class FitResult:
    """Fitted parameters, their residuals and the disturbance sizing (SI units)."""

    vehicle: str
    n0: float
    d0: float
    d1: float
    kT: float
    theta_rms_rad: float
    theta_max_rad: float
    kT_residual_rms: float
    d_v_attitude: float
    d_v_translational: dict
    d_v: float
    poles: tuple
    amplitudes_deg: tuple
    winds: dict

    def table(self) -> str:
        """The printed summary."""
        rows = [
            ("vehicle / abstraction", f"{self.vehicle} / cmd_ctatt"),
            ("n0 (1/s^2)", f"{self.n0:.2f}"),
            ("d0 (1/s^2)", f"{self.d0:.2f}"),
            ("d1 (1/s)", f"{self.d1:.2f}"),
            ("attitude poles (1/s)", ", ".join(f"{p:.2f}" for p in self.poles)),
            ("DC gain n0/d0", f"{self.n0 / self.d0:.3f}"),
            (
                "theta residual rms / max (deg)",
                f"{math.degrees(self.theta_rms_rad):.3f} / {math.degrees(self.theta_max_rad):.3f}",
            ),
            ("kT", f"{self.kT:.4f} (rms residual {self.kT_residual_rms:.4f} m/s^2)"),
            ("d_v from attitude residual (m/s^2)", f"{self.d_v_attitude:.3f}"),
        ]
        for k, v in self.d_v_translational.items():
            rows.append((f"d_v translational, wind {k} (m/s^2)", f"{v:.3f}"))
        rows.append(("d_v bound (m/s^2)", f"{self.d_v:.3f}"))
        w = max(len(r[0]) for r in rows)
        return "\n".join(f"{a:<{w}}  {b}" for a, b in rows)


def _run(plant: RotorPyPlant, cmds: np.ndarray, dt: float) -> np.ndarray:
    """Open-loop run from hover at the origin; returns the plant states (N + 1, STATE_SIZE)."""
    x = plant.initial_state([0.0, 0.0, 100.0])
    xs = [x]
    for u in cmds:
        x = plant.advance(x, {CMD_TOPIC_DEFAULT: u}, dt)
        xs.append(x)
    return np.array(xs)


def model_step_response(n0: float, d0: float, d1: float, u: np.ndarray, dt: float) -> np.ndarray:
    """θ(t_k), k = 0..N, of the model under the zero-order-hold input sequence u (N,), from rest."""
    from scipy.linalg import expm

    A = np.array([[-d1, 1.0], [-d0, 0.0]])
    B = np.array([[0.0], [n0]])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2:] = A * dt, B * dt
    E = expm(M)
    Ad, Bd = E[:2, :2], E[:2, 2]
    s = np.zeros(2)
    out = [0.0]
    for uk in u:
        s = Ad @ s + Bd * uk
        out.append(s[0])
    return np.array(out)


def attitude_runs(plant: RotorPyPlant, amplitudes_deg, hold: float, rest: float, dt: float):
    """(u sequences, measured θ_x sequences) of the tilt-step experiments."""
    us, ths = [], []
    n_on, n_off = round(hold / dt), round(rest / dt)
    hover = G / plant.cfg.kT
    for a in amplitudes_deg:
        u = np.concatenate([np.full(n_on, math.radians(a)), np.zeros(n_off)])
        cmds = np.stack([u, np.zeros_like(u), np.full_like(u, hover)], axis=1)
        xs = _run(plant, cmds, dt)
        th = np.array([tilt_angles(x[IDX["q"]])[0] for x in xs])
        us.append(u)
        ths.append(th)
    return us, ths


def fit_attitude(us, ths, dt: float, x0=(10.0, 10.0, 8.0)):
    """Least-squares (n0, d0, d1) and the θ residuals of the fitted model."""
    from scipy.optimize import least_squares

    def resid(p):
        return np.concatenate([model_step_response(*p, u, dt) - th for u, th in zip(us, ths)])

    sol = least_squares(resid, np.array(x0, float), bounds=([1e-3] * 3, [1e5] * 3), x_scale="jac")
    r = resid(sol.x)
    return tuple(float(v) for v in sol.x), r


def fit_thrust(plant: RotorPyPlant, dt: float, hold: float = 0.5) -> tuple[float, float]:
    """kT = LS of (v̇_z + g) on u_T over level thrust steps; returns (kT, rms residual)."""
    hover = G / plant.cfg.kT
    A, b = [], []
    for f in (0.9, 0.95, 1.05, 1.1):
        n = round(hold / dt)
        cmds = np.tile([0.0, 0.0, f * hover], (n, 1))
        xs = _run(plant, cmds, dt)
        vz = xs[:, IDX["v"]][:, 2]
        acc = (vz[2:] - vz[:-2]) / (2 * dt)
        A.append(np.full(acc.shape, f * hover))
        b.append(acc + G)
    A, b = np.concatenate(A), np.concatenate(b)
    kT = float(A @ b / (A @ A))
    return kT, float(np.sqrt(np.mean((b - kT * A) ** 2)))


def translational_residual(
    plant: RotorPyPlant,
    kT: float,
    dt: float,
    amp_deg: float = 10.0,
    period: float = 2.4,
    cycles: int = 2,
) -> float:
    """max over samples and axes of |v̇ − kT u_T tan θ| (horizontal), |v̇_z − (kT u_T − g)| (vertical),
    measured θ, under open-loop square-wave tilt doublets on both axes (speeds to about 2 m/s)."""
    n = round(period / dt)
    k = np.arange(n * cycles)
    sq = np.where((k % n) < n // 4, 1.0, np.where((k % n) < 3 * n // 4, -1.0, 1.0))
    sq[(k % n) >= 3 * n // 4] = 0.0  # +, -, 0 quarter-half-quarter: returns to rest speed
    a = math.radians(amp_deg)
    hover = G / plant.cfg.kT
    cmds = np.stack([a * sq, -a * sq, np.full(sq.shape, hover)], axis=1)
    xs = _run(plant, cmds, dt)
    v = xs[:, IDX["v"]]
    acc = (v[2:] - v[:-2]) / (2 * dt)
    mid = xs[1:-1]
    worst = 0.0
    for j, x in enumerate(mid):
        thx, thy = tilt_angles(x[IDX["q"]])
        uT = x[IDX["u"]][2]  # the command held over the step ending at this sample
        model = np.array([kT * uT * math.tan(thx), kT * uT * math.tan(thy), kT * uT - G])
        worst = max(worst, float(np.max(np.abs(acc[j] - model))))
    return worst


#: The winds the disturbance bound is sized for: the campaign's "wind" faults stay within them
#: (speed up to WIND_BOUND m/s, constant or sinusoid); its "wind_beyond" row flies outside them.
WIND_BOUND = 1.0
WINDS = {
    "none": Wind(),
    f"constant {WIND_BOUND:g} m/s x": Wind("constant", (WIND_BOUND, 0.0, 0.0)),
    f"constant {WIND_BOUND:g} m/s diagonal": Wind(
        "constant", (WIND_BOUND / math.sqrt(2), WIND_BOUND / math.sqrt(2), 0.0)
    ),
    f"sinusoid {WIND_BOUND:g} m/s 0.5 Hz": Wind(
        "sinusoid", (WIND_BOUND, WIND_BOUND, 0.0), (0.5, 0.5, 0.5)
    ),
    f"sinusoid {WIND_BOUND:g} m/s 2 Hz": Wind(
        "sinusoid", (WIND_BOUND, WIND_BOUND, 0.0), (2.0, 2.0, 2.0)
    ),
}


def fit(
    vehicle: str = "crazyflie",
    *,
    amplitudes_deg=(2.5, 5.0, 10.0, -10.0),
    hold: float = 1.0,
    rest: float = 0.5,
    dt: float = 0.01,
    winds: dict | None = None,
    kT_nominal: float = 0.91,
    d1_publish: float = 8.0,
) -> FitResult:
    """Run the experiments and the fits (module docstring)."""
    winds = WINDS if winds is None else winds
    plant = RotorPyPlant(
        PlantConfig(vehicle=vehicle, kT=kT_nominal, d1=d1_publish, period=dt), _OPEN, _AXES
    )
    us, ths = attitude_runs(plant, amplitudes_deg, hold, rest, dt)
    (n0, d0, d1), r = fit_attitude(us, ths, dt)
    att_dv = 0.0
    for u, th in zip(us, ths):
        m = model_step_response(n0, d0, d1, u, dt)
        att_dv = max(att_dv, float(np.max(G * np.abs(np.tan(th) - np.tan(m)))))
    kT, kT_rms = fit_thrust(plant, dt)
    trans = {}
    for name, w in winds.items():
        p = RotorPyPlant(
            PlantConfig(vehicle=vehicle, kT=kT_nominal, d1=d1_publish, period=dt, wind=w),
            _OPEN,
            _AXES,
        )
        trans[name] = translational_residual(p, kT, dt)
    poles = tuple(float(v) for v in np.sort(np.roots([1.0, d1, d0]).real))
    return FitResult(
        vehicle,
        n0,
        d0,
        d1,
        kT,
        float(np.sqrt(np.mean(r**2))),
        float(np.max(np.abs(r))),
        kT_rms,
        att_dv,
        trans,
        att_dv + max(trans.values()),
        poles,
        tuple(amplitudes_deg),
        {k: asdict(v) for k, v in winds.items()},
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicle", default="crazyflie", choices=("hummingbird", "crazyflie"))
    ap.add_argument("--json", help="also write the result as JSON to this file")
    a = ap.parse_args(argv)
    res = fit(a.vehicle)
    print(res.table())
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(asdict(res), fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
