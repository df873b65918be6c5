"""Sharded solves: one grid split over several devices (GPUs, hosts, or CPU devices).

`Sharding` is the one option (``solve(..., sharding=Sharding(devices=4, axes=(0,)))``, or a
default set with `use_sharding`, which the CLI's ``--devices N`` uses). The machinery is JAX's
own: the solver's stepping loop runs under `jax.shard_map` over a `jax.sharding.Mesh` with one
mesh axis per sharded grid axis (named ``"g<axis>"``); each device holds one block of V (and of
T, the obstacle and the cost) and runs the same ``fori_loop`` on it.

* **Halo exchange** (`pad`): before the stencil along a sharded axis, every block sends its
  ``width`` edge layers (WENO5 3, ENO2 2, upwind1 1) to its two neighbours with `lax.ppermute`
  (a collective permute: NCCL between GPUs, gloo between CPU processes); a periodic axis wraps
  (the last block's top layers go to the first block). At a non-periodic domain edge the ghost
  layers are `hjreach.solver.boundary`'s, computed from the edge block's own values, so each
  padded block is the slice of the unsharded padded array and the result is the unsharded one
  up to float rounding (in practice bit for bit).
* **Reductions**: the CFL bound, the convergence test's interior ``max |dV|`` and local
  Lax-Friedrichs' gradient box are per-block max/min then `lax.pmax` / `lax.pmin` over the mesh.
* **Uneven lengths** are padded: ``n`` nodes over ``s`` shards become ``s * ceil(n / s)``, the
  extra nodes at the upper end. They are ghost nodes: refilled from the boundary condition (or
  the wrapped data) before every stencil, left out of every reduction, cut off the result. The
  last block must still hold ``max(width, 2)`` real nodes (else `ConfigError`).
* **Several hosts**: call ``jax.distributed.initialize(...)`` in every process before the solve
  (on CPU, with ``jax.config.update("jax_cpu_collectives_implementation", "gloo")``); the mesh
  takes the global `jax.devices()`, every process passes the same inputs and receives the whole
  result (`jax.experimental.multihost_utils.process_allgather`).

``Sharding(devices=1)`` (or none) is the unsharded solver, compiled exactly as without this module.
"""

from __future__ import annotations

import contextlib
import contextvars
import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from hjreach.errors import ConfigError
from hjreach.grid import Grid

Array = Any


@dataclass(frozen=True)
class Sharding:
    """Split the grid over ``devices`` devices along the grid ``axes``.

    devices: how many devices (default: all of `jax.devices()`, every host's after
        ``jax.distributed.initialize``); 1 is the unsharded solve.
    axes: grid axes to cut. With several, the devices are split among them as evenly as the
        lengths allow (4 over two axes: 2 x 2). Default: the longest axis that can take them all.
    """

    devices: int | None = None
    axes: tuple[int, ...] | None = None

    def __post_init__(self):
        if self.devices is not None and (
            isinstance(self.devices, bool) or not isinstance(self.devices, int) or self.devices < 1
        ):
            raise ConfigError(
                "Sharding.devices", f"must be a whole number >= 1, got {self.devices!r}"
            )
        if self.axes is not None:
            axes = (self.axes,) if isinstance(self.axes, int) else tuple(self.axes)
            if not axes or not all(isinstance(a, int) and a >= 0 for a in axes):
                raise ConfigError(
                    "Sharding.axes", f"must be grid axis indices >= 0, got {self.axes!r}"
                )
            if len(set(axes)) != len(axes):
                raise ConfigError("Sharding.axes", f"lists an axis twice: {self.axes!r}")
            object.__setattr__(self, "axes", axes)


@dataclass(frozen=True)
class AxisSplit:
    """One sharded grid axis: ``length`` real nodes in ``count`` blocks of ``block`` nodes."""

    axis: int
    count: int
    length: int
    block: int

    @property
    def name(self) -> str:
        return f"g{self.axis}"

    @property
    def pad(self) -> int:
        """Ghost nodes appended at the upper end (``count * block - length``)."""
        return self.count * self.block - self.length

    @property
    def last_real(self) -> int:
        """Real nodes in the last block."""
        return self.length - (self.count - 1) * self.block


@dataclass(frozen=True)
class ShardPlan:
    """A `Sharding` resolved against one grid and stencil (hashable: a static jit argument)."""

    shape: tuple[int, ...]
    splits: tuple[AxisSplit, ...]

    @property
    def devices(self) -> int:
        return math.prod(s.count for s in self.splits)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.splits)

    @property
    def padded_shape(self) -> tuple[int, ...]:
        out = list(self.shape)
        for s in self.splits:
            out[s.axis] = s.count * s.block
        return tuple(out)

    @property
    def padded(self) -> bool:
        return any(s.pad for s in self.splits)

    def split(self, axis: int) -> AxisSplit | None:
        return next((s for s in self.splits if s.axis == axis), None)

    def spec(self) -> PartitionSpec:
        """The blocks' `PartitionSpec` (a grid-shaped array)."""
        return PartitionSpec(
            *(s.name if s else None for s in map(self.split, range(len(self.shape))))
        )

    def mesh(self) -> Mesh:
        return _mesh(tuple(s.count for s in self.splits), self.names)

    def describe(self) -> str:
        cuts = ", ".join(f"axis {s.axis} in {s.count} blocks of {s.block}" for s in self.splits)
        return f"{self.devices} devices: {cuts}"


def _mesh(counts: tuple[int, ...], names: tuple[str, ...]) -> Mesh:
    devs = np.asarray(jax.devices()[: math.prod(counts)], dtype=object)
    return Mesh(devs.reshape(counts), names)


# ------------------------------------------------------------------------------------------------
# the default (set by the CLI's --devices; an explicit sharding= argument wins)
_DEFAULT: contextvars.ContextVar[Sharding | None] = contextvars.ContextVar(
    "hjreach_sharding", default=None
)


def current() -> Sharding | None:
    """The default `Sharding` of solves that pass none (`use_sharding`), or None."""
    return _DEFAULT.get()


@contextlib.contextmanager
def use_sharding(sharding: Sharding | None) -> Iterator[None]:
    """Make ``sharding`` the default of every solve in the block (solves given ``sharding=`` keep
    theirs). The CLI's ``synth --devices N`` runs the pipeline under this, so the pipelines need
    no sharding argument of their own."""
    if sharding is not None and not isinstance(sharding, Sharding):
        raise ConfigError("sharding", f"expected a Sharding, got {type(sharding).__name__}")
    token = _DEFAULT.set(sharding)
    try:
        yield
    finally:
        _DEFAULT.reset(token)


def request_cpu_devices(n: int) -> None:
    """Ask for at least ``n`` devices before jax starts: on CPU (or where jax would otherwise see
    fewer) ``jax_num_cpu_devices = n`` (what ``XLA_FLAGS=--xla_force_host_platform_device_count``
    does); a no-op when an XLA_FLAGS device count is already given. Once jax has started its
    backends the count is fixed: then `ConfigError` if it is below ``n``."""
    import os

    from jax._src import xla_bridge

    flags = os.environ.get("XLA_FLAGS", "")
    if not xla_bridge.backends_are_initialized() and "device_count" not in flags:
        jax.config.update("jax_num_cpu_devices", max(n, 1))
    have = jax.device_count()
    if have < n:
        raise ConfigError(
            "--devices",
            f"{n} devices requested but jax sees {have} ({jax.default_backend()}); on CPU start "
            f"the process with XLA_FLAGS=--xla_force_host_platform_device_count={n} (it must be "
            "set before jax starts)",
        )


# ------------------------------------------------------------------------------------------------
# resolution: Sharding + grid + stencil width -> ShardPlan (or None: unsharded)
def _factorizations(n: int, k: int) -> list[tuple[int, ...]]:
    """Ordered k-tuples of positive ints with product n, the most even first."""
    divs = [d for d in range(1, n + 1) if n % d == 0]
    out = [c for c in itertools.product(divs, repeat=k) if math.prod(c) == n]
    return sorted(out, key=lambda c: (max(c), tuple(-x for x in c)))


def _split_problem(grid: Grid, axis: int, count: int, width: int) -> tuple[AxisSplit, str | None]:
    n = grid.shape[axis]
    s = AxisSplit(axis, count, n, -(-n // count))
    need = max(width, 2)
    if s.last_real < need:
        return s, (
            f"axis {axis} ({n} nodes) over {count} devices: blocks of {s.block}, the last with "
            f"{s.last_real} real node(s); each block needs at least {need} (a halo of {width} "
            "ghost cells, and 2 nodes for the edge's boundary condition)"
        )
    return s, None


def plan(sharding: Sharding | None, grid: Grid, width: int) -> ShardPlan | None:
    """Resolve ``sharding`` for ``grid`` and a stencil of ``width`` ghost cells; None means the
    unsharded solve (no sharding, or one device). Raises `ConfigError` on a request that cannot
    be met (more devices than jax sees, an axis too short for the halo, a bad axis)."""
    if sharding is None:
        return None
    if not isinstance(sharding, Sharding):
        raise ConfigError("sharding", f"expected a Sharding, got {type(sharding).__name__}")
    have = jax.device_count()
    n = sharding.devices if sharding.devices is not None else have
    if n > have:
        raise ConfigError(
            "Sharding.devices",
            f"{n} devices requested but jax sees {have} ({jax.default_backend()}); on CPU set "
            f"XLA_FLAGS=--xla_force_host_platform_device_count={n} before jax is imported, on "
            "several hosts call jax.distributed.initialize first",
        )
    if n == 1:
        return None
    if sharding.axes is not None:
        bad = [a for a in sharding.axes if a >= grid.ndim]
        if bad:
            raise ConfigError(
                "Sharding.axes",
                f"axis {bad[0]} does not exist on the {grid.ndim}-D grid {grid.shape}",
            )
        candidates = [sharding.axes]
    else:  # the longest axis first (ties: the first)
        candidates = [(a,) for a in sorted(range(grid.ndim), key=lambda a: -grid.shape[a])]
    first_problem = None
    for axes in candidates:
        for counts in _factorizations(n, len(axes)):
            splits, problem = [], None
            for a, c in zip(axes, counts):
                if c == 1:
                    continue
                s, problem = _split_problem(grid, a, c, width)
                if problem:
                    break
                splits.append(s)
            if problem is None:
                return ShardPlan(grid.shape, tuple(sorted(splits, key=lambda s: s.axis)))
            first_problem = first_problem or problem
    hint = "" if sharding.axes is not None else " (try Sharding(axes=...) over several axes)"
    raise ConfigError("Sharding", f"grid {grid.shape} cannot be split: {first_problem}{hint}")


# ------------------------------------------------------------------------------------------------
# host <-> devices
def place(a: np.ndarray, plan: ShardPlan, dtype) -> Array:
    """A grid-shaped host array as a global array in blocks on the plan's mesh (padded with edge
    values; every process passes the whole array and uploads only its own blocks)."""
    a = np.asarray(a, dtype=dtype)
    if plan.padded:
        a = np.pad(a, [(0, p - n) for n, p in zip(a.shape, plan.padded_shape)], mode="edge")
    sharding = NamedSharding(plan.mesh(), plan.spec())
    return jax.make_array_from_callback(a.shape, sharding, lambda idx: a[idx])


def to_host(x: Array, plan: ShardPlan) -> np.ndarray:
    """The whole grid-shaped array on the host (gathered across processes), padding cut off."""
    if x.is_fully_addressable:
        a = np.asarray(x)
    else:
        from jax.experimental import multihost_utils

        a = np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return a[tuple(slice(0, n) for n in plan.shape)]


def device_bytes(*arrays: Array) -> dict[str, int]:
    """Bytes of the arrays' shards on each of this process's devices (``addressable_shards``)."""
    out: dict[str, int] = {}
    for x in arrays:
        for sh in x.addressable_shards:
            key = str(sh.device)
            out[key] = out.get(key, 0) + int(sh.data.nbytes)
    return out


# ------------------------------------------------------------------------------------------------
# inside shard_map (per block)
def _offset(split: AxisSplit) -> Array:
    return lax.axis_index(split.name) * split.block


def local_states(grid: Grid, dtype, plan: ShardPlan) -> Array:
    """This block's nodes ``(*block_shape, ndim)`` (`grid_ops.states` of the block: the same
    ``lo + dx * index`` arithmetic, so the same floats as the unsharded grid)."""
    out, shape = (
        [],
        [s.block if s else n for s, n in zip(map(plan.split, range(grid.ndim)), grid.shape)],
    )
    for i, (a, d) in enumerate(zip(grid.lo, grid.spacing)):
        sp = plan.split(i)
        idx = jax.lax.iota(dtype, shape[i])
        if sp is not None:
            idx = idx + _offset(sp).astype(dtype)
        c = a + d * idx
        bshape = [1] * grid.ndim
        bshape[i] = shape[i]
        out.append(jnp.broadcast_to(c.reshape(bshape), shape))
    return jnp.stack(out, axis=-1)


def mask(grid: Grid, plan: ShardPlan, margin: int = 0) -> Array | None:
    """This block's real nodes at least ``margin`` nodes from every non-periodic edge (a bool
    array broadcastable to the block), or None where every node counts."""
    m = None
    for i, (n, per) in enumerate(zip(grid.shape, grid.periodic)):
        sp = plan.split(i)
        lo, hi = (0, n) if per else (margin, n - margin)
        if sp is None:
            if lo == 0 and hi == n:
                continue
            idx = lax.iota(jnp.int32, n)
            size = n
        else:
            if lo == 0 and hi == n and not sp.pad:
                continue
            idx = lax.iota(jnp.int32, sp.block) + _offset(sp)
            size = sp.block
        ok = (idx >= lo) & (idx < hi)
        shape = [1] * grid.ndim
        shape[i] = size
        ok = ok.reshape(shape)
        m = ok if m is None else m & ok
    return m


def all_max(x: Array, plan: ShardPlan) -> Array:
    """Max of a per-block scalar over the mesh; NaN if any block's is NaN (pmax may drop it)."""
    nan = lax.pmax(jnp.isnan(x).astype(jnp.int32), plan.names)
    return jnp.where(nan > 0, jnp.asarray(jnp.nan, x.dtype), lax.pmax(x, plan.names))


def all_min(x: Array, plan: ShardPlan) -> Array:
    return lax.pmin(x, plan.names)


def pad(
    v: Array,
    axis: int,
    width: int,
    split: AxisSplit,
    boundary: Callable[[Array, int, int], Array],
    periodic: bool,
) -> Array:
    """``width`` ghost layers on each side of this block along a sharded ``axis``: the
    neighbours' edge layers (`lax.ppermute`), wrapped on a periodic axis, the boundary condition
    at a non-periodic domain edge. Padding nodes of the last block are overwritten with what the
    unsharded padded array holds there (ghost values, or the wrapped first layers)."""
    m, last = v.shape[axis], split.count - 1
    r = split.last_real
    me = lax.axis_index(split.name)

    def sl(a, lo, hi):
        return lax.slice_in_dim(a, lo, hi, axis=axis)

    up = sl(v, m - width, m)  # my top layers: the next block's lower halo
    if periodic and split.pad:
        up = jnp.where(me == last, sl(v, r - width, r), up)
    down = sl(v, 0, width)  # my bottom layers: the previous block's upper halo
    fwd = [(k, k + 1) for k in range(last)] + ([(last, 0)] if periodic else [])
    bwd = [(k + 1, k) for k in range(last)] + ([(0, last)] if periodic else [])
    lower = lax.ppermute(up, split.name, fwd)
    upper = lax.ppermute(down, split.name, bwd)
    if periodic:
        if not split.pad:
            return jnp.concatenate([lower, v, upper], axis=axis)
        tail = jnp.concatenate([lower, sl(v, 0, r), upper, sl(v, r, m)], axis=axis)
        return jnp.where(me == last, tail, jnp.concatenate([lower, v, upper], axis=axis))
    lower = jnp.where(me == 0, sl(boundary(v, axis, width), 0, width), lower)
    ext = width + split.pad  # ghost layers after the last real node
    ghosts = sl(boundary(sl(v, 0, r), axis, ext), ext + r, 2 * ext + r)
    if not split.pad:
        upper = jnp.where(me == last, ghosts, upper)
        return jnp.concatenate([lower, v, upper], axis=axis)
    tail = jnp.concatenate([lower, sl(v, 0, r), ghosts], axis=axis)
    return jnp.where(me == last, tail, jnp.concatenate([lower, v, upper], axis=axis))
