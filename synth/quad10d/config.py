"""Parameters, grid presets and the per-run `Config` of the quadrotor pipeline (no jax)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

from hjreach.errors import ConfigError
from synth._params import merge_params
from synth.pipeline import Param, ParamPreset, PipelineSpec

MODEL = "quad10d"
G = 9.81

#: Every overridable parameter (``--set name=value``). Angles in degrees where the name says so.
DEFAULT_PARAMS: dict[str, float | int] = {
    # 10D near-hover model (dynamics/quad10d.py gives the sources of these values)
    "n0": 10.0,
    "d1": 8.0,
    "d0": 10.0,
    "kT": 0.91,
    "g": G,
    "u_max_deg": 20.0,  # tracker pitch/roll command bound (fastrack)
    "u_T_min": 0.0,
    "u_T_max": 1.5 * G,  # thrust command range (fastrack)
    "b_max": 0.5,
    "b_z_max": 0.5,  # kinematic planner speed (m/s)
    "d_x_max": 0.1,
    "d_v_max": 0.1,  # disturbance on position rate (m/s) and velocity rate (m/s^2)
    # double-integrator reference (project choice) and the AC contract at hand-over
    "a_ref_max": 0.5,
    "a_ref_max_z": 2.0,
    "ac_theta_max_deg": 10.0,  # the AC's own output contract (the TEB lever)
    "ac_az_max": 2.0,  # AC vertical acceleration contract |kT u_T - g| <= this
    # workspace
    "v_max_xy": 2.0,
    "v_max_z": 2.0,  # speed limits that are part of phi_safe (m/s)
    "k": 3,  # PhiSafer = {T > k Delta}, k >= 2
    # tracking grids (half-widths)
    "track_x_range": 3.0,
    "track_v_range": 3.0,
    "track_theta_range": 0.45,
    "track_omega_range": 3.5,
    "track_z_range": 3.0,
    "track_vz_range": 3.0,
    "track_tol": 0.025,
    "track_max_time": 12.0,
    "teb_hold_factor": 1.0,  # weight of the one-hold allowance in TEB = sqrt(c + f * hold)
    "smooth_teb_xy": 0.0,  # horizontal TEB the SC's smooth tilt law may use (0: level c; FORMAT.md)
    "smooth_teb_z": 0.25,  # vertical TEB the SC's smooth thrust law may use (FORMAT.md)
    "attitude_error_deg": 0.0,  # the plant's tilt error against the attitude model (0: exact)
}

#: Unit and meaning of every parameter (``hjreach synth quad10d --help`` prints them).
PARAM_UNITS: dict[str, tuple[str, str]] = {
    "n0": ("1/s^2", "attitude loop gain on the tilt command"),
    "d1": ("1/s", "attitude loop damping (theta' = -d1 theta + omega)"),
    "d0": ("1/s^2", "attitude loop stiffness (omega' = -d0 theta + n0 u)"),
    "kT": ("1", "thrust coefficient (vertical acceleration kT u_T - g)"),
    "g": ("m/s^2", "gravity"),
    "u_max_deg": ("deg", "tracker tilt command bound"),
    "u_T_min": ("m/s^2", "lowest thrust command"),
    "u_T_max": ("m/s^2", "highest thrust command"),
    "b_max": ("m/s", "kinematic planner speed per horizontal axis"),
    "b_z_max": ("m/s", "kinematic planner vertical speed"),
    "d_x_max": ("m/s", "disturbance bound on the position rate"),
    "d_v_max": ("m/s^2", "disturbance bound on the velocity rate"),
    "a_ref_max": ("m/s^2", "braking reference acceleration per horizontal axis"),
    "a_ref_max_z": ("m/s^2", "braking reference vertical acceleration"),
    "ac_theta_max_deg": (
        "deg",
        "AC tilt command contract (the TEB lever; the attitudes it can produce are the hand-over set)",
    ),
    "ac_az_max": ("m/s^2", "AC vertical acceleration contract"),
    "v_max_xy": ("m/s", "horizontal speed limit, part of phi_safe"),
    "v_max_z": ("m/s", "vertical speed limit, part of phi_safe"),
    "k": ("1", "PhiSafer = {T > k delta}, k >= 2"),
    "track_x_range": ("m", "tracking grid half-width in relative position"),
    "track_v_range": ("m/s", "tracking grid half-width in relative velocity"),
    "track_theta_range": ("rad", "tracking grid half-width in tilt"),
    "track_omega_range": ("rad/s", "tracking grid half-width in attitude rate"),
    "track_z_range": ("m", "vertical tracking grid half-width in position"),
    "track_vz_range": ("m/s", "vertical tracking grid half-width in velocity"),
    "track_tol": ("m^2", "convergence tolerance of the max-cost tracking solves"),
    "track_max_time": ("s", "longest horizon of the tracking solves"),
    "teb_hold_factor": ("1", "weight of the one-hold allowance in TEB = sqrt(c + f hold)"),
    "smooth_teb_xy": (
        "m",
        "horizontal TEB the SC's smooth tilt law may use (it runs where V <= level, FORMAT.md)",
    ),
    "smooth_teb_z": (
        "m",
        "vertical TEB the SC's smooth thrust law may use (it runs where V_z <= level, FORMAT.md)",
    ),
    "attitude_error_deg": (
        "deg",
        "largest tilt error of the attitude model on the plant (grows the take-over set)",
    ),
}

#: Grid presets. "planar_spacing_per_teb" = TEB / dx (the default's 3 is the design rule dx <= TEB/3);
#: planar/vertical velocity and vertical position counts are fixed; the discretization margin uses a
#: second solve at half resolution ((n - 1) / 2 + 1 points per axis). "planar_cells": the planar
#: PhiSafer/TTF2D cell tables split each planar cell in 1 or 2 per axis (`artifact.certify_reach`);
#: the cell size, not the HJ grid, limits how much of the safe set PhiSafer grants (issue 10's note).
#: "track_scheme": the scheme of each tracking solve ("xy", "z": the reference tables; "planner":
#: the kinematic planner's); "hold_rule": the hold allowance's slope rule per table
#: (`tracking.hold_allowance`), recorded in the tracking table's attrs for `hjreach check`.
#: "solver": `SolverSettings` fields of every solve ({}: the settings' own). The coarse preset
#: keeps the solver as its shipped artifacts were made (the innermost axis unpadded, lanes 1; the
#: stage evaluating the model at every node, node_terms False), because a resynthesis must
#: reproduce them, while each of these moves the
#: float32 tables by round-off that long solves amplify (the padding: the coarse x/y tracking
#: table by up to 0.011 m^2 of 5.76, c by 1e-4 of itself; the node terms, whose tan(theta) is
#: evaluated in another XLA program: the planar V_2Delta table by more than the test's 1e-4).
PRESETS: dict[str, dict[str, Any]] = {
    "coarse": {
        "track_xy": (17, 17, 9, 11),
        "track_z": (41, 41),
        "planner_xy": (17, 17, 9, 11),
        "planar_spacing_per_teb": 1.5,
        "planar_v": 13,
        "planar_cells": (2, 2, 2, 2),
        "vertical": (41, 41),
        "track_scheme": {"xy": "eno2", "z": "eno2", "planner": "eno2"},
        "hold_rule": {"xy": "ring", "z": "ring"},
        "solver": {"lanes": 1, "node_terms": False},
        "reach_scheme": "eno2",
        "note": "tests and smoke runs (< 60 s)",
    },
    # planar_v 13: with 23-29 velocity nodes the observed-order rule (synth.margins.observed_order)
    # refused V_2Delta at the hand-over set's TEBs (orders -0.25 to 0.26 at dx = TEB/2 .. TEB/3;
    # solve_planar alone, 2026-12-17); with 13 it passes at dx = TEB/3 for the default (TEB 1.47 m)
    # and the rotorpy (0.88 m) parameters. Issue 10's note.
    # track_xy (29, 57, 15, 41): c is set by the v and omega spacings, hardly by x and theta
    # (one axis doubled from 29x29x15x21 at tau = 5 s, ENO2: sqrt(c) 0.802 -> v 0.767, omega 0.770,
    # x 0.796, theta 0.800 m), and theta sets the CFL step; so v and omega get twice the nodes.
    # x/y: WENO5 (c 0.477 m^2 against the converged 0.47-0.48; ENO2's is 0.520) and the "cells"
    # hold rule (the "ring" rule's hold converges at order ~1/3 from above). Shipped x/y TEB
    # 0.871 m, 1.2-4.9 % above the grid-converged 0.831-0.861 m of the refinement study
    # (benchmarks/README.md, "quad_teb_refinement.py", 2026-12-24 (evening)); 0.978 m with ENO2
    # and the ring rule. track_z (161, 161), ENO2, ring: z TEB 0.825 m, 2.8-3.6 % above the
    # grid-converged 0.796-0.802 m (81 x 81 gave 1.051 m, 31 % above; WENO5 at 161 x 161 0.849 m,
    # the "cells" rule 0.762 m: below it)
    "default": {
        "track_xy": (29, 57, 15, 41),
        "track_z": (161, 161),
        "planner_xy": (17, 17, 9, 11),
        "planar_spacing_per_teb": 3.0,
        "planar_v": 13,
        "planar_cells": (1, 1, 2, 2),
        "vertical": (121, 101),
        "track_scheme": {"xy": "weno5", "z": "eno2", "planner": "eno2"},
        "hold_rule": {"xy": "cells", "z": "ring"},
        "solver": {},
        "reach_scheme": "eno2",
        "note": "planar dx <= TEB/3 (design rule), 13 velocity nodes; under 3 min on 2 cores",
    },
    # track_xy (29, 81, 15, 61), WENO5, cells: TEB x/y 0.862 m at tau = 5 s (a 112 s solve);
    # track_z (321, 321), ENO2, ring: 0.805 m, just above the grid-converged 0.796-0.802 m
    # (benchmarks/README.md, "quad_teb_refinement.py", 2026-12-24)
    "fine": {
        "track_xy": (29, 81, 15, 61),
        "track_z": (321, 321),
        "planner_xy": (17, 17, 9, 11),
        "planar_spacing_per_teb": 4.0,
        "planar_v": 29,
        "planar_cells": (1, 1, 1, 1),
        "vertical": (121, 101),
        "track_scheme": {"xy": "weno5", "z": "eno2", "planner": "eno2"},
        "hold_rule": {"xy": "cells", "z": "ring"},
        "solver": {},
        "reach_scheme": "eno2",
        "note": "planar dx <= TEB/4, tracking grid 29x81x15x61; the x/y tracking solve alone "
        "takes about 2 min on 2 cores",
    },
}

INPUT_TOPIC = "quad10d/attitude_thrust_cmd"

#: ``hjreach synth quad10d --preset rotorpy``: the attitude loop and thrust gain fitted to RotorPy's
#: crazyflie under cmd_ctatt, and the disturbance bound sized from the fit's residuals and the wind
#: flown (`python -m hjreach.studies.quad10d.fit`, hjreach/studies/quad10d/fit.py).
ROTORPY_PRESET = ParamPreset(
    values={
        "n0": 253.85,
        "d0": 255.69,
        "d1": 43.38,
        "kT": 0.909,
        "d_v_max": 0.9,
        "d_x_max": 0.01,
        "track_omega_range": 18.0,
        "track_max_time": 40.0,
        "a_ref_max": 1.0,
        "ac_az_max": 1.5,
        "a_ref_max_z": 1.0,
        "u_T_min": 4.0,
        "attitude_error_deg": 3.5,
        "smooth_teb_xy": 0.95,
    },
    source="fitted to RotorPy's crazyflie (cmd_ctatt) by `python -m hjreach.studies.quad10d.fit`: "
    "n0, d0, d1 by output-error least squares on tilt steps of 2.5-10 deg (theta residual rms "
    "0.53 deg, max 1.48 deg), kT by least squares on thrust steps (rms 0.20 m/s^2); "
    "d_v_max = attitude-model residual 0.258 + largest translational residual 0.621 m/s^2 (drag, "
    "rotor drag, wind up to 1 m/s constant or sinusoid) = 0.878, rounded up to 0.9; d_x_max "
    "0.01 m/s (RotorPy's velocity is exact; > 0 for the solver); track_omega_range 18 rad/s: "
    "omega = theta' + d1 theta reaches d1 u_max = 15 rad/s at the tracker's 20 deg with d1 = 43 "
    "(at 10 rad/s the grid clipped the tracker); a_ref_max 1.0 m/s^2: the fast fitted loop "
    "tracks a reference braking twice as hard with a TEB of 0.88 m (0.97 m at 0.5 m/s^2 on the "
    "narrower grid); the stiffer fitted loop needs a longer safeguard "
    "track_max_time; ac_az_max 1.5 and a_ref_max_z 1.0 m/s^2 keep the vertical tracking game "
    "winnable with d_v = 0.9 (kT u_T_max - g = 3.57 m/s^2) and a held command within one vertical "
    "cell; u_T_min 4.0 m/s^2 (kT u_T_min = 0.37 g): RotorPy's attitude controller has no authority "
    "at zero collective thrust, and the bang-bang thrust table swinging to 0 let the vertical "
    "tracking error exceed its TEB on the plant; attitude_error_deg 3.5: the take-over set is the "
    "fitted loop's AC-reachable set R grown by |d theta| <= 3.5 deg, |d omega| <= d1 3.5 deg, and "
    "PhiSafer hands back only inside R. RotorPy flown from such hand-back states (an SC swing of "
    "+-20 deg for 0.03-0.3 s, handed back at the first DM tick inside R) with the fitted loop's "
    "worst 10 deg sequences in 16 directions stayed inside for a growth of 3.0 deg and above (1.5 "
    "deg, the fit's largest residual, covered flights from rest only); 3.5 leaves a 0.5 deg step "
    "(tests/test_quad_study.py); smooth_teb_xy 0.95 m: the SC's smooth law runs where "
    "V <= 0.95^2 - 2 hold instead of V <= c = 0.08 m^2, which RotorPy's attitude (omega = theta' + "
    "d1 theta with d1 = 43) never settled into, so the SC chattered bang-bang and rarely handed "
    "back (SC episodes handed back in 12 campaign episodes each: 2 of 10 at c, 22 of 27 at 0.95 m)",
)

SPEC = PipelineSpec(
    name=MODEL,
    title="near-hover 10D quadrotor in a city map (SOTER 5.1)",
    time_unit="s",
    delta_range=(0.02, 0.5),
    delta_reason="the attitude loop's slowest pole is near -1.5 1/s and the AC may command "
    "g tan(10 deg) = 1.7 m/s^2: at delta = 0.5 s the 2-delta look-ahead already covers "
    "several metres at the speed limit, and below 2 controller periods (0.02 s) P1a cannot hold",
    default_period=0.01,
    params={k: Param(v, *PARAM_UNITS[k]) for k, v in DEFAULT_PARAMS.items()},
    presets={k: v["note"] for k, v in PRESETS.items()},
    has_map=True,
    # shares over the whole (p, v) box of the tables, velocities up to the speed limit included:
    # the coarse default artifact measured phi_safe 5.9 %, PhiSafer 1.0 % of phi_safe
    min_phi_safe_share=0.01,
    min_phi_safer_share=0.004,
    levers={
        "phi_safe": "the TEB inflates every obstacle (AC contract --set ac_theta_max_deg, "
        "a_ref_max, d_x_max/d_v_max) and the map's free space (--map)",
        "phi_safer": "the k*delta look-ahead (--delta, --set k) at the AC's acceleration "
        "g tan(theta_max), theta_max the largest tilt its contract can produce",
    },
    param_presets={"rotorpy": ROTORPY_PRESET},
)


def parameter_source(p: dict) -> str:
    """How the parameters were obtained: the preset they match, else the defaults and the overrides."""
    for name, pre in SPEC.param_presets.items():
        if all(math.isclose(float(p[k]), float(v)) for k, v in pre.values.items()):
            rest = {
                k: p[k]
                for k in p
                if k not in pre.values and not math.isclose(float(p[k]), float(DEFAULT_PARAMS[k]))
            }
            return f"preset {name}: {pre.source}" + (f"; overrides {rest}" if rest else "")
    over = {k: p[k] for k in p if not math.isclose(float(p[k]), float(DEFAULT_PARAMS[k]))}
    return "defaults (the paper's near-hover model, dynamics/quad10d.py)" + (
        f"; overrides {over}" if over else ""
    )


# ---------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True)
class Config:
    delta: float
    resolution: str
    params: dict
    ac_period: float
    sc_period: float

    @property
    def p(self) -> dict:
        return self.params

    @property
    def k(self) -> int:
        return int(self.params["k"])

    @property
    def preset(self) -> dict:
        return PRESETS[self.resolution]


def make_config(
    *, delta: float, resolution: str, params: dict | None, ac_period: float, sc_period: float
) -> Config:
    """Validate the inputs before any solve; ConfigError names the field."""
    if not (isinstance(delta, (int, float)) and math.isfinite(delta) and delta > 0):
        raise ConfigError("delta", f"must be a finite number > 0 (seconds), got {delta!r}")
    if resolution not in PRESETS:
        raise ConfigError(
            "resolution", f"unknown preset {resolution!r}; choose one of {', '.join(PRESETS)}"
        )
    for name, v in (("ac_period", ac_period), ("sc_period", sc_period)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(name, f"must be a finite number > 0 (seconds), got {v!r}")
        if v > delta + 1e-12:
            raise ConfigError(
                name, f"{v:g} s exceeds delta {delta:g} s (P1a: controller periods <= delta)"
            )
    merged = merge_params(MODEL, DEFAULT_PARAMS, params)
    non_negative = (
        "u_T_min",
        "teb_hold_factor",
        "smooth_teb_xy",
        "smooth_teb_z",
        "attitude_error_deg",
    )
    positive = [k for k in merged if k not in non_negative]
    for key in non_negative[2:]:
        if not merged[key] >= 0:
            raise ConfigError(key, f"must be >= 0 ({PARAM_UNITS[key][0]}), got {merged[key]!r}")
    for key in positive:
        if not merged[key] > 0:
            raise ConfigError(key, f"must be > 0, got {merged[key]!r}")
    if not 0.0 <= merged["teb_hold_factor"] <= 1.0:
        raise ConfigError(
            "teb_hold_factor", f"must be in [0, 1], got {merged['teb_hold_factor']!r}"
        )
    if merged["k"] < 2:
        raise ConfigError("k", f"PhiSafer = {{T > k Delta}} needs k >= 2 (P3), got {merged['k']}")
    if not merged["u_T_min"] * merged["kT"] < merged["g"] < merged["u_T_max"] * merged["kT"]:
        raise ConfigError("u_T_min/u_T_max", "the thrust range must contain hover (kT u_T = g)")
    if merged["a_ref_max"] >= merged["g"] * math.tan(math.radians(merged["u_max_deg"])):
        raise ConfigError("a_ref_max", "must be below the tracker's acceleration g tan(u_max)")
    if not merged["ac_az_max"] < min(
        merged["g"] - merged["kT"] * merged["u_T_min"],
        merged["kT"] * merged["u_T_max"] - merged["g"],
    ):
        raise ConfigError(
            "ac_az_max", "the AC's vertical acceleration contract must lie inside the thrust range"
        )
    if merged["ac_theta_max_deg"] > merged["u_max_deg"]:
        raise ConfigError(
            "ac_theta_max_deg",
            "must not exceed the tracker's bound u_max_deg: the topic admits the SC's commands, "
            "and the AC's contract is a subset of them",
        )
    # the tracking grid must hold every attitude the plant can have while tracking (which holds
    # the take-over set too): the TEB's slopes are read there (tracking.attitude_nodes)
    ts = tracked_attitudes(merged)
    if ts.theta_max >= merged["track_theta_range"]:
        raise ConfigError(
            "track_theta_range",
            f"must exceed the largest tilt the plant can have while tracking (commands up to "
            f"max(u_max_deg, ac_theta_max_deg), plus the attitude error), {ts.theta_max:.4f} rad",
        )
    if ts.omega_max >= merged["track_omega_range"]:
        raise ConfigError(
            "track_omega_range",
            f"must exceed the largest attitude rate the plant can have while tracking, "
            f"{ts.omega_max:.4f} rad/s",
        )
    return Config(float(delta), resolution, merged, float(ac_period), float(sc_period))


def handover_set(p: dict):
    """The take-over set: the attitudes (theta, omega) per horizontal axis the plant can have when the
    DM takes over, an outer polygon (`dynamics.attitude`) over which the tracking level c is taken
    and whose largest tilt sets the reach tables' AC acceleration. It is the model's AC-reachable set
    R (`gate_set`) grown by the plant's error against the model (``attitude_error_deg``: the tilt may
    differ by that much, so omega = theta' + d1 theta by d1 times it; FORMAT.md)."""
    e = math.radians(p.get("attitude_error_deg", 0.0))
    u_bar = math.radians(p["ac_theta_max_deg"])
    return _handover_set(float(p["n0"]), float(p["d0"]), float(p["d1"]), u_bar, e)


def gate_set(p: dict):
    """PhiSafer's hand-back gate: the model's own AC-reachable set R (from rest, forward invariant
    under the AC's contract), without the plant's error. Handing back only inside R is what the
    take-over set `handover_set` = R grown by the error was sized from."""
    u_bar = math.radians(p["ac_theta_max_deg"])
    return _handover_set(float(p["n0"]), float(p["d0"]), float(p["d1"]), u_bar, 0.0)


def tracked_attitudes(p: dict):
    """The attitudes (theta, omega) per horizontal axis the plant can have while tracking: the set
    reachable from rest under tilt commands up to max(u_max, ac_theta_max) (the AC's contract before
    a take-over, the tracker's bound after it; forward invariant, so any mix of the two stays in
    it), grown by the plant's error as `handover_set` is. The x/y hold allowance takes V's slopes
    only over tracking cells that meet it (`tracking.attitude_nodes`)."""
    e = math.radians(p.get("attitude_error_deg", 0.0))
    u_bar = math.radians(max(p["u_max_deg"], p["ac_theta_max_deg"]))
    return _handover_set(float(p["n0"]), float(p["d0"]), float(p["d1"]), u_bar, e)


@functools.lru_cache(maxsize=16)
def _handover_set(n0: float, d0: float, d1: float, u_bar: float, e_theta: float = 0.0):
    from dynamics.attitude import reachable_attitudes

    return reachable_attitudes(n0, d0, d1, u_bar, error=(e_theta, d1 * e_theta))


def smooth_level(c: float, target_teb: float, hold: float, f: float) -> float:
    """Level l >= c below which the SC may use its smooth law: max(c, target^2 - (f + 1) hold), so
    that the TEB `teb_from_level(l, hold, f)` is the target wherever the target exceeds the bound
    the table alone gives (FORMAT.md, the TEB)."""
    return max(c, target_teb**2 - (f + 1.0) * hold)


def teb_from_level(level: float, hold: float, f: float) -> float:
    """sqrt(l + (f + 1) hold): one hold of any command above the smooth level, f more for the table."""
    return math.sqrt(level + (f + 1.0) * hold)


def ac_acceleration(p: dict) -> float:
    """The AC's largest horizontal acceleration per axis, g tan(theta_max) (m/s^2), theta_max the
    largest tilt its contract can produce (not the command bound: the loop may overshoot it)."""
    return p["g"] * math.tan(handover_set(p).theta_max)


def models(p: dict):
    """The four tracking models and two workspace models built from the parameters."""
    from dynamics.quad10d import (
        PlannerTrackingX,
        PlannerTrackingZ,
        ReferenceTrackingX,
        ReferenceTrackingZ,
    )
    from dynamics.workspace import PlanarWorkspace, VerticalWorkspace

    u_max = math.radians(p["u_max_deg"])
    ref_x = ReferenceTrackingX(
        n0=p["n0"],
        d1=p["d1"],
        d0=p["d0"],
        g=p["g"],
        u_max=u_max,
        a_ref_max=p["a_ref_max"],
        d_x_max=p["d_x_max"],
        d_v_max=p["d_v_max"],
    )
    ref_z = ReferenceTrackingZ(
        kT=p["kT"],
        g=p["g"],
        u_T_min=p["u_T_min"],
        u_T_max=p["u_T_max"],
        a_ref_max=p["a_ref_max_z"],
        d_z_max=p["d_x_max"],
        d_v_max=p["d_v_max"],
    )
    plan_x = PlannerTrackingX(
        n0=p["n0"],
        d1=p["d1"],
        d0=p["d0"],
        g=p["g"],
        u_max=u_max,
        b_max=p["b_max"],
        d_x_max=p["d_x_max"],
    )
    plan_z = PlannerTrackingZ(
        kT=p["kT"],
        g=p["g"],
        u_T_min=p["u_T_min"],
        u_T_max=p["u_T_max"],
        b_z_max=p["b_z_max"],
        d_z_max=p["d_x_max"],
    )
    planar = PlanarWorkspace(
        g=p["g"],
        theta_max=handover_set(p).theta_max,
        d_p_max=p["d_x_max"],
        d_v_max=p["d_v_max"],
    )
    vertical = VerticalWorkspace(
        a_z_min=-p["ac_az_max"], a_z_max=p["ac_az_max"], d_p_max=p["d_x_max"], d_v_max=p["d_v_max"]
    )
    return ref_x, ref_z, plan_x, plan_z, planar, vertical


def _settings(scheme: str, solver: dict | None = None):
    """The pipeline's solver settings for ``scheme``; ``solver``: the preset's "solver" fields
    (None or {}: `SolverSettings`' own)."""
    from hjreach.solver import SolverSettings

    rk = "rk3" if scheme == "weno5" else "rk2"
    return SolverSettings(scheme=scheme, integrator=rk, **(solver or {}))


def _say(progress: bool, msg: str) -> None:
    if progress:
        print(f"[quad10d] {msg}", flush=True)
