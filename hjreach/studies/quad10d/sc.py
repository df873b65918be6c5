"""The safe controller the quad10d artifact was built for (FORMAT.md and synth/quad10d).

At take-over a double-integrator reference (p_ref, v_ref) is reset to the drone's measured position and
velocity, so the tracking state per axis starts at (x_r, v_r, θ, ω) = (0, 0, θ, ω). Then

1. **brake**: the reference decelerates along a straight line, a_ref = −a_ref_max v_ref / max_i |v_ref,i|
   (the largest horizontal axis at a_ref_max, the others proportionally: the closed-form braking path of
   φ_safe, `synth.workspace.braking_state_planar`), and vertically at a_ref_max_z, to rest;
2. **move**: at rest the reference moves slowly (`v_slow`, accelerations within a_ref_max) in a straight
   line to a hand-back point: the nearest point (on a 0.25 m lattice at the reference's altitude) where
   the artifact's PhiSafer holds at rest and whose straight segment from the reference lies in φ_safe at
   the slow speed. In the SC-only mission (`mission=True`) the point is instead the next waypoint,
   routed through the crossroads' centre (straight segments between the arms would cut the houses),
   at the same slow speed (one SC, one speed in both stacks; `v_mission` overrides it).
3. **track**: every SC period, per horizontal axis, where the tracking value
   V = tracking_value_xy(x_r, v_r, θ, ω) is at most ``smooth_level_xy`` (= c, the hand-over level) a
   smooth PD law θ_cmd = atan((−k_p x_r − k_d v_r)/g), clipped to the AC's tilt bound; elsewhere (and
   off the grid) the bang-bang table u = tracking_control_xy(x_r, v_r, θ, ω).
   Vertically likewise: where V_z ≤ ``smooth_level_z`` a PD thrust law u_T = (g − k_p z_r −
   k_d v_zr)/kT, elsewhere u_T = tracking_control_z(z_r, v_zr) (RotorPy's rotors lag 72 ms: a
   bang-bang thrust table at 100 Hz is not what the model's instant thrust assumes). Tables are looked up with `outside="clamp"`, commands
   saturated to the command topic's declared set. Why: FaSTrack's guarantee needs the optimal control
   only near the level set's edge, and bang-bang everywhere chatters at ±20° at rest, which keeps the
   attitude rate outside the hand-over set (and so outside PhiSafer's attitude gate) forever. Sound:
   from V ≤ c one held period of any command lifts V by at most the hold allowance (its bound holds
   for every input), to c + hold; from there the table's optimal control holds V ≤ c + 2 hold, and
   the artifact's TEB is sqrt(c + 2 hold) (FORMAT.md, "smooth_level_xy").

**Take-over detection.** A node steps whether or not it is in control (Figure 5) and is not told. The
plant publishes the command it held over the last interval (``quad10d/applied_cmd``); when that differs
from the SC's own last output, someone else (the AC) was in control, so a take-over happens now: the
reference is reset (while the AC flies, the disabled SC resets at every step, which costs nothing). An
episode counts once the SC sees its own command applied; its end (the hand-back) is detected the same
way, and its statistics are stored.

**Command set.** The SC publishes on the AC's topic (P1b). The topic admits the SC's set, the
tracking tables' bound (the artifact's ``sc_command_set``, ±u_max_deg = 20° by default); the AC is held
to its own, smaller contract (the artifact's input set, ±10°) by the module (``rta(..., ac_assumes=)``).
The hand-over level c of the tables is taken over every attitude the AC's contract can produce, and
PhiSafer hands back only inside that set, so the SC's wider tilt never leaves the AC a take-over
state that c did not cover (FORMAT.md, "attitude gate").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hjreach.errors import ConfigError
from hjreach.sets import Box


@dataclass(frozen=True)
class SCConfig:
    """SC tuning: slow speed (m/s) of the move to the hand-back point (and of the SC-only mission,
    unless ``v_mission`` is given), lattice (m), period (s), and the PD gains (1/s^2, 1/s) of the
    smooth law used deep inside the TEB's level set."""

    v_slow: float = 0.3
    v_mission: float | None = None
    lattice: float = 0.25
    period: float = 0.01
    mission: bool = False
    smooth_gains: tuple[float, float] = (1.0, 1.6)
    smooth_gains_z: tuple[float, float] = (2.0, 2.5)
    waypoints: tuple[tuple[float, float, float], ...] = ()
    hub: tuple[float, float, float] = (10.5, 10.0, 2.0)

    def __post_init__(self) -> None:
        if not self.v_slow > 0:
            raise ConfigError("v_slow", f"must be > 0 m/s, got {self.v_slow}")
        if self.v_mission is not None and not self.v_mission > 0:
            raise ConfigError("v_mission", f"must be > 0 m/s, got {self.v_mission}")
        if self.mission and len(self.waypoints) < 2:
            raise ConfigError("waypoints", "the SC-only mission needs at least 2 waypoints")


def rest_points(art, z: float, lattice: float) -> np.ndarray:
    """Points (x, y, z) of a square lattice over the planar tables' grid where the artifact's
    PhiSafer holds at rest (level, zero velocity): where the SC can hand back, and where a plan
    may send the drone (`hjreach.studies.patrol`)."""
    t = art.tables["v_kdelta_planar"].grid
    xs = np.arange(t.lo[0], t.hi[0] + 1e-9, lattice)
    ys = np.arange(t.lo[1], t.hi[1] + 1e-9, lattice)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    P = np.stack([X.ravel(), Y.ravel(), np.full(X.size, float(z))], axis=1)
    S = np.zeros((P.shape[0], len(art.axes)))
    S[:, [art.axes.index(a) for a in ("p_x", "p_y", "p_z")]] = P
    return P[np.asarray(art.phi_safer(S), bool)]


def brake_step(p: np.ndarray, v: np.ndarray, a: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Straight-line braking of a planar (or 1-D) double integrator over dt, stopping exactly at rest."""
    vm = float(np.max(np.abs(v))) if v.size else 0.0
    if vm == 0.0:
        return p.copy(), v.copy()
    ts = vm / a
    acc = -v / ts
    t = min(dt, ts)
    return p + v * t + 0.5 * acc * t * t, (v + acc * t) if t < ts else np.zeros_like(v)


class TrackingSC:
    """The SC as a node body (``init()``, ``step(state, inputs)``); see the module docstring."""

    def __init__(
        self,
        art,
        cfg: SCConfig,
        box: Box,
        *,
        state_topic: str,
        attitude_topic: str,
        applied_topic: str,
        cmd_topic: str,
        landing_topic: str | None = None,
        landing_kind: float = 1.0,
    ):
        self.art, self.cfg, self.box = art, cfg, box
        self.topics = (state_topic, attitude_topic, applied_topic, cmd_topic)
        # a plan topic (x, y, z, kind): while its kind is landing_kind, the spot is the move's goal
        self.landing = None if landing_topic is None else (landing_topic, float(landing_kind))
        p = art.params
        self.a_xy, self.a_z = float(p["a_ref_max"]), float(p["a_ref_max_z"])
        self.teb_xy, self.teb_z = float(art.scalars["teb_xy"]), float(art.scalars["teb_z"])
        ax = art.axes
        self._ip = [ax.index(a) for a in ("p_x", "p_y", "p_z")]
        self._iv = [ax.index(a) for a in ("v_x", "v_y", "v_z")]
        self._lo, self._hi = np.asarray(box.lo), np.asarray(box.hi)
        # the smooth law runs where V <= smooth_level_xy (= c): one held period of any command then
        # lifts V by at most the hold allowance, which the artifact's TEB counts (FORMAT.md); an
        # artifact without that scalar gets the bang-bang table everywhere
        self.c_smooth = float(art.scalars.get("smooth_level_xy", -np.inf))
        self.cz_smooth = float(art.scalars.get("smooth_level_z", -np.inf))
        self.kT = float(p["kT"])
        # within the AC's tilt contract, so that the attitude returns into the hand-over set
        self.theta_smooth = float(art.input_set.hi[0])
        self._cand: dict[float, np.ndarray] = {}

    # ------------------------------------------------------------------ state helpers
    def init(self) -> dict:
        return {
            "phase": "idle",
            "p_ref": None,
            "v_ref": None,
            "last_out": None,
            "goal": None,
            "route": [],
            "wp": 0,
            "t": 0.0,
            "episode": None,
            "episodes": [],
            "visits": [],
        }

    def _dm_state(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        s = np.zeros(len(self.art.axes))
        s[self._ip], s[self._iv] = p, v
        return s

    def _candidates(self, z: float) -> np.ndarray:
        """Lattice points (x, y, z) where PhiSafer holds at rest (cached per altitude)."""
        key = round(z, 1)
        if key not in self._cand:
            self._cand[key] = rest_points(self.art, key, self.cfg.lattice)
        return self._cand[key]

    def _segment_safe(self, a: np.ndarray, b: np.ndarray) -> bool:
        """φ_safe at the slow speed along the straight segment a -> b (every 0.1 m)."""
        d = b - a
        n = float(np.linalg.norm(d))
        if n < 1e-9:
            return bool(self.art.phi_safe(self._dm_state(a, np.zeros(3))))
        u = d / n * self.cfg.v_slow
        k = max(2, math.ceil(n / 0.1) + 1)
        pts = a[None, :] + np.linspace(0, 1, k)[:, None] * d[None, :]
        S = np.zeros((k, len(self.art.axes)))
        S[:, self._ip], S[:, self._iv] = pts, u
        return bool(np.all(self.art.phi_safe(S)))

    def handback_point(self, p: np.ndarray) -> np.ndarray:
        """Nearest PhiSafer-at-rest lattice point reachable in a straight φ_safe segment (else p)."""
        for z in (p[2], 2.0):
            c = self._candidates(z)
            if not c.size:
                continue
            order = np.argsort(np.linalg.norm(c - p[None, :], axis=1))
            for k in order[:200]:
                if self._segment_safe(p, c[k]):
                    return c[k].copy()
        return p.copy()

    def _mission_route(self, k: int) -> list[np.ndarray]:
        wps = np.asarray(self.cfg.waypoints, float)
        return [np.asarray(self.cfg.hub, float), wps[k % len(wps)]]

    # ------------------------------------------------------------------ the step
    def step(self, st: dict, inputs: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
        s_topic, att_topic, applied_topic, cmd_topic = self.topics
        st = dict(st)
        s = np.asarray(inputs[s_topic], float)
        p, v = s[self._ip], s[self._iv]
        att = np.asarray(inputs[att_topic], float)
        applied = np.asarray(inputs[applied_topic], float)
        dt = self.cfg.period
        in_control = st["last_out"] is not None and np.array_equal(applied, st["last_out"])
        if not in_control:
            if st["episode"] is not None and st["episode"]["confirmed"]:  # it ended: handed back
                st["episodes"] = [
                    *st["episodes"],
                    {**st["episode"], "t_end": st["t"], "handed_back": True},
                ]
            st.update(
                phase="brake",
                p_ref=p.copy(),
                v_ref=v.copy(),
                goal=None,
                episode={
                    "t_start": st["t"],
                    "start": s.tolist(),
                    "attitude": att.tolist(),
                    "max_err_xy": 0.0,
                    "max_err_z": 0.0,
                    "confirmed": False,
                },
            )
        if self.landing is not None:  # a landing plan: the spot is where the slow move goes
            plan = np.asarray(inputs[self.landing[0]], float)
            spot = plan[:3] if plan[3] == self.landing[1] else None
            moving = st["phase"] in ("move", "rest")
            if spot is not None and moving and not np.array_equal(st["goal"], spot):
                st["goal"], st["phase"] = spot.copy(), "move"
        # the reference
        pr, vr = st["p_ref"], st["v_ref"]
        if st["phase"] == "brake":
            pxy, vxy = brake_step(pr[:2], vr[:2], self.a_xy, dt)
            pz, vz = brake_step(pr[2:], vr[2:], self.a_z, dt)
            pr, vr = np.concatenate([pxy, pz]), np.concatenate([vxy, vz])
            if not np.any(vr):
                st["phase"] = "move"
        elif st["phase"] == "move":
            if st["goal"] is None:
                if self.cfg.mission:
                    if not st["route"]:
                        st["route"] = self._mission_route(st["wp"])
                    st["goal"] = st["route"][0]
                else:
                    st["goal"] = self.handback_point(pr)
            pr, vr = self._move(pr, vr, st["goal"], dt)
            if np.linalg.norm(pr - st["goal"]) < 1e-6 and not np.any(vr):
                if self.cfg.mission:
                    st["route"] = st["route"][1:]
                    if not st["route"]:
                        st["visits"] = [
                            *st["visits"],
                            (st["t"], st["wp"] % len(self.cfg.waypoints)),
                        ]
                        st["wp"] += 1
                    st["goal"] = None
                else:
                    st["phase"] = "rest"
        st["p_ref"], st["v_ref"] = pr, vr
        # the tracker
        err = p - pr
        verr = v - vr
        ux = self._axis_command(err[0], verr[0], att[0], att[2])
        uy = self._axis_command(err[1], verr[1], att[1], att[3])
        uT = self._thrust_command(err[2], verr[2])
        cmd = np.clip(np.array([ux, uy, uT]), self._lo, self._hi)
        ep = dict(st["episode"])
        ep["confirmed"] = ep["confirmed"] or in_control
        ep["max_err_xy"] = max(ep["max_err_xy"], float(np.max(np.abs(err[:2]))))
        ep["max_err_z"] = max(ep["max_err_z"], float(abs(err[2])))
        st["episode"] = ep
        st["last_out"] = cmd
        st["t"] += dt
        return st, {cmd_topic: cmd}

    def _axis_command(self, e: float, ev: float, th: float, om: float) -> float:
        """Tilt command for one horizontal axis: a smooth PD law deep inside the TEB's level set, the
        bang-bang table near its edge (see `SCConfig.smooth_gains` and the module text)."""
        x = [e, ev, th, om]
        if np.isfinite(self.c_smooth):
            v = float(self.art.value("tracking_value_xy", x))
            if v <= self.c_smooth:  # NaN (off the grid) fails this: the table decides there
                kp, kd = self.cfg.smooth_gains
                a = -kp * e - kd * ev
                return float(np.clip(math.atan(a / 9.81), -self.theta_smooth, self.theta_smooth))
        return float(self.art.control(x, "tracking_control_xy", outside="clamp")[0])

    def _thrust_command(self, e: float, ev: float) -> float:
        """Thrust command: a smooth PD law where V_z <= smooth_level_z, else the bang-bang table."""
        x = [e, ev]
        if np.isfinite(self.cz_smooth):
            v = float(self.art.value("tracking_value_z", x))
            if v <= self.cz_smooth:
                kp, kd = self.cfg.smooth_gains_z
                return float((9.81 - kp * e - kd * ev) / self.kT)
        return float(self.art.control(x, "tracking_control_z", outside="clamp")[0])

    def _move(self, pr: np.ndarray, vr: np.ndarray, goal: np.ndarray, dt: float):
        """Reference step toward goal: speed toward it <= min(v_slow, sqrt(2 a d)), |Δv_i| <= a dt."""
        d = goal - pr
        n = float(np.linalg.norm(d))
        a = min(self.a_xy, self.a_z)
        if n < 1e-9:
            return goal.copy(), np.zeros(3)
        vmax = self.cfg.v_slow
        if self.cfg.mission and self.cfg.v_mission is not None:
            vmax = self.cfg.v_mission
        speed = min(vmax, math.sqrt(2 * a * n))
        v_want = d / n * speed
        dv = np.clip(v_want - vr, -a * dt, a * dt)
        v_new = vr + dv
        step = (vr + v_new) / 2 * dt
        if float(np.linalg.norm(step)) >= n or (n < 1e-3 and float(np.linalg.norm(v_new)) < a * dt):
            return goal.copy(), np.zeros(3)
        return pr + step, v_new


def finished_episodes(st: Mapping, t_end: float) -> list[dict]:
    """Closed episodes plus the open one (``handed_back`` False), from the SC's final local state."""
    eps = list(st.get("episodes", []))
    if st.get("episode") is not None and st["episode"].get("confirmed"):
        eps.append({**st["episode"], "t_end": t_end, "handed_back": False})
    return eps


def handover_states(episodes: Sequence[Mapping]) -> np.ndarray:
    """(θ_x, θ_y, ω_x, ω_y) at each take-over."""
    return np.array([e["attitude"] for e in episodes], float).reshape(-1, 4)
