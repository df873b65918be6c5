"""The workspace map and the quadrotor's phi_safe in closed form (numpy only).

phi_safe is what the safe controller can hold (P2a), not merely free space. The SC
resets its double-integrator reference to the drone's position and velocity and brakes it to rest
along a straight line: with stop time t_s = max_i |v_i| / a_brake every horizontal axis decelerates
at a_i = -v_i / t_s (so |a_i| <= a_brake), and the reference moves along the segment

    p  ->  q = p + v * max_i |v_i| / (2 a_brake).

The drone tracks the reference within the TEB on each axis (an L-infinity box of half-width TEB),
so the state (p, v) is in phi_safe iff that segment, inflated by the TEB, misses every obstacle
(houses are full-height columns in the planar part) and stays in the map, and the speed is within
the grid's limit. The rest of a straight braking path is a straight braking path to the same stop
point, so the set is invariant under the braking SC (checked by rollouts in the tests). The vertical
part is the same in 1D: z -> z + v_z |v_z| / (2 a_brake_z) inflated by TEB_z within [ground, ceiling].

Margins are signed: > 0 inside phi_safe, < 0 outside, in metres (the speed term is
(v_max - |v|) x 1 s). The L-infinity distance from the segment to a box is exact (closed form over the
breakpoints of a convex piecewise-linear function of the path parameter).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ConfigError

DEFAULT_MAP_NAME = "maps/city.json"  # shipped as hjreach.data (artifacts/maps/city.json)


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned box obstacle, min/max corners (m)."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def to_dict(self) -> dict:
        return {"name": self.name, "min": list(self.lo), "max": list(self.hi)}


@dataclass(frozen=True)
class WorkspaceMap:
    """The flight volume [lo, hi] (m) and its box obstacles; `source` is the file it came from."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    obstacles: tuple[Obstacle, ...]
    source: str = ""
    description: str = ""

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "units": "m",
            "bounds": {"min": list(self.lo), "max": list(self.hi)},
            "obstacles": [o.to_dict() for o in self.obstacles],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @property
    def boxes_xy(self) -> np.ndarray:
        """(K, 2, 2) array: obstacle k's [[x_lo, y_lo], [x_hi, y_hi]] (full-height columns)."""
        if not self.obstacles:
            return np.zeros((0, 2, 2))
        return np.array([[o.lo[:2], o.hi[:2]] for o in self.obstacles], dtype=float)

    def inflated(self, pad: float) -> list[dict]:
        """Obstacles grown by `pad` on every side (the planner's padding), as dicts."""
        return [
            {"name": o.name, "min": [a - pad for a in o.lo], "max": [b + pad for b in o.hi]}
            for o in self.obstacles
        ]


def _vector3(value: Any, field: str, source: str) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(
            field, f"expected a list of 3 numbers [x, y, z], got {value!r}", source=source
        )
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(field, f"expected numbers, got {value!r}", source=source) from None
    if not all(math.isfinite(v) for v in out):
        raise ConfigError(field, f"entries must be finite, got {value!r}", source=source)
    return out  # type: ignore[return-value]


def map_from_dict(data: Any, source: str = "<dict>") -> WorkspaceMap:
    """Validate a parsed map; every problem raises ConfigError naming the field and the file."""
    if not isinstance(data, dict):
        raise ConfigError(
            "map", f"top level must be a JSON object, got {type(data).__name__}", source=source
        )
    bounds = data.get("bounds")
    if not isinstance(bounds, dict) or "min" not in bounds or "max" not in bounds:
        raise ConfigError(
            "bounds", 'missing; expected {"min": [x, y, z], "max": [x, y, z]}', source=source
        )
    lo = _vector3(bounds["min"], "bounds.min", source)
    hi = _vector3(bounds["max"], "bounds.max", source)
    if any(a >= b for a, b in zip(lo, hi)):
        raise ConfigError(
            "bounds", f"min {list(lo)} must be < max {list(hi)} on every axis", source=source
        )
    raw = data.get("obstacles", [])
    if not isinstance(raw, list):
        raise ConfigError(
            "obstacles", f"expected a list of boxes, got {type(raw).__name__}", source=source
        )
    obstacles = []
    for i, item in enumerate(raw):
        where = f"obstacles[{i}]"
        if not isinstance(item, dict) or "min" not in item or "max" not in item:
            raise ConfigError(
                where,
                f'expected {{"name", "min": [x,y,z], "max": [x,y,z]}}, got {item!r}',
                source=source,
            )
        olo = _vector3(item["min"], f"{where}.min", source)
        ohi = _vector3(item["max"], f"{where}.max", source)
        if any(a >= b for a, b in zip(olo, ohi)):
            raise ConfigError(
                where, f"min {list(olo)} must be < max {list(ohi)} on every axis", source=source
            )
        if any(b <= l or a >= h for a, b, l, h in zip(olo, ohi, lo, hi)):
            raise ConfigError(
                where, f"box {list(olo)}-{list(ohi)} lies outside the map bounds", source=source
            )
        obstacles.append(Obstacle(str(item.get("name", f"obstacle_{i}")), olo, ohi))
    return WorkspaceMap(
        name=str(data.get("name", Path(source).stem)),
        lo=lo,
        hi=hi,
        obstacles=tuple(obstacles),
        source=str(source),
        description=str(data.get("description", "")),
    )


def load_map(path: str | Path | None = None) -> WorkspaceMap:
    """Read a map JSON file (default artifacts/maps/city.json); ConfigError naming the file if bad."""
    if path is None:
        from hjreach.resources import data_file

        path = data_file(DEFAULT_MAP_NAME)
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(
            "map", f"cannot read the file ({exc.strerror or exc})", source=path
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            "map", f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", source=path
        ) from None
    return map_from_dict(data, source=str(path))


# ---------------------------------------------------------------------------------------------
# braking paths and the closed-form phi_safe


@dataclass(frozen=True)
class SafeSetSpec:
    """What phi_safe depends on: TEBs (m), braking accelerations (m/s^2), speed limits (m/s)."""

    teb_xy: float
    teb_z: float
    a_brake_xy: float
    a_brake_z: float
    v_max_xy: float
    v_max_z: float


def stop_offset_planar(v: np.ndarray, a_brake: float) -> np.ndarray:
    """Straight-line braking offset q - p = v max_i|v_i| / (2 a_brake) (m); v shape (..., 2)."""
    v = np.asarray(v, dtype=float)
    return v * np.max(np.abs(v), axis=-1, keepdims=True) / (2.0 * a_brake)


def braking_state_planar(
    p: np.ndarray, v: np.ndarray, a_brake: float, t: float
) -> tuple[np.ndarray, np.ndarray]:
    """Reference (p, v) after braking for t seconds along the straight line (rest after t_s)."""
    p, v = np.asarray(p, float), np.asarray(v, float)
    vmax = np.max(np.abs(v), axis=-1, keepdims=True)
    ts = vmax / a_brake
    tt = np.minimum(t, ts)
    with np.errstate(invalid="ignore", divide="ignore"):
        acc = np.where(ts > 0, -v / np.where(ts > 0, ts, 1.0), 0.0)
    return p + v * tt + 0.5 * acc * tt**2, v + acc * tt


def _segment_box_linf(p: np.ndarray, s: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min over t in [0,1] of the L-infinity distance from p + t s to the box [lo, hi] (2D).

    f(t) = max(0, lo_x - x(t), x(t) - hi_x, lo_y - y(t), y(t) - hi_y) is convex piecewise linear,
    so its minimum over [0, 1] is at t = 0, t = 1 or a crossing of two of its five pieces.
    p, s: (..., 2); lo, hi: (2,). Returns (...).
    """
    # pieces g_k(t) = c_k + m_k t
    c = np.stack(
        [
            np.zeros(p.shape[:-1]),
            lo[0] - p[..., 0],
            p[..., 0] - hi[0],
            lo[1] - p[..., 1],
            p[..., 1] - hi[1],
        ],
        axis=-1,
    )
    m = np.stack([np.zeros(p.shape[:-1]), -s[..., 0], s[..., 0], -s[..., 1], s[..., 1]], axis=-1)
    cands = [np.zeros(p.shape[:-1]), np.ones(p.shape[:-1])]
    for i in range(5):
        for j in range(i + 1, 5):
            dm = m[..., i] - m[..., j]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(
                    np.abs(dm) > 1e-15,
                    (c[..., j] - c[..., i]) / np.where(np.abs(dm) > 1e-15, dm, 1.0),
                    0.0,
                )
            cands.append(np.clip(t, 0.0, 1.0))
    ts = np.stack(cands, axis=-1)  # (..., 12)
    vals = np.max(c[..., None, :] + m[..., None, :] * ts[..., :, None], axis=-1)
    return np.min(vals, axis=-1)


def planar_margin(
    states: np.ndarray, wmap: WorkspaceMap, spec: SafeSetSpec, *, chunk: int = 1 << 18
) -> np.ndarray:
    """Signed phi_safe margin of planar states (..., 4) = (p_x, p_y, v_x, v_y); > 0 inside (m).

    min of: clearance of the TEB-inflated braking segment from every column (L-inf distance - TEB),
    its distance inside the map shrunk by the TEB, and v_max - max|v| (x 1 s).
    """
    states = np.asarray(states, dtype=float)
    shape = states.shape[:-1]
    flat = states.reshape(-1, 4)
    out = np.empty(flat.shape[0])
    lo, hi = np.asarray(wmap.lo[:2]), np.asarray(wmap.hi[:2])
    boxes = wmap.boxes_xy
    for start in range(0, flat.shape[0], chunk):
        x = flat[start : start + chunk]
        p, v = x[:, :2], x[:, 2:]
        s = stop_offset_planar(v, spec.a_brake_xy)
        q = p + s
        m = (
            np.minimum(
                np.min(np.minimum(p - lo, hi - p), axis=-1),
                np.min(np.minimum(q - lo, hi - q), axis=-1),
            )
            - spec.teb_xy
        )
        m = np.minimum(m, spec.v_max_xy - np.max(np.abs(v), axis=-1))
        for box in boxes:
            m = np.minimum(m, _segment_box_linf(p, s, box[0], box[1]) - spec.teb_xy)
        out[start : start + chunk] = m
    return out.reshape(shape)


def vertical_margin(states: np.ndarray, wmap: WorkspaceMap, spec: SafeSetSpec) -> np.ndarray:
    """Signed phi_safe margin of vertical states (..., 2) = (z, v_z); > 0 inside (m).

    The braking path z -> z + v_z|v_z| / (2 a_brake_z), inflated by TEB_z, within [ground, ceiling],
    and v_max_z - |v_z| (x 1 s).
    """
    states = np.asarray(states, dtype=float)
    z, vz = states[..., 0], states[..., 1]
    zs = z + vz * np.abs(vz) / (2.0 * spec.a_brake_z)
    ground, ceiling = wmap.lo[2], wmap.hi[2]
    m = (
        np.minimum(np.minimum(z - ground, ceiling - z), np.minimum(zs - ground, ceiling - zs))
        - spec.teb_z
    )
    return np.minimum(m, spec.v_max_z - np.abs(vz))


def phi_safe(
    position: np.ndarray, velocity: np.ndarray, wmap: WorkspaceMap, spec: SafeSetSpec
) -> np.ndarray:
    """phi_safe for full states: position (..., 3), velocity (..., 3) -> bool (...)."""
    position, velocity = np.asarray(position, float), np.asarray(velocity, float)
    planar = np.concatenate([position[..., :2], velocity[..., :2]], axis=-1)
    vertical = np.stack([position[..., 2], velocity[..., 2]], axis=-1)
    return (planar_margin(planar, wmap, spec) > 0) & (vertical_margin(vertical, wmap, spec) > 0)


def planar_margin_lipschitz(spec: SafeSetSpec) -> tuple[float, float, float, float]:
    """Per-axis Lipschitz bounds of `planar_margin` on |v| <= v_max_xy (m per unit of each axis).

    The margin is a min of 1-Lipschitz functions of the segment endpoints (L-inf), so it moves by
    at most max(|dp|, |dp + dq_offset|); d(offset)/dv is bounded by 2 v_max / (2 a) = v_max / a per
    component plus the cross term, so by 2 v_max / a_brake. The speed term has slope 1.
    """
    lv = max(1.0, 2.0 * spec.v_max_xy / spec.a_brake_xy)
    return (1.0, 1.0, lv, lv)


def default_map_path() -> Path:
    """The shipped default map (artifacts/maps/city.json in the source tree)."""
    from hjreach.resources import data_file

    return data_file(DEFAULT_MAP_NAME)
