"""The set of attitudes (theta, omega) a tilt-command contract can produce, per horizontal axis (numpy).

The 10D model's attitude loop per axis is linear and stable::

    d/dt theta = -d1 theta + omega
    d/dt omega = -d0 theta + n0 u,        |u| <= u_bar

Whatever publishes on the command topic (the AC, the SC, or both alternating as the DM switches), every
command lies in the topic's contract |u| <= u_bar, so from rest the attitude stays in the reachable set
R = {integral_0^t e^{A s} b u(t - s) ds : t >= 0, |u| <= u_bar}, and R is forward invariant. Its support
function is closed-form up to one integral, h_R(l) = u_bar * integral_0^inf |l^T e^{A s} b| ds, and
the intersection of the supporting half-planes in any set of directions contains R (an outer polygon).

This is the hand-over set of the tracking game: the SC's tracking value must be read over R, not over a
box assumed for the AC (FORMAT.md, "handover_level"), and the reach tables' AC acceleration is
g tan(max |theta| over R).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hjreach.errors import ConfigError

#: Relative inflation of every support value: covers the quadrature of the integral (trapezoid on
#: 40 000 steps over 30 slowest time constants; the change against a grid twice as fine is below 1e-6
#: relative, `tests/test_attitude.py`) and the tail beyond the horizon (e^{-30} of the total).
SUPPORT_INFLATION = 1e-3


@dataclass(frozen=True)
class AttitudeSet:
    """An outer polygon of the reachable attitudes: {z : normals @ z <= offsets} (z = (theta, omega))."""

    normals: np.ndarray  # (m, 2) unit vectors
    offsets: np.ndarray  # (m,)
    vertices: np.ndarray  # (m, 2) polygon vertices, counter-clockwise
    theta_max: float  # max |theta| over the polygon (rad)
    omega_max: float  # max |omega| over the polygon (rad/s)

    def contains(self, z: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Per point (..., 2): inside the polygon (within `tol` of each half-plane)."""
        z = np.asarray(z, float)
        return np.all(z @ self.normals.T <= self.offsets + tol, axis=-1)

    def excess(self, z: np.ndarray) -> np.ndarray:
        """max_i (n_i . z - o_i): <= 0 inside (a signed distance-like gauge, in rad-ish units)."""
        z = np.asarray(z, float)
        return np.max(z @ self.normals.T - self.offsets, axis=-1)

    def to_dict(self) -> dict:
        return {
            "normals": self.normals.tolist(),
            "offsets": self.offsets.tolist(),
            "theta_max": self.theta_max,
            "omega_max": self.omega_max,
        }


def _impulse_response(n0: float, d0: float, d1: float, steps: int = 40_000):
    A = np.array([[-d1, 1.0], [-d0, 0.0]])
    ev = np.linalg.eigvals(A)
    if not np.all(ev.real < 0):
        raise ConfigError("n0/d0/d1", f"the attitude loop is not stable (eigenvalues {ev})")
    horizon = 30.0 / float(np.min(-ev.real))
    ts = np.linspace(0.0, horizon, steps + 1)
    # e^{A t} b by exact one-step propagation (expm of A h via eigen/series: use scipy if present)
    h = ts[1] - ts[0]
    from scipy.linalg import expm

    step = expm(A * h)
    g = np.empty((steps + 1, 2))
    g[0] = (0.0, n0)
    for k in range(steps):
        g[k + 1] = step @ g[k]
    return ts, g


def zoh(n0: float, d0: float, d1: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The loop's exact zero-order-hold step: z_{k+1} = Ad z_k + Bd u_k over a period dt."""
    from scipy.linalg import expm

    A = np.array([[-d1, 1.0], [-d0, 0.0]])
    M = expm(np.block([[A, np.array([[0.0], [n0]])], [np.zeros((1, 3))]]) * dt)
    return M[:2, :2], M[:2, 2]


def _support_of(ts: np.ndarray, g: np.ndarray, directions: np.ndarray, u_bar: float) -> np.ndarray:
    """u_bar integral |l . g(s)| ds per row l, from an impulse response g sampled at ts (inflated)."""
    f = np.abs(np.asarray(directions, float) @ g.T)  # (m, K)
    return u_bar * np.trapezoid(f, ts, axis=1) * (1.0 + SUPPORT_INFLATION)


def support(n0: float, d0: float, d1: float, u_bar: float, directions: np.ndarray) -> np.ndarray:
    """h_R(l) = u_bar integral_0^inf |l . e^{A s} b| ds for each row l of `directions` (inflated)."""
    return _support_of(*_impulse_response(n0, d0, d1), directions, u_bar)


def reachable_attitudes(
    n0: float,
    d0: float,
    d1: float,
    u_bar: float,
    directions: int = 180,
    error: tuple[float, float] = (0.0, 0.0),
) -> AttitudeSet:
    """The outer polygon of R in `directions` evenly spread unit directions (see the module text).

    ``error`` = (e_theta, e_omega) grows R by the box |d theta| <= e_theta, |d omega| <= e_omega
    (a Minkowski sum: each support value gains e_theta |l_theta| + e_omega |l_omega|): the plant's
    attitude may differ from the model's by that much (an output error, sized on the plant).
    """
    if not (u_bar > 0 and math.isfinite(u_bar)):
        raise ConfigError("u_bar", f"must be a finite angle > 0 (rad), got {u_bar!r}")
    e = np.asarray(error, float)
    if e.shape != (2,) or not (np.all(np.isfinite(e)) and np.all(e >= 0)):
        raise ConfigError("error", f"must be two finite bounds >= 0 (rad, rad/s), got {error!r}")
    ang = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    # scale the omega axis so the directions are spread evenly in the polygon's own aspect ratio
    ts, g = _impulse_response(n0, d0, d1)
    scale = float(np.trapezoid(np.abs(g[:, 1]), ts) / max(np.trapezoid(np.abs(g[:, 0]), ts), 1e-12))
    raw = np.stack([np.cos(ang), np.sin(ang) / scale], axis=1)
    normals = raw / np.linalg.norm(raw, axis=1, keepdims=True)
    offsets = _support_of(ts, g, normals, u_bar) + np.abs(normals) @ e
    # consecutive half-plane intersections are the vertices (the normals are sorted by angle)
    order = np.argsort(np.arctan2(normals[:, 1], normals[:, 0]))
    normals, offsets = normals[order], offsets[order]
    verts = []
    for i in range(len(normals)):
        j = (i + 1) % len(normals)
        M = np.stack([normals[i], normals[j]])
        verts.append(np.linalg.solve(M, np.array([offsets[i], offsets[j]])))
    vertices = np.asarray(verts)
    return AttitudeSet(
        normals,
        offsets,
        vertices,
        float(np.max(np.abs(vertices[:, 0]))),
        float(np.max(np.abs(vertices[:, 1]))),
    )


def worst_command(
    n0: float, d0: float, d1: float, u_bar: float, direction: np.ndarray, dt: float, horizon: float
) -> np.ndarray:
    """The bang-bang command sequence (period dt) that drives l . z(horizon) to its maximum from rest.

    l . z(T) = sum_k u_k g_k with g_k = l . integral over period k of e^{A (T - s)} b ds, so the
    maximum over |u_k| <= u_bar is u_k = u_bar sign(g_k). Used to test that a hand-over level covers
    what a contract-abiding command sequence can do.
    """
    n = round(horizon / dt)
    # one period's effect of a unit command, then propagated to the end: g_k = l . Ad^(n-1-k) Bd
    Ad, Bd = zoh(n0, d0, d1, dt)
    back = np.empty(n)
    row = np.asarray(direction, float)
    for k in range(n):  # row = l . Ad^k, from the last period backwards
        back[k] = row @ Bd
        row = row @ Ad
    return u_bar * np.sign(back[::-1])


__all__ = [
    "SUPPORT_INFLATION",
    "AttitudeSet",
    "reachable_attitudes",
    "support",
    "worst_command",
    "zoh",
]
