"""The model's per-node terms, evaluated once per solve and kept only along the axes they vary on.

A stage of the solver reads, besides the value and its one-sided derivatives, the model's terms
at every node: the dissipation coefficients ``alpha_i(x)`` (global Lax-Friedrichs) and, for an
`AffineDynamics` with its closed-form Hamiltonian, the drift ``f(x)`` and the input matrices
``G(x)``, ``D(x)``. Left to XLA, these are hoisted out of the stepping loop as grid-sized arrays
that the stage's last pass reads back from memory every stage (on Air3D 101^3 that pass read 8
such arrays and the nodes' coordinates beside the 6 one-sided derivatives and 2 values, and took
about a third of the stage; with the terms reduced, XLA fuses the whole stage into one pass
after the ghost-cell copies: `benchmarks/stage_profile.py`).

Most terms vary along few axes: Air3D's drift depends on the heading alone, its control column on
x or y alone, several entries are constants. `node_terms` evaluates every term at the nodes once
per compiled program and keeps each with a length-1 axis wherever its values do not change along
that axis, compared bit for bit, so broadcasting it back gives the very values the stage would
compute at every node. The stage broadcasts them from constants of a few KB (read from cache).
A term that varies along nearly every axis (reduced to more than 1/8 of the grid, or to more
than `MAX_VALUES`) is left to the stage to compute from the nodes, as before.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import jax
import numpy as np

from hjreach.grid import Grid
from hjreach.solver import grid_ops
from hjreach.solver.system import AffineDynamics, Dynamics

#: Largest grid (points) whose terms are evaluated ahead of the loop; a larger one keeps the
#: stage's own evaluation (the evaluation holds one group of terms, e.g. G, at every node).
MAX_POINTS = 2**24
#: A reduced term is kept only if it has at most this fraction of the grid's points and at most
#: MAX_VALUES values (it is compiled into the program as a constant).
MAX_FRACTION = 1 / 8
MAX_VALUES = 2**18


@dataclass(frozen=True, eq=False)
class NodeTerms:
    """Reduced terms: numpy arrays of the grid's rank with length-1 axes where a term does not
    vary, or None where the stage computes the term itself.

    half_alpha: ``alpha_i / 2`` per axis (the Lax-Friedrichs factor; halving is exact in binary),
        or None when the solve's dissipation is not the global one (it bounds its own).
    f, g, d: the drift (n entries) and the input matrices as rows of entries, for an
        `AffineDynamics` that keeps its own Hamiltonian (else None; ``d`` None without a
        disturbance).
    """

    half_alpha: tuple | None
    f: tuple | None
    g: tuple | None
    d: tuple | None


def reduce_axes(a: np.ndarray) -> np.ndarray:
    """``a`` with every axis along which it does not vary (bit for bit) cut to length 1, so that
    ``np.broadcast_to(reduce_axes(a), a.shape)`` is ``a`` exactly."""
    a = np.asarray(a)
    bits = a.view(np.dtype(f"u{a.dtype.itemsize}"))
    for i in range(a.ndim):
        first = np.take(bits, [0], axis=i)
        if bits.shape[i] > 1 and np.array_equal(bits, np.broadcast_to(first, bits.shape)):
            bits = first
    return bits.view(a.dtype)


def affine_hamiltonian(dynamics: Dynamics) -> bool:
    """True when the model's Hamiltonian is `AffineDynamics`' closed form of its terms."""
    return isinstance(dynamics, AffineDynamics) and (
        type(dynamics).hamiltonian is AffineDynamics.hamiltonian
    )


@functools.lru_cache(maxsize=4)
def node_terms(
    dynamics: Dynamics, grid: Grid, dtype: str, fill: int, alpha: bool = True
) -> NodeTerms | None:
    """The reduced terms of a model on a grid in ``dtype`` (its innermost axis with ``fill``
    lane slots, `grid_ops.states`); ``alpha``: also the global LF coefficients. None for a grid
    above `MAX_POINTS`, or when there is nothing to evaluate (no ``alpha`` and a model with its
    own Hamiltonian). Evaluated once per argument tuple, also when called inside a trace."""
    shape = grid.shape[:-1] + (grid.shape[-1] + fill,)
    points = math.prod(shape)
    affine = affine_hamiltonian(dynamics)
    if points > MAX_POINTS or not (alpha or affine):
        return None
    nd = grid.ndim
    has_d = affine and dynamics._infos()[1] is not None

    def keep(a):
        r = reduce_axes(a)
        return r if r.size <= max(1, min(points * MAX_FRACTION, MAX_VALUES)) else None

    def at_nodes(fn):
        """``fn`` at every node, reduced entry by entry: one group of terms at a time, each
        compiled and run as a program of its own (also when called inside a trace: evaluated
        primitive by primitive instead, a sum of constants can round differently from the
        stage's program)."""

        def run():
            xs = grid_ops.states(grid, dtype, fill)
            return grid_ops.gridmap(fn, nd)(xs).astype(dtype)

        vals = np.asarray(jax.jit(run).lower().compile()())
        if vals.ndim == nd + 1:
            return tuple(keep(vals[..., i]) for i in range(vals.shape[-1]))
        return tuple(
            tuple(keep(vals[..., i, j]) for j in range(vals.shape[-1]))
            for i in range(vals.shape[-2])
        )

    return NodeTerms(
        half_alpha=at_nodes(lambda x: 0.5 * dynamics.partial_bounds(x)) if alpha else None,
        f=at_nodes(dynamics.drift) if affine else None,
        g=at_nodes(dynamics.control_matrix) if affine else None,
        d=at_nodes(dynamics.disturbance_matrix) if has_d else None,
    )
