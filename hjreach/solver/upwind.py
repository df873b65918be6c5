"""One-sided (upwind) first derivatives along one axis: first-order, ENO2 and WENO5.

Each scheme maps a padded array (``width`` ghost nodes each side of ``axis``, see
`hjreach.solver.boundary`) to ``(left, right)`` derivative arrays of the unpadded shape: ``left``
(``phi_x^-``) is biased to the lower side, ``right`` (``phi_x^+``) to the upper side (Osher &
Fedkiw, *Level Set Methods*, ch. 3). With ``d_k = (phi_{k+1} - phi_k) / dx`` the one-sided
differences ``D^- phi_i = d_{i-1}``, ``D^+ phi_i = d_i``:

* ``upwind1``: ``phi_x^- = D^- phi_i``, ``phi_x^+ = D^+ phi_i`` (first order, 1 ghost node);
* ``eno2``: ``phi_x^- = D^- phi_i + dx/2 * m(D^-D^+ phi_{i-1}, D^-D^+ phi_i)`` with ``m`` the
  argument of smaller magnitude (ties: the left one), mirrored for ``phi_x^+`` (2 ghost nodes);
* ``weno5``: Jiang & Shu's fifth-order WENO on ``v1..v5 = d_{i-3..i+1}`` (left) and
  ``d_{i+2..i-2}`` (right, reversed), smoothness indicators on the divided differences and
  ``eps = 1e-6`` as in ToolboxLS ``upwindFirstWENO5a`` and hj_reachability (3 ghost nodes).

Everything is whole-array slicing and arithmetic, so one XLA loop fusion evaluates the stencil.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
from jax import lax

Array = Any
WENO_EPS = 1e-6


def _diffs(padded: Array, axis: int, dx: float) -> Array:
    n = padded.shape[axis]
    return (
        lax.slice_in_dim(padded, 1, n, axis=axis) - lax.slice_in_dim(padded, 0, n - 1, axis=axis)
    ) / dx


def _shift(d: Array, axis: int, k: int, n: int) -> Array:
    """d[k : k + n] along axis."""
    return lax.slice_in_dim(d, k, k + n, axis=axis)


def upwind1(padded: Array, axis: int, dx: float) -> tuple[Array, Array]:
    n = padded.shape[axis] - 2
    d = _diffs(padded, axis, dx)  # d_k for padded index k; node i <-> padded i+1
    return _shift(d, axis, 0, n), _shift(d, axis, 1, n)


def eno2(padded: Array, axis: int, dx: float) -> tuple[Array, Array]:
    n = padded.shape[axis] - 4
    d = _diffs(padded, axis, dx)  # node i <-> padded i+2; D^- phi_i = d_{i+1}, D^+ phi_i = d_{i+2}
    dm, dp = _shift(d, axis, 1, n), _shift(d, axis, 2, n)
    # second differences (times dx): c_j = d_j - d_{j-1} at padded node j
    c_im1 = dm - _shift(d, axis, 0, n)  # D^-D^+ phi_{i-1} * dx
    c_i = dp - dm  # D^-D^+ phi_i * dx
    c_ip1 = _shift(d, axis, 3, n) - dp  # D^-D^+ phi_{i+1} * dx
    left = dm + 0.5 * jnp.where(jnp.abs(c_im1) <= jnp.abs(c_i), c_im1, c_i)
    right = dp - 0.5 * jnp.where(jnp.abs(c_i) <= jnp.abs(c_ip1), c_i, c_ip1)
    return left, right


def _weno5_side(v1, v2, v3, v4, v5):
    p1 = v1 / 3 - 7 * v2 / 6 + 11 * v3 / 6
    p2 = -v2 / 6 + 5 * v3 / 6 + v4 / 3
    p3 = v3 / 3 + 5 * v4 / 6 - v5 / 6
    s1 = (13 / 12) * (v1 - 2 * v2 + v3) ** 2 + 0.25 * (v1 - 4 * v2 + 3 * v3) ** 2
    s2 = (13 / 12) * (v2 - 2 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2
    s3 = (13 / 12) * (v3 - 2 * v4 + v5) ** 2 + 0.25 * (3 * v3 - 4 * v4 + v5) ** 2
    r1, r2, r3 = s1 + WENO_EPS, s2 + WENO_EPS, s3 + WENO_EPS
    a1 = 0.1 / (r1 * r1)
    a2 = 0.6 / (r2 * r2)
    a3 = 0.3 / (r3 * r3)
    return (a1 * p1 + a2 * p2 + a3 * p3) / (a1 + a2 + a3)


def weno5(padded: Array, axis: int, dx: float) -> tuple[Array, Array]:
    n = padded.shape[axis] - 6
    d = _diffs(padded, axis, dx)  # node i <-> padded i+3; D^- phi_i = d_{i+2}
    s = [_shift(d, axis, k, n) for k in range(6)]  # s[k] = d_{i+k}
    left = _weno5_side(s[0], s[1], s[2], s[3], s[4])
    right = _weno5_side(s[5], s[4], s[3], s[2], s[1])
    return left, right


SCHEMES: dict[str, tuple[Callable, int]] = {
    "upwind1": (upwind1, 1),
    "eno2": (eno2, 2),
    "weno5": (weno5, 3),
}
