"""Battery pipeline (SOTER §5.2): cost*, T_max(h) by optimal control, TTF2D, φ_safer, φ_safe.

    hjreach synth battery --delta 0.1 [--resolution coarse|default|fine] [--set h_max=6 ...]

Model: `dynamics.battery.BatteryQuad` (momentum-theory power, ḃ = -P/E). The pipeline computes

- **cost(u, t)** = P(u)·t/E and **cost*** = max_u cost(u, 2Δ) = P(T_hi, V_climb,max)·2Δ/E: P grows
  with thrust and climb rate, so the maximum is at full thrust and the fastest climb (closed form).
- **T_max(h)**, the charge to land from altitude h along the slowest admissible landing with the SC
  in control: the optimal-control problem

      maximise ∫ P(T) dt / E   over thrust T(t) and the landing time t_f
      s.t. ḣ = w, ẇ = T/m - g, h(0) = h, w(0) = 0, h(t_f) = 0, |w(t_f)| ≤ touchdown_speed,
           -w(t) ≥ min(min_descent_rate, landing_accel·t)   (never slower than the slowest landing)
           -w(t) ≤ max_descent_rate, T ∈ [T_lo, T_hi], |dT/dt| ≤ landing_thrust_rate·m·g

  solved with casadi's Opti + ipopt (direct multiple shooting, N intervals, exact integration of
  piecewise-constant thrust), started from the nominal slowest landing and from oscillating thrust
  profiles, keeping the best. It is checked against two closed forms: the nominal slowest landing
  (a lower bound; ipopt lands on it: the slew limit makes thrust oscillations cost more descent
  time than their convexity gains) and the chord bound that holds for every admissible landing
  (`BatteryQuad.landing_charge_upper_bound`). T_max is stored per altitude node (table `t_max`) and
  at h_max (scalar `T_max`, the paper's constant). With ``--set landing_delay=D`` (s, default 0)
  both TTF2D thresholds also keep D seconds at P_max in hand (`delay_charge`, scalar
  ``delay_charge``): the wait a composed stack's motion module may impose before it flies the
  landing (hjreach.studies.patrol). φ_safe stays b ≥ T_max(h), so a wait of up to D seconds after
  the take-over is paid from the band between TTF2D and φ_safe.
- **TTF2D** (paper's rule) b - cost* < T_max(h_max), stored as a 1-D table V(b) = b over b with the
  set {b ≤ cost* + T_max} (FORMAT.md); **φ_safer** = {b > safer_level}; **φ_safe** = {b ≥ T_max(h)}
  (the SC-invariant set: charge enough to land from here; landing ends the mission, so P2b does
  not apply), a 2-D table over (b, h). P3 holds iff safer_level - cost* (- the delay charge) > T_max(h_max).
- **Beyond the paper**: the altitude-dependent rule b - cost* < T_max(h) (table
  `v_2delta_altitude`, set `ttf2d_altitude`), and an HJ value over (b, h) from `hjreach.solver.solvers`
  (table `hj_reserve`, set `phi_safe_hj`): the reach-avoid game "the SC's descent rate, chosen
  adversarially within its contract, empties the battery before touchdown", whose zero level is
  the altitude-dependent reserve. `hjreach info` shows both reserves by altitude beside the paper's
  constant.

Times are in seconds here (Δ, periods). State axes: (b [fraction], h [m]).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.battery import BatteryQuad
from hjreach.errors import ConfigError
from synth._params import merge_params
from synth.checks import CheckResult
from synth.pipeline import Param, PipelineSpec, validate_run
from synth.pipeline import synthesize as pipeline_synthesize

MODEL = "battery"

#: Altitude nodes for T_max(h) (0 .. h_max, plus one node below ground) and OCP intervals at h_max
#: (fewer at lower altitudes, in proportion to the landing time, at least 40). The HJ grid is
#: hj_nb charge nodes × (2 n_h - 1) altitude nodes over [0, h_max] (+ 2 below and above): its
#: error is first order in the altitude spacing (measured: 1.1e-4 charge at dh = 0.25 m, 2.2e-4 at
#: 0.5 m, against the quasi-steady closed form P(mg)·h/(E·min_descent_rate)).
#: Measured (`hjreach synth battery --delta 0.1 --resolution R`, shared 2-core machine, load ~5):
#: coarse 8.5 s (T_max(6 m) = 0.009390), default 17.8 s (0.009375), fine 63 s (0.0093686); the
#: closed-form nominal landing is 0.0093679 and the chord bound 0.0097245; HJ solve 2.7 / 2.6 / 6.0 s.
PRESETS: dict[str, dict[str, int]] = {
    "coarse": {"n_h": 13, "ocp_intervals": 60, "hj_nb": 161},
    "default": {"n_h": 25, "ocp_intervals": 120, "hj_nb": 321},
    "fine": {"n_h": 61, "ocp_intervals": 240, "hj_nb": 641},
}

_MODEL_FIELDS = tuple(f.name for f in fields(BatteryQuad) if f.name not in ("axes", "units"))

#: Every overridable parameter: the vehicle (dynamics/battery.py) plus the mission's.
DEFAULT_PARAMS: dict[str, Any] = {
    **{name: float(getattr(BatteryQuad(), name)) for name in _MODEL_FIELDS},
    "h_max": 6.0,  # m: the highest altitude the mission flies (the workspace's ceiling)
    "safer_level": 0.85,  # φ_safer = {b > safer_level} (SOTER: 85%; the public SOTER code: 90%)
    # s: time the landing may wait before its descent starts (a composed stack's motion module
    # finishing an SC episode first), paid at the power cost* is computed for (`delay_charge`)
    "landing_delay": 0.0,
    "solve_hj": 1,  # 1: also solve the HJ reserve table with hjreach.solver.solvers (0: skip)
}

_UNITS: dict[str, tuple[str, str]] = {
    "mass": ("kg", "vehicle mass"),
    "rotor_diameter": ("m", "rotor diameter (momentum-theory power)"),
    "n_rotors": ("1", "number of rotors"),
    "air_density": ("kg/m^3", "air density"),
    "efficiency": ("1", "electrical-to-induced power efficiency"),
    "avionics_power": ("W", "constant electrical load besides the rotors"),
    "capacity_wh": ("Wh", "usable battery capacity (charge b = 1)"),
    "thrust_to_weight": ("1", "maximum thrust over weight"),
    "max_climb_rate": ("m/s", "fastest climb the AC may command"),
    "max_descent_rate": ("m/s", "fastest descent"),
    "min_descent_rate": ("m/s", "slowest descent the landing may use"),
    "landing_accel": ("m/s^2", "acceleration bound of the landing manoeuvre"),
    "landing_thrust_min": ("1 (x mg)", "lowest thrust of the landing"),
    "landing_thrust_max": ("1 (x mg)", "highest thrust of the landing"),
    "landing_thrust_rate": ("1/s", "thrust slew rate of the landing (x mg per second)"),
    "touchdown_speed": ("m/s", "vertical speed allowed at touchdown"),
    "g": ("m/s^2", "gravity"),
    "h_max": ("m", "highest altitude the mission flies"),
    "safer_level": ("1 (charge)", "phi_safer = {b > safer_level}"),
    "landing_delay": ("s", "wait before the landing's descent, paid at P_max (composed stacks)"),
    "solve_hj": ("flag", "1: also solve the HJ reserve table over (b, h); 0: skip"),
}

SPEC = PipelineSpec(
    name=MODEL,
    title="battery reserve for landing (SOTER 5.2)",
    time_unit="s",
    delta_range=(0.01, 10.0),
    delta_reason="landing from h_max = 6 m takes about 12 s at the slowest descent (0.5 m/s); a DM that "
    "decides less often than that cannot keep the landing reserve meaningful, and below 0.01 s it is "
    "faster than the controllers it switches",
    default_period=0.01,
    params={k: Param(v, *_UNITS[k]) for k, v in DEFAULT_PARAMS.items()},
    presets={
        "coarse": "tests (about 10 s)",
        "default": "about 20 s on 2 cores",
        "fine": "about 1 min",
    },
    # measured on the coarse default artifact: phi_safe 95 %, PhiSafer 19 % of phi_safe
    min_phi_safe_share=0.5,
    min_phi_safer_share=0.05,
    levers={
        "phi_safe": "the landing reserve T_max(h) (vehicle power model, h_max)",
        "phi_safer": "--set safer_level (PhiSafer = {b > safer_level})",
    },
)

B_LO, B_HI = -0.05, 1.05  # charge axis of the tables (a little beyond [0, 1]: sensor noise)


def resolve_params(params: Mapping[str, Any] | None) -> dict[str, Any]:
    out = merge_params(MODEL, DEFAULT_PARAMS, params)
    if not out["h_max"] > 0:
        raise ConfigError("battery parameter 'h_max'", f"must be > 0, got {out['h_max']}")
    if not 0 < out["safer_level"] < 1:
        raise ConfigError(
            "battery parameter 'safer_level'", f"must be in (0, 1), got {out['safer_level']}"
        )
    model_of(out)  # validates the vehicle
    return out


def model_of(params: Mapping[str, Any]) -> BatteryQuad:
    return BatteryQuad(**{k: float(params[k]) for k in _MODEL_FIELDS if k in params})


def _seconds(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ConfigError(name, f"must be a finite number of seconds > 0, got {value!r}")
    return v


# ---------------------------------------------------------------------------------------------
# cost* and the landing OCP
# ---------------------------------------------------------------------------------------------


def cost_star(model: BatteryQuad, delta: float) -> float:
    """max_u cost(u, 2Δ) = P(T_hi, V_climb,max)·2Δ/E (P is increasing in thrust and climb rate)."""
    return float(model.cost(model.max_thrust, 2 * delta, model.max_climb_rate))


@dataclass(frozen=True)
class Landing:
    """One OCP solution: charge used, landing time, thrust profile, ipopt status."""

    charge: float
    duration: float
    thrust: np.ndarray
    status: str


def landing_ocp(
    model: BatteryQuad,
    h0: float,
    intervals: int,
    *,
    starts: tuple[str, ...] = ("nominal", "oscillate:0.5", "oscillate:2.0"),
) -> Landing:
    """max ∫P(T)dt/E over admissible landings from rest at altitude h0 (module docstring)."""
    import casadi as ca

    if h0 <= 0:
        return Landing(0.0, 0.0, np.zeros(0), "on the ground")
    m, g = model.mass, model.g
    V, a = model.min_descent_rate, model.landing_accel
    lo, hi = model.landing_thrust_min * m * g, model.landing_thrust_max * m * g
    rate = model.landing_thrust_rate * m * g
    rho2A = 2 * model.air_density * model.disk_area
    N = int(intervals)
    t_land = float(model.slowest_landing_time(h0))
    best: Landing | None = None
    for start in starts:
        opti = ca.Opti()
        tf = opti.variable()
        T = opti.variable(N)
        h = opti.variable(N + 1)
        w = opti.variable(N + 1)
        dt = tf / N
        opti.subject_to([h[0] == h0, w[0] == 0, h[N] == 0, tf >= 1e-3 * t_land])
        for k in range(N):
            acc = T[k] / m - g
            opti.subject_to(w[k + 1] == w[k] + acc * dt)
            opti.subject_to(h[k + 1] == h[k] + w[k] * dt + 0.5 * acc * dt**2)
        opti.subject_to(opti.bounded(lo, T, hi))
        opti.subject_to(opti.bounded(-rate * dt, T[1:] - T[:-1], rate * dt))
        opti.subject_to(-w <= model.max_descent_rate)
        opti.subject_to(-w[N] <= model.touchdown_speed)
        for k in range(1, N + 1):
            opti.subject_to(-w[k] >= ca.fmin(V, a * k * dt))
        power = T * ca.sqrt(T / rho2A) / model.efficiency + model.avionics_power
        opti.minimize(-ca.sum1(power) * dt / model.energy)
        ts = np.linspace(0.0, t_land, N + 1)
        ramp = np.minimum(V, a * ts)
        guess = np.where(ts[:-1] < V / a, m * (g - a), m * g)
        if start.startswith("oscillate"):
            period = float(start.split(":")[1])
            guess = np.clip(guess * (1 + 0.1 * np.sin(2 * np.pi * ts[:-1] / period)), lo, hi)
        dist = np.concatenate([[0.0], np.cumsum((ramp[1:] + ramp[:-1]) / 2 * np.diff(ts))])
        opti.set_initial(tf, t_land)
        opti.set_initial(T, guess)
        opti.set_initial(w, -ramp)
        opti.set_initial(h, np.maximum(h0 - dist, 0.0))
        opti.solver(
            "ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 1000}
        )
        try:
            sol = opti.solve()
        except RuntimeError:
            continue  # this start did not converge; the others stand
        res = Landing(
            float(-sol.value(opti.f)),
            float(sol.value(tf)),
            np.asarray(sol.value(T)).reshape(-1),
            "ok",
        )
        if best is None or res.charge > best.charge:
            best = res
    if best is None:
        from hjreach.errors import SolverError

        raise SolverError(
            f"the landing OCP from h = {h0:g} m failed to converge from every start {starts}"
        )
    return best


def delay_charge(model: BatteryQuad, delay: float) -> float:
    """Charge of waiting ``delay`` seconds at the largest power any command draws (P_max, cost*'s)."""
    return float(model.max_power()) * float(delay) / model.energy


def t_max_profile(
    model: BatteryQuad, altitudes: np.ndarray, intervals: int, progress: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """T_max at each altitude and the OCP's discretization gap |T_N - T_{N/2}| per altitude.

    T_max(h) = max(OCP_N(h), nominal(h)) + |OCP_N(h) - OCP_{N/2}(h)|: the discretized OCP can land
    slightly below the continuous optimum (its ramp constraint binds only at nodes, so a ramp end
    between nodes forces a faster descent), and the nominal slowest landing (closed form) is itself
    admissible, so taking the larger and adding the resolution gap only errs on the safe side.
    Intervals scale with the landing time (N at h_max), at least 40. The oscillating-thrust starts
    are tried at h_max only (they never won in testing: ipopt returns the nominal profile).
    """
    t_top = float(model.slowest_landing_time(altitudes.max()))
    tm = np.zeros(altitudes.shape)
    gap = np.zeros(altitudes.shape)
    bar = None
    if progress:
        from hjreach.progress import Bar

        bar = Bar(int((altitudes > 0).sum()), "T_max(h) landing OCPs", unit="altitude")
    for i, h in enumerate(altitudes):
        if h <= 0:
            continue
        if bar is not None:
            bar.update(1)
        n = max(40, math.ceil(intervals * float(model.slowest_landing_time(h)) / t_top))
        starts = (
            ("nominal", "oscillate:0.5", "oscillate:2.0")
            if i == altitudes.size - 1
            else ("nominal",)
        )
        fine = landing_ocp(model, float(h), n, starts=starts).charge
        half = landing_ocp(model, float(h), n // 2, starts=("nominal",)).charge
        gap[i] = abs(fine - half)
        tm[i] = max(fine, float(model.constant_rate_landing_charge(h))) + gap[i]
    if bar is not None:
        bar.close()
    return tm, gap


# ---------------------------------------------------------------------------------------------
# the HJ reserve table (hjreach.solver.solvers)
# ---------------------------------------------------------------------------------------------


@functools.cache
def _descent_class():
    """The HJ model class, built on first use (hjreach.solver.system imports jax)."""
    import jax.numpy as jnp

    from hjreach.sets import Box
    from hjreach.solver.system import AffineDynamics

    @dataclass(frozen=True)
    class QuasiSteadyDescent(AffineDynamics):
        """x = (b, h), u ∈ [-1, 1]: ḃ = -drain, ḣ = -(mid + half·u) (descent rate mid ± half)."""

        drain: float
        mid: float
        half: float
        control_set = Box([-1.0], [1.0])  # class attributes (constant), not dataclass fields
        disturbance_set = None
        control_mode = "min"  # the descent rate cooperates with emptying the battery
        disturbance_mode = "min"

        def drift(self, x):
            return jnp.array([-self.drain, -self.mid], dtype=x.dtype)

        def control_matrix(self, x):
            return jnp.array([[0.0], [-self.half]], dtype=x.dtype)

    return QuasiSteadyDescent


def hj_reserve(
    model: BatteryQuad, h_max: float, nb: int, nh: int, progress: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """HJ value over (b, h) for "the battery empties before touchdown" under the SC's contract.

    Quasi-steady landing: ḣ = -s with the descent rate s ∈ [min_descent_rate, max_descent_rate]
    chosen adversarially, ḃ = -P(m g)/E (thrust = weight at constant rate). Target (reach):
    {b < 0}; avoid: {h < 0} (landed). Returns (b nodes, h nodes, V, info); {V > 0} is the set that
    lands safely, and its boundary in b at each h is the HJ reserve (≈ P(mg)·h/(E·min_descent_rate):
    the slowest descent drains the most, matching the nominal slowest landing without its ramp).
    """
    import jax.numpy as jnp

    from hjreach.grid import Grid
    from hjreach.solver import SolverSettings, solve

    drain = float(model.power(model.weight)) / model.energy
    s_lo, s_hi = model.min_descent_rate, model.max_descent_rate
    dyn = _descent_class()(drain=drain, mid=(s_lo + s_hi) / 2, half=(s_hi - s_lo) / 2)
    b_hi = 1.2 * drain * h_max / s_lo + 0.005
    dh = h_max / (nh - 1)
    grid = Grid((-0.005, -2 * dh), (b_hi, h_max + 2 * dh), (nb, nh + 4))
    bs, hs = grid.coordinates
    B, H = np.meshgrid(np.asarray(bs), np.asarray(hs), indexing="ij")
    target = B  # < 0: empty
    obstacle = H  # < 0: landed (the obstacle of the reach-avoid game: reaching it first is safe)
    horizon = 1.1 * (h_max + 2 * dh) / s_lo
    t0 = time.perf_counter()
    sol = solve(
        dyn,
        grid,
        jnp.asarray(target),
        [0.0, horizon],
        kind="reach_avoid",
        obstacle=jnp.asarray(obstacle),
        settings=SolverSettings(scheme="eno2", dtype="float64"),
        progress=progress,
    )
    V = np.asarray(sol.values[-1], dtype=np.float64)
    info = {
        "seconds": round(time.perf_counter() - t0, 3),
        "grid": [nb, nh + 4],
        "horizon_s": horizon,
        "status": str(sol.status),
    }
    return np.asarray(bs), np.asarray(hs), V, info


def reserve_from_value(bs: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Per altitude column: the smallest b with V(b, h) > 0 (linear interpolation between nodes)."""
    out = np.full(V.shape[1], np.nan)
    for j in range(V.shape[1]):
        col = V[:, j]
        pos = np.flatnonzero(col > 0)
        if pos.size == 0:
            continue
        k = pos[0]
        out[j] = (
            bs[0]
            if k == 0
            else bs[k - 1] + (bs[k] - bs[k - 1]) * (-col[k - 1]) / (col[k] - col[k - 1])
        )
    return out


# ---------------------------------------------------------------------------------------------
# the pipeline
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BatterySolution:
    model: BatteryQuad
    delta: float
    altitudes: np.ndarray  # h nodes (first one below ground)
    t_max: np.ndarray  # T_max(h) per node (OCP; 0 at h <= 0)
    ocp_gap: np.ndarray  # |T_N - T_{N/2}| per node
    cost_star: float
    seconds: float
    hj: tuple | None  # (bs, hs, V, info) or None

    @property
    def t_max_top(self) -> float:
        return float(self.t_max[-1])


def estimate_memory(
    *,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    map_file: str | None = None,
) -> int:
    """Rough peak bytes: 400 MiB of runtime (jax, casadi) plus 200 bytes per node of the HJ grid."""
    if resolution not in PRESETS:
        raise ConfigError(
            "resolution", f"unknown preset {resolution!r}; choose one of {', '.join(PRESETS)}"
        )
    pre = PRESETS[resolution]
    return int(400 * 2**20 + 200 * pre["hj_nb"] * (2 * pre["n_h"] + 3))


def solve(
    *,
    delta: float,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    progress: bool = False,
) -> BatterySolution:
    if resolution not in PRESETS:
        raise ConfigError(
            "resolution", f"unknown preset {resolution!r}; choose one of {', '.join(PRESETS)}"
        )
    p = resolve_params(params)
    delta = _seconds("delta", delta)
    model = model_of(p)
    pre = PRESETS[resolution]
    n_h = pre["n_h"]
    dh = p["h_max"] / (n_h - 1)
    altitudes = np.concatenate([[-dh], np.linspace(0.0, p["h_max"], n_h)])
    t0 = time.perf_counter()
    tm, gap = t_max_profile(model, altitudes, pre["ocp_intervals"], progress)
    hj = (
        hj_reserve(model, p["h_max"], pre["hj_nb"], 2 * n_h - 1, progress)
        if p["solve_hj"]
        else None
    )
    return BatterySolution(
        model, delta, altitudes, tm, gap, cost_star(model, delta), time.perf_counter() - t0, hj
    )


def make_artifact(
    *,
    delta: float,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    ac_period: float = 0.01,
    sc_period: float = 0.01,
    map_file: str | None = None,
    progress: bool = False,
    command: str = "",
):
    """Solve and assemble the battery artifact (tables in `to_artifact`); no file I/O."""
    run = validate_run(
        SPEC,
        delta=delta,
        ac_period=ac_period,
        sc_period=sc_period,
        resolution=resolution,
        map_file=map_file,
    )
    p = resolve_params(params)
    sol = solve(delta=run.delta, resolution=resolution, params=p, progress=progress)
    return to_artifact(
        sol,
        p,
        resolution=resolution,
        ac_period=run.ac_period,
        sc_period=run.sc_period,
        command=command,
    )


def synthesize(*, out: str | Path, **kwargs: Any) -> Path:
    """`make_artifact` then write it to `out` (`synth.pipeline.synthesize`)."""
    return pipeline_synthesize(MODEL, out=out, **kwargs)


def _interp_error_h(model: BatteryQuad, altitudes: np.ndarray, t_max: np.ndarray) -> float:
    """Interpolation error of T_max along h, measured on the closed-form slowest-landing curve
    (which T_max follows: affine in h above the ramp height, so only the first cells contribute),
    evaluated densely in every cell."""
    hs = np.linspace(altitudes[0], altitudes[-1], 40 * altitudes.size)
    curve = model.constant_rate_landing_charge(np.maximum(hs, 0.0))
    nodes = model.constant_rate_landing_charge(np.maximum(altitudes, 0.0))
    lin = np.interp(hs, altitudes, nodes)
    return float(np.max(np.abs(curve - lin)))


def to_artifact(
    sol: BatterySolution,
    params: Mapping[str, Any],
    *,
    resolution: str,
    ac_period: float,
    sc_period: float,
    command: str,
):
    from hjreach.artifact import Artifact, Grid, SetSpec, Table
    from hjreach.sets import Box
    from synth.margins import MarginTerm, combine, float32_term

    m = sol.model
    cs, tmax = sol.cost_star, sol.t_max_top
    wait = delay_charge(m, float(params["landing_delay"]))
    safer = float(params["safer_level"])
    hs = sol.altitudes
    b_grid = Grid.named(("b",), ("1",), (B_LO,), (B_HI,), (2,))
    bh_grid = Grid.named(
        ("b", "h"), ("1", "m"), (B_LO, float(hs[0])), (B_HI, float(hs[-1])), (2, hs.size)
    )
    h_grid = Grid.named(("h",), ("m",), (float(hs[0]),), (float(hs[-1]),), (hs.size,))
    bvals = np.array([B_LO, B_HI])
    phi = bvals[:, None] - sol.t_max[None, :]
    alt = phi - cs - wait
    m_interp = MarginTerm(
        "interpolation along h",
        _interp_error_h(m, hs, sol.t_max),
        "max over the h cells of |closed-form landing charge - its linear interpolant| "
        "(T_max has that shape); exact along b (V is linear in b)",
    )
    mg_phi = combine(m_interp, float32_term(phi))
    mg_b = combine(float32_term(bvals))
    tables = {
        "phi_safe": Table(
            "phi_safe",
            bh_grid,
            phi,
            kind="value",
            margin=mg_phi.total,
            margin_source=mg_phi.source,
            sets={
                "phi_safe": SetSpec(
                    0.0, "gt", "φ_safe = {b ≥ T_max(h)}: charge enough to land from here"
                )
            },
            attrs={"value_units": "charge fraction", "definition": "b - T_max(h)"},
        ),
        "v_2delta": Table(
            "v_2delta",
            b_grid,
            bvals,
            kind="value",
            margin=mg_b.total,
            margin_source=mg_b.source,
            sets={
                "ttf2d": SetSpec(
                    cs + tmax + wait,
                    "le",
                    f"SOTER's TTF2D: b - cost* < T_max(h_max) "
                    f"(cost* = {cs:.4g}, T_max = {tmax:.4g})"
                    + (f" + the landing delay's {wait:.4g}" if wait else ""),
                )
            },
            attrs={
                "value_units": "charge fraction",
                "definition": "V(b) = b",
                "cost_star": cs,
                "T_max": tmax,
            },
        ),
        "v_kdelta": Table(
            "v_kdelta",
            b_grid,
            bvals,
            kind="value",
            margin=mg_b.total,
            margin_source=mg_b.source,
            sets={"phi_safer": SetSpec(safer, "gt", f"SOTER's φ_safer: b > {safer:g}")},
            attrs={"value_units": "charge fraction", "definition": "V(b) = b"},
        ),
        "v_2delta_altitude": Table(
            "v_2delta_altitude",
            bh_grid,
            alt,
            kind="value",
            margin=mg_phi.total,
            margin_source=mg_phi.source,
            sets={
                "ttf2d_altitude": SetSpec(
                    0.0,
                    "le",
                    "altitude-dependent TTF2D: b - cost* < T_max(h) (beyond the paper)"
                    + (f" + the landing delay's {wait:.4g}" if wait else ""),
                    when_unsure=True,
                )
            },
            attrs={
                "value_units": "charge fraction",
                "definition": "b - cost* - T_max(h) - delay charge",
            },
        ),
        "t_max": Table(
            "t_max",
            h_grid,
            sol.t_max,
            kind="value",
            margin=0.0,
            margin_source="none (the OCP resolution gap |T_N - T_N/2| is already added to T_max)",
            attrs={
                "value_units": "charge fraction",
                "lower_bound": m.constant_rate_landing_charge(np.maximum(hs, 0)).tolist(),
                "upper_bound": m.landing_charge_upper_bound(np.maximum(hs, 0)).tolist(),
            },
        ),
    }
    meta: dict[str, Any] = {
        "seconds": round(sol.seconds, 3),
        "t_max_method": "casadi Opti + ipopt landing OCP",
    }
    if sol.hj is not None:
        bs, hj_hs, V, info = sol.hj
        hj_grid = Grid.named(
            ("b", "h"),
            ("1", "m"),
            (float(bs[0]), float(hj_hs[0])),
            (float(bs[-1]), float(hj_hs[-1])),
            V.shape,
        )
        res = reserve_from_value(bs, V)
        tables["hj_reserve"] = Table(
            "hj_reserve",
            hj_grid,
            V,
            kind="value",
            margin=0.0,
            margin_source="informational comparison table (not used by the DM): no margin",
            sets={
                "phi_safe_hj": SetSpec(
                    0.0,
                    "gt",
                    "HJ: lands before the battery empties for every admissible "
                    "descent rate (quasi-steady, beyond the paper)",
                    when_unsure=False,
                )
            },
            attrs={
                "value_units": "charge fraction",
                "reserve_by_altitude": np.nan_to_num(res, nan=-1.0).tolist(),
                "altitudes": hj_hs.tolist(),
                **info,
            },
        )
        meta["hj"] = info
    scalars = {
        "cost_star": cs,
        "T_max": tmax,
        "safer_level": safer,
        "P3_margin": safer - cs - tmax - wait,
        "h_max": float(params["h_max"]),
        "hover_power_W": float(m.power(m.weight)),
        "max_power_W": m.max_power(),
        "energy_J": m.energy,
        "T_max_lower_bound": float(m.constant_rate_landing_charge(params["h_max"])),
        "T_max_upper_bound": float(m.landing_charge_upper_bound(params["h_max"])),
        "delay_charge": wait,
    }
    full_params = {**params, "resolution": resolution, **PRESETS[resolution]}
    return Artifact(
        model=MODEL,
        delta=float(sol.delta),
        params=full_params,
        command=command,
        input_set={**Box([0.0], [m.max_thrust]).to_dict(), "topic": "thrust"},
        ac_period=float(ac_period),
        sc_period=float(sc_period),
        tables=tables,
        scalars=scalars,
        meta=meta,
        state_axes=("b", "h"),
    )


# ---------------------------------------------------------------------------------------------
# checks and summary
# ---------------------------------------------------------------------------------------------


def _nominal_landing_charge(model: BatteryQuad, h0: float, dt: float = 1e-3) -> float:
    """Fly the slowest admissible landing in simulation (explicit time stepping, independent of
    casadi and of the closed form): ramp at landing_accel to min_descent_rate, then hold it."""
    h, w, e, t = h0, 0.0, 0.0, 0.0
    V, a = model.min_descent_rate, model.landing_accel
    while h > 0:
        accel = -a if -w < V else 0.0
        thrust = model.mass * (model.g + accel)
        e += float(model.power(thrust)) * dt
        h += w * dt + 0.5 * accel * dt * dt
        w = max(w + accel * dt, -V)
        t += dt
    return e / model.energy


def check(
    artifact, *, ac_period: float | None = None, sc_period: float | None = None
) -> list[CheckResult]:
    """P3, nestedness, cost* and T_max against the model, recomputed from the artifact's params."""
    from hjreach.rta.lookup import LoadedArtifact

    p = {k: v for k, v in artifact.params.items() if k in DEFAULT_PARAMS}
    model = model_of(p)
    s = artifact.scalars
    d = artifact.delta
    results: list[CheckResult] = []
    cs = cost_star(model, d)
    results.append(
        CheckResult(
            "cost* = P_max·2Δ/E",
            abs(cs - s["cost_star"]) <= 1e-9 + 1e-6 * cs,
            f"recomputed {cs:.6g} (P_max {model.max_power():.1f} W, 2Δ {2 * d:g} s, "
            f"E {model.energy:.0f} J), stored {s['cost_star']:.6g}",
        )
    )
    h_max = float(p["h_max"])
    wait = delay_charge(model, float(p.get("landing_delay", 0.0)))
    lb = float(model.constant_rate_landing_charge(h_max))
    ub = float(model.landing_charge_upper_bound(h_max))
    sim = _nominal_landing_charge(model, h_max)
    tmax = s["T_max"]
    ok = sim - 1e-6 <= tmax <= ub + 1e-9
    results.append(
        CheckResult(
            "T_max(h_max) ≥ simulated slowest landing, ≤ closed-form bound",
            ok,
            f"simulated {sim:.6g} (closed form {lb:.6g}) ≤ T_max {tmax:.6g} ≤ bound {ub:.6g}",
        )
    )
    safer = s["safer_level"]
    margin = safer - cs - tmax - wait
    results.append(
        CheckResult(
            "P3: safer_level - cost* > T_max(h_max)",
            margin > 0,
            f"{safer:g} - {cs:.4g} - {wait:.4g} - {tmax:.4g} = {margin:.4g}",
        )
    )
    # nestedness on a grid of states, through the runtime's own lookups
    la = LoadedArtifact(artifact)
    B, H = np.meshgrid(np.linspace(0, 1, 401), np.linspace(0, h_max, 25), indexing="ij")
    X = np.stack([B.ravel(), H.ravel()], axis=-1)
    safe, ttf, saf = la.phi_safe(X), la.ttf2d(X), la.phi_safer(X)
    bad = int((saf & ttf).sum() + (~ttf & ~safe).sum())
    results.append(
        CheckResult(
            "nested φ_safer ⊂ ¬TTF2D ⊂ φ_safe",
            bad == 0,
            f"{int(saf.sum())} ⊂ {int((~ttf).sum())} ⊂ {int(safe.sum())} of {X.shape[0]} "
            f"sampled states; {bad} violations",
        )
    )
    results.append(_margin_check(artifact, model))
    return results


def _margin_check(artifact, model: BatteryQuad) -> CheckResult:
    """Each set table's margin, recomputed: tables over h need the interpolation error of T_max along
    h (`_interp_error_h` on the table's own altitude nodes) plus float32 storage; tables over b only
    float32 storage (V(b) = b is linear, so interpolation is exact)."""
    from synth.margins import float32_term

    t = artifact.tables["t_max"]
    hs = t.grid.coordinates[0]
    interp = _interp_error_h(model, hs, np.asarray(t.values, float))
    short = []
    for name in ("phi_safe", "v_2delta_altitude", "v_2delta", "v_kdelta"):
        tab = artifact.tables[name]
        need = float32_term(tab.values).value + (interp if "h" in tab.grid.axes else 0.0)
        if not tab.margin >= need * (1 - 1e-9):
            short.append(f"{name} {tab.margin:.3g} < {need:.3g}")
    return CheckResult(
        "margins (interpolation along h + float32)",
        not short,
        "short: " + "; ".join(short)
        if short
        else f"every set table's margin covers its recomputed bound (interpolation along h {interp:.3g})",
    )


def summary(artifact) -> str:
    s = artifact.scalars
    t = artifact.tables["t_max"]
    hs = t.grid.coordinates[0]
    lines = [
        (
            f"  battery: cost* = {s['cost_star']:.4g} (P_max {s['max_power_W']:.0f} W over 2Δ), "
            f"hover {s['hover_power_W']:.1f} W, E = {s['energy_J'] / 3600:.1f} Wh"
        ),
        (
            f"    paper's rule: TTF2D ⇔ b - cost* < T_max(h_max) = {s['T_max']:.4g} (h_max {s['h_max']:g} m); "
            f"φ_safer b > {s['safer_level']:g}; P3 margin {s['P3_margin']:.4g}"
        ),
        "    reserve by altitude (charge to land; the paper uses the constant T_max(h_max)):",
        "      h [m]    T_max(h) OCP   HJ reserve   paper's constant",
    ]
    hj = artifact.tables.get("hj_reserve")
    for h, v in zip(hs, t.values):
        if h < 0:
            continue
        hjv = ""
        if hj is not None:
            alts = np.asarray(hj.attrs["altitudes"])
            res = np.asarray(hj.attrs["reserve_by_altitude"])
            hjv = f"{float(np.interp(h, alts, res)):.5f}"
        lines.append(f"      {h:6.2f}   {float(v):.5f}        {hjv:>10}   {s['T_max']:.5f}")
    return "\n".join(lines)


if __name__ == "__main__":
    for name in PRESETS:
        sol = solve(delta=0.1, resolution=name)
        print(
            f"{name}: T_max {sol.t_max_top:.6g} cost* {sol.cost_star:.4g} gap {sol.ocp_gap.max():.2g} "
            f"{sol.seconds:.1f}s hj {sol.hj[3] if sol.hj else None}"
        )
