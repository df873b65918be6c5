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
  written as the centre difference ``v3`` plus weighted corrections, each window's indicators
  serving both sides (`weno5`).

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

    Jiang & Shu's scheme, written as the centre difference plus weighted corrections. On a window
    ``v1..v5`` (five consecutive ``d_k``) with second differences ``A1 = v1 - 2 v2 + v3``,
    ``A2 = v2 - 2 v3 + v4``, ``A3 = v3 - 2 v4 + v5`` and ``Dl = v3 - v2``, ``Dr = v4 - v3``, the three
    candidate stencils are ``v3 + A1/3 + Dl/2``, ``v3 - A2/6 + Dr/2``, ``v3 - A3/6 + Dr/2`` (the
    textbook ``v1/3 - 7 v2/6 + 11 v3/6`` etc. rearranged) and the smoothness indicators
    ``13/12 A_k^2 + 1/4 B_k^2`` with ``B1 = A1 + 2 Dl``, ``B2 = v2 - v4``, ``B3 = A3 - 2 Dr``. The
    same numbers in exact arithmetic; in float32 the derivative is the centre difference plus a
    small rounded correction instead of a sum of three terms of up to 11/6 of it, so the solve's
    float32 answer is nearer its float64 one (Air3D 51^3: 4.4e-4 of the value range against 8.3e-4
    in the textbook form; benchmarks/README.md, 2026-12-24 late), in about 78 operations per
    window against 94.

    The left-biased derivative at node i + 1 and the right-biased one at node i read the same
    window ``d_{i-2..i+2}`` (reversed for the right one), so their indicators are the same three
    numbers (beta_1 of one is beta_3 of the other, beta_2 is shared) and are written once per
    window. Whether the sharing survives compilation is XLA's choice: inside the solver's stage it
    fuses everything into one pass and evaluates each window for both nodes that read it (no
    memory traffic for the windows, no saving of operations; benchmarks/README.md, 2026-12-24
    night). The optimization barrier on the two window arrays is for backends that honour one;
    XLA:CPU removes it before fusion (no barrier is left in its optimized HLO)."""
    n = padded.shape[axis] - 6
    d = _diffs(padded, axis, dx)  # node i <-> padded i+3; D^- phi_i = d_{i+2}
    v1, v2, v3, v4, v5 = (_shift(d, axis, k, n + 1) for k in range(5))  # window w: d_{w..w+4}
    a1_, a2_, a3_ = v1 - 2 * v2 + v3, v2 - 2 * v3 + v4, v3 - 2 * v4 + v5
    dl, dr = v3 - v2, v4 - v3
    b1 = (13 / 12) * (a1_ * a1_) + 0.25 * ((a1_ + 2 * dl) * (a1_ + 2 * dl))
    b2 = (13 / 12) * (a2_ * a2_) + 0.25 * ((v2 - v4) * (v2 - v4))
    b3 = (13 / 12) * (a3_ * a3_) + 0.25 * ((a3_ - 2 * dr) * (a3_ - 2 * dr))
    q1, q2, q3 = (1.0 / ((b + WENO_EPS) * (b + WENO_EPS)) for b in (b1, b2, b3))
    hl, hr, s2 = 0.5 * dl, 0.5 * dr, a2_ / 6
    w1, w2, w3 = 0.1 * q1, 0.6 * q2, 0.3 * q3  # left-biased, at node w
    left = v3 + (w1 * (a1_ / 3 + hl) + w2 * (hr - s2) + w3 * (hr - a3_ / 6)) / (w1 + w2 + w3)
    c1, c2, c3 = 0.1 * q3, 0.6 * q2, 0.3 * q1  # right-biased, at node w - 1 (window reversed)
    right = v3 + (c1 * (a3_ / 3 - hr) + c2 * (-hl - s2) + c3 * (-hl - a1_ / 6)) / (c1 + c2 + c3)
    left, right = lax.optimization_barrier((left, right))
    return _shift(left, axis, 0, n), _shift(right, axis, 1, n)


SCHEMES: dict[str, tuple[Callable, int]] = {
    "upwind1": (upwind1, 1),
    "eno2": (eno2, 2),
    "weno5": (weno5, 3),
}
