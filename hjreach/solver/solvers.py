"""Hamilton-Jacobi level-set solves: reachable sets and tubes, reach-avoid, max-cost, time-to-reach.

Conventions (stated once for the whole package)
-----------------------------------------------
* Time is a **positive horizon** ``tau >= 0`` (time-to-go). The value ``V(x, tau)`` solves

      dV/dtau = H(x, grad V),    V(x, 0) = l(x),     H(x, p) = opt_u opt_d p . f(x, u, d)

  where each player's ``opt`` is its ``control_mode`` / ``disturbance_mode`` (`hjreach.solver.system`).
* **Sign:** ``l(x) < 0`` inside the target set. The set at horizon ``tau`` is ``{V(., tau) <= 0}``.
  With ``control_mode="min"`` the control tries to reach the target (the set grows); with
  ``"max"`` it tries to stay out (the set is what it cannot avoid).
* Problem kinds (``kind=``):

  - ``"brs"`` backward reachable *set*: states that are in the target *at* time tau;
    ``dV/dtau = Hhat``.
  - ``"brt"`` backward reachable *tube*: states that hit the target *within* tau;
    ``dV/dtau = min(0, Hhat)`` (equivalently ``V <- min(V, l)``). For an avoid tube of a failure
    set take ``control_mode="max"``, ``disturbance_mode="min"``.
  - ``"reach_avoid"``: the tube that reaches the target while never entering the obstacle
    ``{o(x) < 0}``: ``dV/dtau = min(0, Hhat)`` then ``V <- max(V, -o)`` after every step
    (``V(., 0) = max(l, -o)``).
  - ``"max_cost"`` (FaSTrack): ``V(x) = opt sup_t cost(x(t))``; ``dV/dtau = Hhat`` then
    ``V <- max(V, cost)`` after every step (``cost`` defaults to ``l``, ``V(., 0) = max(l, cost)``).

  ``Hhat`` is the Lax-Friedrichs numerical Hamiltonian (`hjreach.solver.dissipation`) with one-sided
  gradients from `hjreach.solver.upwind` and ghost cells from `hjreach.solver.boundary`.
* ``solve_to_convergence`` runs one of the kinds until ``max |dV/dtau|`` over the interior (cells
  at least ``interior_margin`` nodes away from a non-periodic boundary, where extrapolated ghost
  values keep creeping) falls under ``tol``, measured as ``|V(tau + D) - V(tau)| / D`` over a
  check interval ``D`` of ``check_every`` steps.
* ``time_to_reach`` returns ``T(x) = inf {tau : V_brt(x, tau) <= 0}`` over a horizon (``np.inf``
  where never reached), the crossing located by linear interpolation in tau between steps, so
  ``T(x) <= tau  <=>  V(x, tau) <= 0`` up to the discretisation, and ``{T > t}`` is the set that
  stays out of the target for ``t``. With the players cooperating (both ``"min"``) and the target
  the failure set, this is the time-to-failure T(x) of artifacts/FORMAT.md.

Time stepping: the dissipation coefficients depend on ``x`` only (`Dynamics.partial_bounds`), so
the CFL step ``dtau = cfl / max_x sum_i alpha_i(x)/dx_i`` is computed once per solve; each interval
between requested output times takes full CFL steps and one shorter last step (the schedule of
ToolboxLS and hj_reachability), so every output time is hit exactly. The stepping between output
times is one jitted ``lax.fori_loop`` (no Python and no reductions in the loop); it is compiled
once per (dynamics, grid, settings, kind) and reused, and `enable_compilation_cache` keeps the
compiled program across processes. With ``sharding=`` (`hjreach.solver.sharding`) the same loop
runs on every block of a device mesh under `jax.shard_map` (halo layers by collective permutes,
the CFL bound and the convergence test reduced over the blocks); without it nothing changes.

A model in a few lines::

    @dataclass(frozen=True)
    class DoubleIntegrator(AffineDynamics):      # x' = v, v' = u, |u| <= 1
        control_mode = "min"                     # the control reaches the target
        disturbance_mode = "max"
        control_set = Box([-1.0], [1.0])

        def drift(self, x):
            return jnp.array([x[1], 0.0 * x[0]])

        def control_matrix(self, x):
            return jnp.array([[0.0], [1.0]])

    grid = Grid((-2.0, -2.0), (2.0, 2.0), (101, 101))
    l = np.linalg.norm(grid.states, axis=-1) - 0.2          # < 0 inside the target
    sol = solve(DoubleIntegrator(), grid, l, [0.5, 1.0, 2.0], kind="brt")
    T = time_to_reach(DoubleIntegrator(), grid, l, 3.0)     # np.inf where not reached in 3 s
"""

from __future__ import annotations

import functools
import math
import os
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from hjreach.errors import ConfigError, SolverError
from hjreach.grid import Grid
from hjreach.solver import boundary as _bc
from hjreach.solver import grid_ops
from hjreach.solver import sharding as _sh
from hjreach.solver import terms as _terms
from hjreach.solver.dissipation import DISSIPATIONS, lax_friedrichs
from hjreach.solver.sharding import Sharding
from hjreach.solver.system import AffineDynamics, Dynamics, check_partial_bounds
from hjreach.solver.time_integration import INTEGRATORS
from hjreach.solver.upwind import SCHEMES

Array = Any

KINDS = ("brs", "brt", "reach_avoid", "max_cost")
_DTYPES = ("float32", "float64")
VECTOR_WIDTHS = (128, 256, 512)


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path:
    """Turn on JAX's persistent compilation cache (default dir ``~/.cache/hjreach/jax``).

    Later processes that solve the same problem shape load the compiled program instead of
    recompiling it. Returns the cache directory.
    """
    p = Path(path) if path is not None else Path.home() / ".cache" / "hjreach" / "jax"
    p.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(p))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return p


@dataclass(frozen=True)
class SolverSettings:
    """Numerical scheme of a solve.

    scheme: ``"weno5"`` (5th order), ``"eno2"``, ``"upwind1"`` (`hjreach.solver.upwind`).
    dissipation: ``"global"`` (GLF), ``"local"`` (LLF: node's state, whole grid's gradient box) or
        ``"local_local"`` (LLLF: node's own gradient box) Lax-Friedrichs (`hjreach.solver.dissipation`).
    integrator: ``"rk3"``, ``"rk2"`` (TVD Runge-Kutta) or ``"euler"``.
    cfl: Courant number, ``0 < cfl <= 1`` (0.75 as ToolboxLS and hj_reachability).
    dtype: ``"float64"`` (default; enabled for the solve only) or ``"float32"`` (about half the
        memory, 1.4-1.9x faster on CPU; its round-off is amplified near non-periodic edges: the
        float32 - float64 gap over ``steps * 2^-24 * max|V|`` is 16-26 on the double-integrator
        avoid tube at 101^2-401^2 and 58 on Air3D 51^3, growing with refinement, hj_reachability
        alike; see benchmarks/README.md, "float32 drift").
    boundary: non-periodic ghost cells, ``"extrapolate_away"`` (default, ToolboxLS and
        hj_reachability's), ``"constant"`` (zero slope, the monotone closure: with float32 it
        keeps the double integrator's normalized gap below 1.3 under refinement, but it is worse
        on Air3D and loses the convergence order of the quad workspace BRTs; used by the quad
        FaSTrack max-cost solves) or ``"extrapolate"`` (plain linear), see `hjreach.solver.boundary`.
    vector_width: the widest vectors, in bits, that XLA:CPU's code generator may use in the
        stepping loops (LLVM's prefer-vector-width, passed as a compile option of those loops
        only): 512 (default) lets a machine with AVX-512 use its 16-float registers, one without
        keeps its widest; 256 is XLA's own default. Ignored off CPU. The same operations in the
        same order, so the same answer bit for bit. On this project's 2-core AVX-512 machine a
        stage on the quad 31^4 took 2.79 ms against 5.51 ms at 256 bits and 8 lanes (the
        defaults until then; `benchmarks/lanes_and_width.py`, benchmarks/README.md, 2026-12-25).
    lanes: an unsharded solve carries the grid's innermost axis padded to a whole number of
        vectors of this many nodes (`_lane_fill`: when the padding at most doubles the axis), the
        slots never read by a real node and dropped at the end; None (default): one vector,
        ``vector_width`` over the dtype's bits (16 float32 or 8 float64 nodes at 512); 1 turns
        it off. The answer is the same to round-off. A row that is not whole vectors leaves
        XLA:CPU a scalar remainder loop that costs up to ten times as much per node: at 512
        bits a stage on 31^3 x 13 took 2.15 ms padded to 16 against 15.39 ms unpadded
        (`benchmarks/lanes_and_width.py`, benchmarks/README.md, 2026-12-25).
    node_terms: evaluate the model's per-node terms (the global LF coefficients; an affine
        model's drift and input matrices) once per solve and keep each along the axes it varies
        on (`hjreach.solver.terms`), instead of the stage evaluating them at every node; False
        turns it off. Unsharded solves only. The same values, so the same answer up to the
        round-off of a transcendental evaluated in another XLA program (an ulp, which long
        float32 solves can amplify). With the shared WENO5 window, a stage on Air3D 101^3 and
        the quad 31^4 became 1.85x and 1.61x faster (`stage_profile.py`, benchmarks/README.md).
    """

    scheme: str = "weno5"
    dissipation: str = "global"
    integrator: str = "rk3"
    cfl: float = 0.75
    dtype: str = "float64"
    boundary: str = "extrapolate_away"
    vector_width: int = 512
    lanes: int | None = None
    node_terms: bool = True

    def __post_init__(self):
        for name, valid in (
            ("scheme", tuple(SCHEMES)),
            ("dissipation", DISSIPATIONS),
            ("integrator", tuple(INTEGRATORS)),
            ("dtype", _DTYPES),
            ("boundary", tuple(_bc.BOUNDARIES)),
        ):
            if getattr(self, name) not in valid:
                raise ConfigError(
                    f"SolverSettings.{name}",
                    f"got {getattr(self, name)!r}; valid: {', '.join(valid)}",
                )
        cfl = float(self.cfl)
        if not (0.0 < cfl <= 1.0):
            raise ConfigError("SolverSettings.cfl", f"must be in (0, 1], got {self.cfl}")
        object.__setattr__(self, "cfl", cfl)
        if self.vector_width not in VECTOR_WIDTHS:  # (True == 1 is not in it either)
            raise ConfigError(
                "SolverSettings.vector_width",
                f"got {self.vector_width!r}; valid: {', '.join(map(str, VECTOR_WIDTHS))} (bits)",
            )
        object.__setattr__(self, "vector_width", int(self.vector_width))
        if self.lanes is not None:
            if isinstance(self.lanes, bool) or not isinstance(self.lanes, (int, np.integer)):
                raise ConfigError(
                    "SolverSettings.lanes", f"must be None or an integer >= 1, got {self.lanes!r}"
                )
            if not 1 <= self.lanes <= 64:
                raise ConfigError("SolverSettings.lanes", f"must be in [1, 64], got {self.lanes}")
            object.__setattr__(self, "lanes", int(self.lanes))
        if not isinstance(self.node_terms, (bool, np.bool_)):
            raise ConfigError(
                "SolverSettings.node_terms", f"must be True or False, got {self.node_terms!r}"
            )
        object.__setattr__(self, "node_terms", bool(self.node_terms))

    @classmethod
    def with_accuracy(cls, accuracy: str, **kwargs) -> SolverSettings:
        """Presets: ``"low"`` (upwind1 + euler), ``"medium"`` (eno2 + rk2), ``"high"`` (weno5 + rk3)."""
        presets = {"low": ("upwind1", "euler"), "medium": ("eno2", "rk2"), "high": ("weno5", "rk3")}
        if accuracy not in presets:
            raise ConfigError("accuracy", f"got {accuracy!r}; valid: {', '.join(presets)}")
        scheme, integrator = presets[accuracy]
        return cls(scheme=scheme, integrator=integrator, **kwargs)


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of a solve.

    times: (k,) horizons tau (s) of the outputs; values: (k, *grid.shape) the value at each.
    status: ``"ok"``, ``"nan"`` (non-finite values appeared) or ``"not_converged"``.
    dt: the CFL step limit used (s); steps: number of time steps taken.
    converged / residual: `solve_to_convergence` only (residual = final max |dV/dtau| in the
    interior). time_to_reach: `time_to_reach` only (``T(x)``, ``np.inf`` where never reached).
    device_bytes: bytes the stepping loop's arrays (V, T, obstacle, cost) held on each of this
    process's devices, from their ``addressable_shards`` (XLA's stage temporaries come on top).
    sharding: how the grid was split (`hjreach.solver.sharding.ShardPlan`), None if it was not.
    """

    times: np.ndarray
    values: np.ndarray
    status: str
    kind: str
    grid: Grid
    settings: SolverSettings
    dt: float
    steps: int
    wall_time: float
    converged: bool | None = None
    residual: float | None = None
    time_to_reach: np.ndarray | None = field(default=None, repr=False)
    device_bytes: dict[str, int] | None = field(default=None, repr=False)
    sharding: _sh.ShardPlan | None = None

    @property
    def final(self) -> np.ndarray:
        return self.values[-1]


# ------------------------------------------------------------------------------------------------
# The program: a static description of what one step does (hashable: part of the jit cache key)
@dataclass(frozen=True)
class _Program:
    scheme: str
    dissipation: str
    integrator: str
    boundary: str
    tube: bool  # min(0, Hhat)
    obstacle: bool  # V <- max(V, -o)
    cost: bool  # V <- max(V, cost)
    track_ttr: bool  # carry T(x)
    dtype: str
    lanes: int = 1  # SolverSettings.lanes, resolved (`_prepare`)
    node_terms: bool = False  # SolverSettings.node_terms
    vector_width: int = 512  # SolverSettings.vector_width


def _lane_fill(grid: Grid, prog: _Program, plan=None) -> int:
    """Slots past the innermost axis's last node (`SolverSettings.lanes`): up to a whole number
    of ``lanes``-node vectors, when that at most doubles the axis. None under a sharded solve.
    (A periodic axis wraps ``width + fill`` ghost nodes, at most its ``n`` nodes plus the
    stencil's width.) Measured with `benchmarks/lanes_and_width.py` on Air3D 101 x 101 x n and
    the quad 31^3 x n, n from 13 to 101 (benchmarks/README.md, 2026-12-25): at 512 bits the
    padded stage was the faster for every n, by 1.08x (101 -> 112) to 7.6x (13 -> 16)."""
    n = grid.shape[-1]
    fill = -n % prog.lanes
    return fill if plan is None and fill <= n else 0


def _lanes(settings: SolverSettings) -> int:
    """`SolverSettings.lanes`, None resolved to one vector of the solve's dtype."""
    if settings.lanes is not None:
        return settings.lanes
    return settings.vector_width // (8 * np.dtype(settings.dtype).itemsize)


def _lane_pad(a, nd: int, fill: int):
    """``a`` (grid-shaped on its first ``nd`` axes) with ``fill`` slots appended to axis
    ``nd - 1``: copies of its first columns (finite, never read by a real node)."""
    if not fill or jnp.ndim(a) < nd:
        return a
    return jnp.concatenate([a, lax.slice_in_dim(a, 0, fill, axis=nd - 1)], axis=nd - 1)


def _lane_cut(a, nd: int, n: int):
    """``a`` without the slots `_lane_pad` appended (axis ``nd - 1`` cut to ``n``)."""
    return a if jnp.ndim(a) < nd else lax.slice_in_dim(a, 0, n, axis=nd - 1)


def _states(grid: Grid, dtype, plan, fill: int = 0):
    """The nodes (of this block, under a sharded solve); ``fill`` lane slots (`grid_ops.states`)."""
    if plan is not None:
        return _sh.local_states(grid, dtype, plan)
    return grid_ops.states(grid, dtype, fill)


def _alpha_grid(dynamics: Dynamics, grid: Grid, dtype, plan=None, fill: int = 0) -> list:
    """Global partial bounds at every node: list of ndim arrays of the grid's (block's) shape,
    with ``fill`` lane slots (`_states`)."""
    xs = _states(grid, dtype, plan, fill)
    b = _gridmap(dynamics.partial_bounds, grid.ndim)(xs).astype(dtype)
    return [b[..., i] for i in range(grid.ndim)]


_gridmap = grid_ops.gridmap


def _make_rhs(dynamics: Dynamics, grid: Grid, prog: _Program, alpha, plan=None):
    """``Hhat`` (``min(0, Hhat)`` for a tube) of a grid-shaped V; under a sharded solve
    (``plan``) of this block's V, with ghost cells from the neighbours (`sharding.pad`).
    Unsharded, V's innermost axis carries `_lane_fill` slots past its last node (`_lane_pad`;
    ``alpha`` too): the innermost axis's ghost cells are built from the real nodes, and the other
    axes' stencils do not mix columns, so no real node reads a slot."""
    scheme, width = SCHEMES[prog.scheme]
    dtype = jnp.dtype(prog.dtype)
    fill = _lane_fill(grid, prog, plan)
    xs = _states(grid, dtype, plan, fill)
    nd = grid.ndim
    n_in = grid.shape[-1]
    ham = _gridmap(dynamics.hamiltonian, nd)
    pads = []
    for i in range(nd):
        bc = _bc.periodic if grid.periodic[i] else _bc.BOUNDARIES[prog.boundary]
        split = plan.split(i) if plan is not None else None
        if split is not None:
            bc = functools.partial(
                _sh.pad,
                split=split,
                boundary=_bc.BOUNDARIES[prog.boundary],
                periodic=grid.periodic[i],
            )
        pads.append(bc)
    real = _sh.mask(grid, plan) if plan is not None else None

    def box(a, op):
        """The whole grid's min or max of a gradient component (real nodes only when sharded)."""
        if plan is None:
            return op(_lane_cut(a, nd, n_in) if fill else a)
        inf = jnp.inf if op is jnp.min else -jnp.inf
        local = op(a if real is None else jnp.where(real, a, inf))
        return _sh.all_min(local, plan) if op is jnp.min else lax.pmax(local, plan.names)

    def padded(v, i):
        if i < nd - 1 or not fill:
            return pads[i](v, i, width)
        # the real nodes' ghost cells, ``fill`` more on the right: the stencil's output then
        # has the slots' width too, and every array of the stage keeps whole vectors
        p = pads[i](lax.slice_in_dim(v, 0, n_in, axis=i), i, width + fill)
        return lax.slice_in_dim(p, fill, p.shape[i], axis=i)

    # the model's terms, reduced to the axes they vary on (`hjreach.solver.terms`); unsharded only
    terms = (
        _terms.node_terms(dynamics, grid, prog.dtype, fill, prog.dissipation == "global")
        if plan is None and prog.node_terms
        else None
    )
    affine = terms is not None and terms.f is not None

    def model_terms(shape):
        """(f, G, D) of the affine model at every node, as nested lists of grid-shaped entries:
        each a reduced term broadcast, or (a term varying along nearly every axis) the stage's
        own evaluation at the nodes."""
        full = {}

        def entry(reduced, name, idx):
            if reduced is not None:
                return jnp.broadcast_to(jnp.asarray(reduced), shape)
            if name not in full:
                full[name] = _gridmap(getattr(dynamics, name), nd)(xs)
            return full[name][(..., *idx)]

        def matrix(rows, name):
            if rows is None:
                return None
            return [[entry(a, name, (i, j)) for j, a in enumerate(r)] for i, r in enumerate(rows)]

        f = [entry(a, "drift", (i,)) for i, a in enumerate(terms.f)]
        return f, matrix(terms.g, "control_matrix"), matrix(terms.d, "disturbance_matrix")

    def rhs(v):
        left, right = [], []
        for i in range(nd):
            pl, pr = scheme(padded(v, i), i, grid.spacing[i])
            left.append(pl)
            right.append(pr)
        if affine:
            f, g, d = model_terms(v.shape)
            pavg = [(a + b) * 0.5 for a, b in zip(left, right)]
            h = dynamics.hamiltonian_of_terms(f, g, d, pavg).astype(dtype)
        else:
            pavg = jnp.stack([(a + b) * 0.5 for a, b in zip(left, right)], axis=-1)
            h = ham(xs, pavg).astype(dtype)
        if prog.dissipation in ("local", "local_local"):
            lo = [jnp.minimum(a, b) for a, b in zip(left, right)]
            hi = [jnp.maximum(a, b) for a, b in zip(left, right)]
            if prog.dissipation == "local":  # LLF: the whole grid's gradient box at every node
                lo = [jnp.broadcast_to(box(a, jnp.min), a.shape) for a in lo]
                hi = [jnp.broadcast_to(box(a, jnp.max), a.shape) for a in hi]
            b = _gridmap(dynamics.local_partial_bounds, nd)(
                xs, jnp.stack(lo, -1), jnp.stack(hi, -1)
            ).astype(dtype)
            alphas, halved = [b[..., i] for i in range(nd)], False
        elif terms is not None:  # global LF: alpha / 2, reduced
            alphas = [
                0.5 * alpha[i] if a is None else jnp.broadcast_to(jnp.asarray(a), v.shape)
                for i, a in enumerate(terms.half_alpha)
            ]
            halved = True
        else:
            alphas, halved = alpha, False
        out = lax_friedrichs(h, left, right, alphas, halved=halved)
        if prog.tube:
            out = jnp.minimum(out, 0.0)
        return out

    return rhs


def _compile_options(width: int) -> dict:
    """The XLA compile options of a stepping loop at `SolverSettings.vector_width` ``width``."""
    return {"xla_cpu_prefer_vector_width": width}


def _width_jit(fn, static_argnums: tuple[int, ...]):
    """``fn`` jitted once per `SolverSettings.vector_width`: ``_width_jit(fn, s)(width)`` is the
    jit whose programs XLA:CPU compiles with that prefer-vector-width (a compile option, so each
    width is a jit of its own; ``width`` is also in the `_Program` the loops take, so the
    persistent cache keys differ too)."""

    @functools.cache
    def at(width: int):
        return jax.jit(fn, static_argnums=static_argnums, compiler_options=_compile_options(width))

    return at


def _advance_impl(dynamics, grid, prog, v, ttr, tau0, n, dt_max, last, aux, plan=None):
    """``n`` steps from tau0: ``n - 1`` full CFL steps ``dt_max`` and a last one of ``last`` (the
    schedule of ToolboxLS and hj_reachability; `_schedule` computes ``n`` and ``last`` on the host
    in float64, so no step count is formed in the solve's dtype or in int32 arithmetic).
    With ``plan`` it runs on one block inside `shard_map` (`_advance_sharded`)."""
    dtype = jnp.dtype(prog.dtype)
    nd, fill = grid.ndim, _lane_fill(grid, prog, plan)
    alpha = _alpha_grid(dynamics, grid, dtype, plan, fill) if prog.dissipation == "global" else None
    rhs = _make_rhs(dynamics, grid, prog, alpha, plan)
    integrate = INTEGRATORS[prog.integrator]
    v, ttr = _lane_pad(v, nd, fill), _lane_pad(ttr, nd, fill)
    aux = {k: _lane_pad(a, nd, fill) for k, a in aux.items()}

    def body(k, carry):
        v, ttr = carry
        dt = jnp.where(k == n - 1, last, dt_max).astype(dtype)
        v_new = integrate(rhs, v, dt)
        if prog.obstacle:
            v_new = jnp.maximum(v_new, aux["neg_obstacle"])
        if prog.cost:
            v_new = jnp.maximum(v_new, aux["cost"])
        if prog.track_ttr:
            tau = tau0 + k.astype(dtype) * dt_max
            denom = v - v_new
            frac = jnp.clip(jnp.where(denom > 0, v / jnp.where(denom > 0, denom, 1), 1), 0, 1)
            ttr = jnp.where(jnp.isinf(ttr) & (v_new <= 0), tau + frac * dt, ttr)
        return v_new, ttr

    v, ttr = lax.fori_loop(0, n, body, (v, ttr))
    if not fill:  # (a sharded block's axis is shorter than the grid's: nothing to cut)
        return v, ttr
    return _lane_cut(v, nd, grid.shape[-1]), _lane_cut(ttr, nd, grid.shape[-1])


_advance = _width_jit(_advance_impl, (0, 1, 2))


def _block_specs(plan, prog, aux):
    blk, rep = plan.spec(), _sh.PartitionSpec()
    return blk, rep, (blk if prog.track_ttr else rep), {k: blk for k in aux}


def _advance_sharded_impl(plan, dynamics, grid, prog, v, ttr, tau0, n, dt_max, last, aux):
    """`_advance_impl` on every block of the plan's mesh (`hjreach.solver.sharding`)."""
    blk, rep, t_spec, a_spec = _block_specs(plan, prog, aux)
    f = functools.partial(_advance_impl, dynamics, grid, prog, plan=plan)
    return jax.shard_map(
        f,
        mesh=plan.mesh(),
        in_specs=(blk, t_spec, rep, rep, rep, rep, a_spec),
        out_specs=(blk, t_spec),
    )(v, ttr, tau0, n, dt_max, last, aux)


_advance_sharded = _width_jit(_advance_sharded_impl, (0, 1, 2, 3))


def _converge_impl(
    dynamics,
    grid,
    prog,
    v,
    step0,
    dt,
    n_total,
    check_every,
    tol,
    rtol,
    peak0,
    margin,
    max_checks,
    aux,
    plan=None,
):
    """Chunks of `check_every` steps until the interior rate is below both ``tol`` and ``rtol``
    times the largest rate seen so far (``peak``), or n_total steps, or max_checks chunks.
    With ``plan`` it runs on one block inside `shard_map`: the interior maxima are masked block
    maxima reduced over the mesh, so every block takes the same decision."""
    dtype = jnp.dtype(prog.dtype)
    dummy = jnp.zeros((), dtype)
    sl = tuple(
        slice(None) if p else slice(margin, n - margin) for p, n in zip(grid.periodic, grid.shape)
    )
    if plan is None:

        def interior_max(a, b=None):
            return jnp.max(jnp.abs(a[sl] - b[sl]) if b is not None else jnp.abs(a[sl]))

    else:
        inner = _sh.mask(grid, plan, margin)

        def interior_max(a, b=None):
            x = jnp.abs(a - b) if b is not None else jnp.abs(a)
            x = x if inner is None else jnp.where(inner, x, jnp.zeros((), x.dtype))
            return _sh.all_max(jnp.max(x), plan)

    def cond(c):
        _, step, _, _, done, checks = c
        return ~done & (step < n_total) & (checks < max_checks)

    def body(c):
        v, step, rate, peak, done, checks = c
        k = jnp.minimum(check_every, n_total - step)
        tau0 = step.astype(dtype) * dt
        v1, _ = _advance_impl(dynamics, grid, prog, v, dummy, tau0, k, dt, dt, aux, plan)
        span = k.astype(dtype) * dt
        rate = interior_max(v1, v) / span
        peak = jnp.maximum(peak, rate)
        # below the dtype's round-off of the values over the span: as stopped as it can be
        floor = 16 * jnp.finfo(dtype).eps * interior_max(v1) / span
        done = (rate < tol) & ((rate <= rtol * peak) | (rate <= floor))
        return v1, step + k, rate, peak, done, checks + 1

    init = (
        v,
        step0,
        jnp.asarray(jnp.inf, dtype),
        peak0,
        jnp.asarray(False),
        jnp.asarray(0, jnp.int32),
    )
    v, step, rate, peak, done, _ = lax.while_loop(cond, body, init)
    return v, step, rate, peak, done


_converge = _width_jit(_converge_impl, (0, 1, 2, 11))


def _converge_sharded_impl(plan, dynamics, grid, prog, v, *args):
    """`_converge_impl` on every block of the plan's mesh (scalars replicated)."""
    blk, rep, _, a_spec = _block_specs(plan, prog, args[-1])
    step0, dt, n_total, check_every, tol, rtol, peak0, margin, max_checks, aux = args

    def f(v, step0, dt, n_total, check_every, tol, rtol, peak0, max_checks, aux):
        return _converge_impl(
            dynamics,
            grid,
            prog,
            v,
            step0,
            dt,
            n_total,
            check_every,
            tol,
            rtol,
            peak0,
            margin,
            max_checks,
            aux,
            plan=plan,
        )

    return jax.shard_map(
        f,
        mesh=plan.mesh(),
        in_specs=(blk, *([rep] * 8), a_spec),
        out_specs=(blk, rep, rep, rep, rep),
    )(v, step0, dt, n_total, check_every, tol, rtol, peak0, max_checks, aux)


_converge_sharded = _width_jit(_converge_sharded_impl, (0, 1, 2, 3, 12))


# ------------------------------------------------------------------------------------------------
def _prepare(dynamics, grid, l, kind, settings, obstacle, cost, track_ttr=False):
    if not isinstance(grid, Grid):
        raise ConfigError("grid", f"expected hjreach.grid.Grid, got {type(grid).__name__}")
    if not isinstance(dynamics, Dynamics):
        raise ConfigError(
            "dynamics",
            "expected an hjreach.solver.system.Dynamics (or AffineDynamics) "
            f"subclass instance, got {type(dynamics).__name__}",
        )
    if settings is None:
        settings = SolverSettings()
    if not isinstance(settings, SolverSettings):
        raise ConfigError("settings", f"expected SolverSettings, got {type(settings).__name__}")
    if kind not in KINDS:
        raise ConfigError("kind", f"got {kind!r}; valid: {', '.join(KINDS)}")
    dynamics.check(grid.ndim)
    if not _derived_bounds(dynamics):
        check_partial_bounds(dynamics, grid)
    npdt = np.dtype(settings.dtype)

    def arr(name, a):
        if np.asarray(a).dtype == np.bool_:
            raise ConfigError(
                name,
                "is a boolean array; the solver needs a signed function, < 0 "
                "inside the set (e.g. a signed distance, or np.where(mask, -1.0, 1.0))",
            )
        a = np.asarray(a, dtype=np.float64)
        grid.check_values(a, name)
        if not np.all(np.isfinite(a)):
            raise ConfigError(
                name, f"must be finite everywhere ({np.sum(~np.isfinite(a))} non-finite entries)"
            )
        return a.astype(npdt)

    l = arr("l", l)
    aux = {}
    if kind == "reach_avoid" and obstacle is None:
        raise ConfigError(
            "obstacle", "kind='reach_avoid' needs an obstacle function o(x) (< 0 inside)"
        )
    if obstacle is not None:
        aux["neg_obstacle"] = -arr("obstacle", obstacle)
    if kind == "max_cost":
        aux["cost"] = arr("cost", cost) if cost is not None else l
    elif cost is not None:
        raise ConfigError("cost", f"only kind='max_cost' takes a cost (kind is {kind!r})")
    v0 = l
    if "neg_obstacle" in aux:
        v0 = np.maximum(v0, aux["neg_obstacle"])
    if "cost" in aux:
        v0 = np.maximum(v0, aux["cost"])
    prog = _Program(
        settings.scheme,
        settings.dissipation,
        settings.integrator,
        settings.boundary,
        tube=kind in ("brt", "reach_avoid"),
        obstacle="neg_obstacle" in aux,
        cost="cost" in aux,
        track_ttr=track_ttr,
        dtype=settings.dtype,
        lanes=_lanes(settings),
        node_terms=settings.node_terms,
        vector_width=settings.vector_width,
    )
    return settings, prog, v0, aux


def _derived_bounds(dynamics: Dynamics) -> bool:
    """True when the Hamiltonian and its partial bounds are both `AffineDynamics`' closed forms
    (bounds that hold by construction; any other pair is checked by `check_partial_bounds`)."""
    t = type(dynamics)
    return isinstance(dynamics, AffineDynamics) and all(
        getattr(t, name) is getattr(AffineDynamics, name)
        for name in ("hamiltonian", "partial_bounds", "local_partial_bounds")
    )


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _rate_sharded(plan, dynamics, grid, dtype, spacing):
    """``max_x sum_i alpha_i(x) / dx_i`` in float64 (alpha in the solve's dtype, as `_cfl_dt`
    computes it on the host), whether every bound is finite and whether one is negative: block
    reductions over the mesh, so no device holds more than its block of alpha. ``spacing`` is an
    argument, not a constant, so XLA divides as numpy does (by a constant it would multiply by
    the reciprocal, and the step would differ from the unsharded one in the last bit)."""

    def f(spacing):
        alpha = [a.astype(jnp.float64) for a in _alpha_grid(dynamics, grid, dtype, plan)]
        real = _sh.mask(grid, plan)

        def keep(x, fill):
            return x if real is None else jnp.where(real, x, fill)

        finite = jnp.stack([jnp.all(keep(jnp.isfinite(a), True)) for a in alpha]).all()
        negative = jnp.stack([jnp.any(keep(a < 0, False)) for a in alpha]).any()
        rate = jnp.max(keep(sum(a / spacing[i] for i, a in enumerate(alpha)), 0.0))
        return (
            _sh.all_max(rate, plan),
            _sh.all_min(finite.astype(jnp.int32), plan),
            lax.pmax(negative.astype(jnp.int32), plan.names),
        )

    rep = _sh.PartitionSpec()
    return jax.shard_map(f, mesh=plan.mesh(), in_specs=(rep,), out_specs=(rep, rep, rep))(spacing)


def _cfl_dt(dynamics, grid, prog, cfl, zero_step: float, plan=None) -> float:
    """The CFL step (s); ``zero_step`` where every partial bound is zero (H does not depend on
    grad V, so V is constant and any step is exact); NaN where a bound is not finite."""
    dtype = jnp.dtype(prog.dtype)
    if plan is None:
        alpha = jax.jit(_alpha_grid, static_argnums=(0, 1, 2))(dynamics, grid, dtype)
        alpha = [np.asarray(a, dtype=np.float64) for a in alpha]
        finite = all(np.all(np.isfinite(a)) for a in alpha)
        negative = finite and any(np.any(a < 0) for a in alpha)
    else:
        with jax.enable_x64(True):
            spacing = np.asarray(grid.spacing, np.float64)
            rate_j, finite_j, negative_j = _rate_sharded(plan, dynamics, grid, dtype, spacing)
        finite, negative = bool(finite_j), bool(negative_j)
    if not finite:
        return float("nan")
    if negative:
        raise ConfigError(
            f"{type(dynamics).__name__}.partial_bounds",
            "returned negative values (they bound |dH/dp_i| and must be >= 0)",
        )
    if plan is None:
        rate = np.max(sum(a / d for a, d in zip(alpha, grid.spacing)))
    else:
        rate = float(rate_j)
    if rate == 0.0:
        return float(zero_step)
    return float(cfl / rate)


MAX_STEPS = 2**31 - 1


def _schedule(span: float, dt_max: float) -> tuple[int, float]:
    """Steps ``n`` and last step length over ``span`` (float64, host): ``n - 1`` full CFL steps
    and one shorter last step landing on the end of the span; a remainder below 1e-4 dt_max
    (round-off of the requested times) is merged into the last full step."""
    if span <= 0:
        return 0, dt_max
    n_full = math.floor(span / dt_max)
    rest = span - n_full * dt_max
    if rest > dt_max * 1e-4 or n_full == 0:
        return n_full + 1, rest
    return n_full, dt_max + rest


def _check_steps(n: int, what: str, dt: float) -> None:
    if n > MAX_STEPS:
        raise ConfigError(
            what,
            f"needs {n:.3g} CFL steps of {dt:.3g} s, more than the {MAX_STEPS} "
            "one solve can count; shorten the horizon or use solve_to_convergence",
        )


def _x64(settings):
    return jax.enable_x64(settings.dtype == "float64")


def _check_times(times) -> np.ndarray:
    t = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if t.ndim != 1 or t.size == 0:
        raise ConfigError(
            "times", f"expected a non-empty 1-D list of horizons, got shape {t.shape}"
        )
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ConfigError("times", f"horizons must be finite and >= 0, got {t.tolist()}")
    if np.any(np.diff(t) < 0):
        raise ConfigError("times", f"horizons must be non-decreasing, got {t.tolist()}")
    return t


def _progress_bar(progress, total, desc):
    """`hjreach.progress.Bar` over the horizon in seconds (tqdm on a terminal, plain lines else)."""
    if not progress:
        return None
    from hjreach.progress import Bar

    return Bar(total, desc, unit="s")


def _nan_solution(grid, times, kind, dynamics, dt, throw):
    msg = (
        f"the CFL step of the {kind} solve is {dt}: partial_bounds of {type(dynamics).__name__} "
        f"are not finite at some node of grid {grid.shape}"
    )
    if throw:
        raise SolverError(msg)
    return np.full((len(times), *grid.shape), np.nan)


def _plan(sharding, grid, settings) -> _sh.ShardPlan | None:
    """The solve's `ShardPlan` (``sharding``, else the `use_sharding` default); None: unsharded."""
    if sharding is None:
        sharding = _sh.current()
    if sharding is not None and not isinstance(sharding, Sharding):
        raise ConfigError(
            "sharding",
            f"expected hjreach.solver.sharding.Sharding, got {type(sharding).__name__}",
        )
    return _sh.plan(sharding, grid, SCHEMES[settings.scheme][1])


def _run_intervals(dynamics, grid, prog, settings, v0, aux, times, progress, throw, kind, shard):
    t_start = _time.perf_counter()
    dtype = jnp.dtype(prog.dtype)
    spans = np.diff(np.concatenate([[0.0], times]))
    dt = _cfl_dt(
        dynamics, grid, prog, settings.cfl, zero_step=max(float(spans.max()), 1.0), plan=shard
    )
    if not np.isfinite(dt):
        values = _nan_solution(grid, times, kind, dynamics, dt, throw)
        ttr = np.full(grid.shape, np.nan) if prog.track_ttr else None
        return values, ttr, dt, 0, "nan", _time.perf_counter() - t_start, None
    plan = [_schedule(float(sp), dt) for sp in spans]
    _check_steps(sum(n for n, _ in plan), "times", dt)
    if shard is None:
        v = jnp.asarray(v0, dtype)
        aux_j = {k: jnp.asarray(a, dtype) for k, a in aux.items()}
        scalar = jnp.asarray
        advance = _advance(prog.vector_width)
    else:  # blocks on the mesh; scalars as numpy (replicated, also across processes)
        v = _sh.place(v0, shard, dtype)
        aux_j = {k: _sh.place(a, shard, dtype) for k, a in aux.items()}
        scalar = np.asarray
        advance = functools.partial(_advance_sharded(prog.vector_width), shard)
    ttr = (
        jnp.where(v <= 0, jnp.asarray(0, dtype), jnp.asarray(jnp.inf, dtype))
        if prog.track_ttr
        else scalar(0, dtype)
    )
    outs, steps, tau, status = [], 0, 0.0, "ok"
    on = f" on {shard.devices} devices" if shard is not None else ""
    bar = _progress_bar(progress, float(times[-1]), f"{kind} {grid.shape}{on}")
    for t, (n, last) in zip(times, plan):
        v, ttr = advance(
            dynamics,
            grid,
            prog,
            v,
            ttr,
            scalar(tau, dtype),
            scalar(n, jnp.int32),
            scalar(dt, dtype),
            scalar(last, dtype),
            aux_j,
        )
        steps += n
        # sharded: each output goes to the host at once (the devices hold one V at a time)
        outs.append(v if shard is None else _sh.to_host(v, shard))
        tau = float(t)
        if bar is not None:
            bar.update(tau - bar.n)
    if bar is not None:
        bar.close()
    held = _sh.device_bytes(v, *([ttr] if prog.track_ttr else []), *aux_j.values())
    values = np.stack([np.asarray(o) for o in outs])
    if not np.all(np.isfinite(values)):
        bad = times[np.flatnonzero(~np.all(np.isfinite(values.reshape(len(times), -1)), axis=1))[0]]
        status = "nan"
        if throw:
            raise SolverError(
                f"non-finite values appeared in the {kind} solve by tau = {bad} "
                f"(grid {grid.shape}, dt {dt:.3g}); check the dynamics for NaN/inf"
            )
    if prog.track_ttr:
        ttr = np.asarray(ttr) if shard is None else _sh.to_host(ttr, shard)
    else:
        ttr = None
    return values, ttr, dt, steps, status, _time.perf_counter() - t_start, held


def solve(
    dynamics: Dynamics,
    grid: Grid,
    l: Array,
    times: Sequence[float],
    *,
    kind: str = "brt",
    settings: SolverSettings | None = None,
    obstacle: Array | None = None,
    cost: Array | None = None,
    progress: bool = False,
    throw: bool = True,
    with_time_to_reach: bool = False,
    sharding: Sharding | None = None,
) -> Solution:
    """Solve ``dV/dtau = H`` (see the module docstring) and return ``V`` at each horizon in ``times``.

    **Main arguments**: ``l`` (grid-shaped, ``< 0`` inside the target), ``times`` (non-decreasing
    horizons ``>= 0``, hit exactly; ``0`` returns the initial value), ``kind`` (one of `KINDS`),
    ``obstacle`` (``o(x) < 0`` inside; required for ``"reach_avoid"``, applied as
    ``V <- max(V, -o)`` for any kind), ``cost`` (``"max_cost"`` only; default ``l``).
    ``progress`` shows a tqdm bar over the horizon. ``with_time_to_reach`` (``"brt"`` and
    ``"reach_avoid"``) also fills ``Solution.time_to_reach`` with `time_to_reach`'s ``T(x)`` up to
    the last horizon, from the same steps (the one algorithm for T). ``sharding`` splits the
    grid over several devices (`hjreach.solver.sharding.Sharding`; default: the `use_sharding`
    default, else none); the answer is the unsharded one up to float rounding.

    **Returns** a `Solution` (``values[k]`` at ``times[k]``). **Raises** `ConfigError` on bad
    input and `SolverError` if non-finite values appear (``throw=False`` returns status "nan").
    """
    times = _check_times(times)
    if with_time_to_reach and kind not in ("brt", "reach_avoid"):
        raise ConfigError(
            "with_time_to_reach", f"T(x) is defined for 'brt' and 'reach_avoid', not {kind!r}"
        )
    settings, prog, v0, aux = _prepare(
        dynamics, grid, l, kind, settings, obstacle, cost, track_ttr=with_time_to_reach
    )
    shard = _plan(sharding, grid, settings)
    with _x64(settings):
        values, ttr, dt, steps, status, wall, held = _run_intervals(
            dynamics, grid, prog, settings, v0, aux, times, progress, throw, kind, shard
        )
    if with_time_to_reach:
        horizon = float(times[-1])
        ttr = np.asarray(ttr, dtype=np.float64)
        ttr = np.where(ttr <= horizon * (1 + 1e-6), np.minimum(ttr, horizon), np.inf)
    else:
        ttr = None
    return Solution(
        times=times,
        values=values,
        status=status,
        kind=kind,
        grid=grid,
        settings=settings,
        dt=dt,
        steps=steps,
        wall_time=wall,
        time_to_reach=ttr,
        device_bytes=held,
        sharding=shard,
    )


def time_to_reach(
    dynamics: Dynamics,
    grid: Grid,
    l: Array,
    horizon: float,
    *,
    settings: SolverSettings | None = None,
    obstacle: Array | None = None,
    progress: bool = False,
    return_solution: bool = False,
    sharding: Sharding | None = None,
):
    """``T(x) = inf {tau <= horizon : V_brt(x, tau) <= 0}`` (``np.inf`` where never reached).

    The BRT (reach-avoid if ``obstacle`` is given) is solved to ``horizon``; the first crossing
    of ``V`` through 0 is located by linear interpolation in tau within the step. ``T = 0``
    where ``l <= 0``. Returns the numpy array, or ``(T, Solution)`` with ``return_solution``.
    ``sharding`` as in `solve`.
    """
    horizon = float(horizon)
    if not (np.isfinite(horizon) and horizon > 0):
        raise ConfigError("horizon", f"must be finite and > 0, got {horizon}")
    kind = "reach_avoid" if obstacle is not None else "brt"
    settings, prog, v0, aux = _prepare(
        dynamics, grid, l, kind, settings, obstacle, None, track_ttr=True
    )
    shard = _plan(sharding, grid, settings)
    times = np.array([horizon])
    with _x64(settings):
        values, ttr, dt, steps, status, wall, held = _run_intervals(
            dynamics, grid, prog, settings, v0, aux, times, progress, True, kind, shard
        )
    ttr = np.asarray(ttr, dtype=np.float64)
    ttr = np.where(ttr <= horizon * (1 + 1e-6), np.minimum(ttr, horizon), np.inf)
    if not return_solution:
        return ttr
    return ttr, Solution(
        times=times,
        values=values,
        status=status,
        kind=kind,
        grid=grid,
        settings=settings,
        dt=dt,
        steps=steps,
        wall_time=wall,
        time_to_reach=ttr,
        device_bytes=held,
        sharding=shard,
    )


def solve_to_convergence(
    dynamics: Dynamics,
    grid: Grid,
    l: Array,
    *,
    kind: str = "brt",
    tol: float = 1e-3,
    rtol: float = 1e-2,
    max_time: float = 100.0,
    interior_margin: int = 3,
    check_every: int = 10,
    settings: SolverSettings | None = None,
    obstacle: Array | None = None,
    cost: Array | None = None,
    progress: bool = False,
    throw: bool = True,
    sharding: Sharding | None = None,
) -> Solution:
    """Run ``kind`` until the interior rate ``max |dV/dtau|`` has stopped, or ``tau = max_time``.

    The rate is ``max |V(tau + D) - V(tau)| / D`` over the cells at least ``interior_margin``
    nodes from every non-periodic boundary, with ``D`` = ``check_every`` CFL steps. It counts as
    stopped when it is below ``tol`` (absolute, value units per second) **and** below ``rtol``
    times the largest rate seen in the solve (the problem's own scale: a front that moves at
    1e-4 m/s for ever has rate 1e-4 at every check and never passes ``rtol``, whatever ``tol``)
    or below the dtype's round-off (``16 eps max|V| / D``: a value that is already steady).
    Returns a `Solution` with ``times = [0, tau_end]``, ``values = [V(0), V(tau_end)]``,
    ``converged`` (True iff the test passed before ``max_time``), ``residual`` (the last rate) and
    status ``"ok"``, ``"not_converged"`` or ``"nan"``. ``sharding`` as in `solve` (the test's
    maxima are reduced over all blocks, so every device stops at the same check).
    """
    tol, rtol, max_time = float(tol), float(rtol), float(max_time)
    if not (tol > 0 and np.isfinite(tol)):
        raise ConfigError("tol", f"must be finite and > 0, got {tol}")
    if not (0 < rtol <= 1):
        raise ConfigError("rtol", f"must be in (0, 1], got {rtol}")
    if not (max_time > 0 and np.isfinite(max_time)):
        raise ConfigError("max_time", f"must be finite and > 0, got {max_time}")
    settings, prog, v0, aux = _prepare(dynamics, grid, l, kind, settings, obstacle, cost)
    margin, check_every = int(interior_margin), int(check_every)
    if margin < 0 or any(not p and n <= 2 * margin for p, n in zip(grid.periodic, grid.shape)):
        raise ConfigError(
            "interior_margin", f"{interior_margin} leaves no interior on grid {grid.shape}"
        )
    if check_every < 1:
        raise ConfigError("check_every", f"must be >= 1, got {check_every}")
    shard = _plan(sharding, grid, settings)
    t_start = _time.perf_counter()
    with _x64(settings):
        dtype = jnp.dtype(prog.dtype)
        dt_max = _cfl_dt(dynamics, grid, prog, settings.cfl, zero_step=max_time, plan=shard)
        if not np.isfinite(dt_max):
            values = _nan_solution(grid, [0.0, 0.0], kind, dynamics, dt_max, throw)
            return Solution(
                times=np.array([0.0, 0.0]),
                values=values,
                status="nan",
                kind=kind,
                grid=grid,
                settings=settings,
                dt=dt_max,
                steps=0,
                wall_time=_time.perf_counter() - t_start,
                converged=False,
                residual=float("nan"),
            )
        n_total = math.ceil(max_time / dt_max * (1 - 1e-6))
        _check_steps(n_total + check_every, "max_time", dt_max)
        dt = max_time / n_total
        if shard is None:
            aux_j = {k: jnp.asarray(a, dtype) for k, a in aux.items()}
            v = jnp.asarray(v0, dtype)
            scalar, converge = jnp.asarray, _converge(prog.vector_width)
        else:
            aux_j = {k: _sh.place(a, shard, dtype) for k, a in aux.items()}
            v = _sh.place(v0, shard, dtype)
            scalar, converge = (
                np.asarray,
                functools.partial(_converge_sharded(prog.vector_width), shard),
            )
        step, rate, peak = 0, float("inf"), 0.0
        on = f" on {shard.devices} devices" if shard is not None else ""
        bar = _progress_bar(progress, max_time, f"{kind} to convergence {grid.shape}{on}")
        block = max(1, n_total // (check_every * 100)) if progress else n_total
        while True:
            v, step_j, rate_j, peak_j, done_j = converge(
                dynamics,
                grid,
                prog,
                v,
                scalar(step, jnp.int32),
                scalar(dt, dtype),
                scalar(n_total, jnp.int32),
                scalar(check_every, jnp.int32),
                scalar(tol, dtype),
                scalar(rtol, dtype),
                scalar(peak, dtype),
                margin,
                scalar(block, jnp.int32),
                aux_j,
            )
            step, rate, peak, done = int(step_j), float(rate_j), float(peak_j), bool(done_j)
            if bar is not None:
                bar.update(step * dt - bar.n)
                bar.set_postfix_str(f"rate {rate:.2e}")
            if done or step >= n_total or not np.isfinite(rate):
                break
        if bar is not None:
            if done and step < n_total:
                bar.finish(
                    f"converged at tau = {step * dt:.3g} s (rate {rate:.2e} below the interior test)"
                )
            else:
                bar.close()
        held = _sh.device_bytes(v, *aux_j.values())
        final = np.asarray(v) if shard is None else _sh.to_host(v, shard)
    converged = done
    status = "ok" if converged else "not_converged"
    if not np.all(np.isfinite(final)):
        status, converged = "nan", False
        if throw:
            raise SolverError(
                f"non-finite values appeared in the {kind} convergence solve by "
                f"tau = {step * dt:.4g} (grid {grid.shape})"
            )
    return Solution(
        times=np.array([0.0, step * dt]),
        values=np.stack([np.asarray(v0), final]),
        status=status,
        kind=kind,
        grid=grid,
        settings=settings,
        dt=dt,
        steps=step,
        wall_time=_time.perf_counter() - t_start,
        converged=converged,
        residual=rate,
        device_bytes=held,
        sharding=shard,
    )
