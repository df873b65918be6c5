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
  ``eps = 1e-6`` as in ToolboxLS ``upwindFirstWENO5a`` and hj_reachability (3 ghost nodes);
  each window's indicators serve both sides (`weno5`).

Everything is whole-array slicing and arithmetic, so an XLA loop fusion evaluates each stencil.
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


def weno5(padded: Array, axis: int, dx: float) -> tuple[Array, Array]:
    """Both WENO5 derivatives from one pass over the five-difference windows.

    The left-biased derivative at node i + 1 and the right-biased one at node i read the same
    window ``w = d_{i-2..i+2}`` (reversed for the right one), so their three smoothness indicators
    are the same three numbers (beta_1 of one is beta_3 of the other, beta_2 is shared): each
    window's indicators and weights are written once and both weighted sums are formed from them
    (Jiang & Shu's scheme unchanged; 94 operations per window against 130 for two sides apart).
    Whether the sharing survives compilation is XLA's choice: inside the solver's stage it fuses
    everything into one pass and evaluates each window for both nodes that read it (no memory
    traffic for the windows, no saving of operations; benchmarks/README.md, 2026-12-24 night).
    The optimization barrier on the two window arrays keeps them apart when this is called on
    its own."""
    n = padded.shape[axis] - 6
    d = _diffs(padded, axis, dx)  # node i <-> padded i+3; D^- phi_i = d_{i+2}
    v1, v2, v3, v4, v5 = (_shift(d, axis, k, n + 1) for k in range(5))  # window w: d_{w..w+4}
    b1 = (13 / 12) * (v1 - 2 * v2 + v3) ** 2 + 0.25 * (v1 - 4 * v2 + 3 * v3) ** 2
    b2 = (13 / 12) * (v2 - 2 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2
    b3 = (13 / 12) * (v3 - 2 * v4 + v5) ** 2 + 0.25 * (3 * v3 - 4 * v4 + v5) ** 2
    q1, q2, q3 = (1.0 / ((b + WENO_EPS) * (b + WENO_EPS)) for b in (b1, b2, b3))
    a1, a2, a3 = 0.1 * q1, 0.6 * q2, 0.3 * q3  # left-biased, at node w
    left = (
        a1 * (v1 / 3 - 7 * v2 / 6 + 11 * v3 / 6)
        + a2 * (-v2 / 6 + 5 * v3 / 6 + v4 / 3)
        + a3 * (v3 / 3 + 5 * v4 / 6 - v5 / 6)
    ) / (a1 + a2 + a3)
    c1, c2, c3 = 0.1 * q3, 0.6 * q2, 0.3 * q1  # right-biased, at node w - 1 (window reversed)
    right = (
        c1 * (v5 / 3 - 7 * v4 / 6 + 11 * v3 / 6)
        + c2 * (-v4 / 6 + 5 * v3 / 6 + v2 / 3)
        + c3 * (v3 / 3 + 5 * v2 / 6 - v1 / 6)
    ) / (c1 + c2 + c3)
    left, right = lax.optimization_barrier((left, right))
    return _shift(left, axis, 0, n), _shift(right, axis, 1, n)


SCHEMES: dict[str, tuple[Callable, int]] = {
    "upwind1": (upwind1, 1),
    "eno2": (eno2, 2),
    "weno5": (weno5, 3),
}
