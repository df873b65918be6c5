"""Lax-Friedrichs numerical Hamiltonian and its dissipation coefficients.

With one-sided gradients ``p^-`` and ``p^+`` (`hjreach.solver.upwind`) the time derivative of the
value in the solver's convention ``dV/dtau = H(x, grad V)`` is approximated by

    Hhat(x, p^-, p^+) = H(x, (p^- + p^+)/2) + sum_i alpha_i(x) (p^+_i - p^-_i) / 2

(Osher & Shu 1991; the ``+`` sign because tau is time-to-go: this is the usual
``H - alpha (p^+ - p^-)/2`` of the forward equation ``phi_t + H = 0`` with ``H -> -H``).
Monotone and stable when ``alpha_i >= max |dH/dp_i|`` over the gradients it is applied to, and
``dtau * sum_i alpha_i / dx_i <= CFL``.

* ``"global"`` (GLF, as ToolboxLS ``artificialDissipationGLF`` and hj_reachability's
  ``global_lax_friedrichs``): ``alpha_i(x) = dynamics.partial_bounds(x)_i``, the bound over all
  gradients, evaluated at each node; it depends on ``x`` only, so it is computed once per solve.
* ``"local"`` (LLF, ToolboxLS ``artificialDissipationLLF`` and hj_reachability's
  ``local_lax_friedrichs``): the bound at the node's own state ``x`` over the gradient box of the
  whole grid, ``[min_grid min(p^-, p^+), max_grid max(p^-, p^+)]`` per axis
  (``dynamics.local_partial_bounds``), recomputed every stage. Every gradient the scheme meets is
  in that box, so the scheme stays monotone.
* ``"local_local"`` (LLLF, ToolboxLS ``artificialDissipationLLLF``, hj_reachability's
  ``local_local_lax_friedrichs``): the bound over the node's own gradient box
  ``[min(p^-, p^+), max(p^-, p^+)]``; least dissipation near switching surfaces, but a
  neighbour's stencil may see gradients outside the node's box, so ToolboxLS calls it
  not guaranteed monotone.

Both local variants are never larger than the global one, so the CFL step from the global bound
stays valid.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

Array = Any

DISSIPATIONS = ("global", "local", "local_local")


def lax_friedrichs(
    h_avg: Array,
    left: Sequence[Array],
    right: Sequence[Array],
    alpha: Sequence[Array],
    halved: bool = False,
) -> Array:
    """``Hhat = H(avg) + sum_i alpha_i (p^+_i - p^-_i) / 2`` (arrays of the grid's shape);
    ``halved``: ``alpha`` holds ``alpha_i / 2`` already (the same values: halving is exact)."""
    out = h_avg
    for a, pl, pr in zip(alpha, left, right):
        out = out + (a if halved else 0.5 * a) * (pr - pl)
    return out


def cfl_step(alpha: Sequence[Array], spacing: Sequence[float], cfl: float):
    """The CFL-limited step ``dtau = cfl / max_x sum_i alpha_i(x) / dx_i`` (a jnp scalar)."""
    import jax.numpy as jnp

    rate = sum(a / d for a, d in zip(alpha, spacing))
    return cfl / jnp.maximum(jnp.max(rate), jnp.finfo(jnp.asarray(rate).dtype).tiny)
