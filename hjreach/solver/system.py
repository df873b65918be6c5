"""Dynamics interface for the level-set solver: the Hamiltonian and its partial-derivative bounds.

Every model defines *per-point* jnp functions of one state ``x`` of shape ``(n,)`` (the solver maps
them over the grid with ``jax.vmap`` and XLA fuses them into the stencil loop).

* `AffineDynamics` (the usual case): ``xdot = f(x) + G(x) u + D(x) d`` with ``u`` in
  ``control_set`` and ``d`` in ``disturbance_set`` (each an `hjreach.sets.Box` or `~hjreach.sets.Ball`).
  The subclass defines ``drift(x) -> (n,)``, ``control_matrix(x) -> (n, m)`` and, when there is a
  disturbance, ``disturbance_matrix(x) -> (n, q)``, plus the two player roles ``control_mode`` and
  ``disturbance_mode`` (``"min"`` or ``"max"``: which way that player pushes the Hamiltonian).
  The optimal inputs are then closed-form (support functions of the sets):

  - box ``[lo, hi]`` with centre ``c`` and half width ``h``:  with ``s = G(x)^T p``,
    ``min_u s.u = s.c - |s|.h`` attained at ``u = c - h sign(s)`` (bang-bang), and
    ``max_u s.u = s.c + |s|.h`` at ``u = c + h sign(s)``; where ``s_j == 0`` the centre is returned;
  - ball ``|u - c| <= r``:  ``min_u s.u = s.c - r |s|`` at ``u = c - r s/|s|`` and
    ``max_u s.u = s.c + r |s|`` at ``u = c + r s/|s|`` (``u = c`` where ``s = 0``).

  Hamiltonian ``H(x, p) = p.f(x) + opt_u p.G(x)u + opt_d p.D(x)d``. Partial bounds for
  Lax-Friedrichs (ToolboxLS Eq. (25) style, but tight for off-centre sets):
  ``|dH/dp_i| <= |f_i + G_i c_u + D_i c_d| + sum_j |G_ij| h_u,j + sum_k |D_ik| h_d,k`` for boxes
  (``+ r |G_i|`` for a ball), an upper bound over every gradient ``p``.

* `Dynamics` (the escape hatch): a model supplies ``hamiltonian(x, p)`` and ``partial_bounds(x)``
  itself (``partial_bounds(x)[i] >= |dH/dp_i|`` for every ``p``; the CFL step and the dissipation
  use it), and optionally ``optimal_control(x, p)``.

Subclasses are frozen dataclasses (hashable: the solver passes them to ``jax.jit`` as static
arguments, so two equal models share one compiled program). Sign conventions of the solve are in
`hjreach.solver.solvers`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from hjreach.errors import ConfigError
from hjreach.sets import Ball, Box

Array = Any

_MODES = ("min", "max")


class Dynamics:
    """Base class: a model that supplies its own Hamiltonian.

    Subclasses define (per point, jnp):

    * ``hamiltonian(x, p) -> scalar``: ``H(x, p) = opt_u opt_d p . xdot(x, u, d)``;
    * ``partial_bounds(x) -> (n,)``: ``|dH/dp_i(x, p)| <= partial_bounds(x)[i]`` for all ``p``;
    * optionally ``optimal_control(x, p) -> (m,)`` (needed by `hjreach.solver.control`).

    Optional ``axes`` / ``units`` class attributes name the state components (used in errors).
    """

    def hamiltonian(self, x: Array, p: Array) -> Array:
        raise NotImplementedError(f"{type(self).__name__} must define hamiltonian(x, p)")

    def partial_bounds(self, x: Array) -> Array:
        raise NotImplementedError(f"{type(self).__name__} must define partial_bounds(x)")

    def optimal_control(self, x: Array, p: Array) -> Array:
        raise NotImplementedError(
            f"{type(self).__name__} does not define optimal_control(x, p); a Dynamics subclass "
            "that supplies its own hamiltonian must also supply optimal_control for control extraction"
        )

    # --- hooks the solver uses; AffineDynamics overrides them with cheaper closed forms -------
    def local_partial_bounds(self, x: Array, p_lo: Array, p_hi: Array) -> Array:
        """Bound on ``|dH/dp_i|`` over the gradient box ``[p_lo, p_hi]`` (local Lax-Friedrichs).

        The base class has no structure to exploit and returns the global `partial_bounds`.
        """
        del p_lo, p_hi
        return self.partial_bounds(x)

    def check(self, ndim: int) -> None:
        """Refuse a model the solver cannot use (called by the solver before tracing)."""
        for name in ("hamiltonian", "partial_bounds"):
            if getattr(type(self), name) is getattr(Dynamics, name):
                raise ConfigError(
                    f"{type(self).__name__}.{name}",
                    "a Dynamics subclass must define it (or derive from AffineDynamics)",
                )
        try:
            hash(self)
        except TypeError as e:
            raise ConfigError(
                type(self).__name__,
                "dynamics must be hashable (use @dataclass(frozen=True)); the solver "
                f"passes it to jax.jit as a static argument ({e})",
            ) from None
        self._check_shapes(ndim)

    def _check_shapes(self, ndim: int) -> None:
        """hamiltonian -> scalar, partial_bounds -> (ndim,): a scalar bound would broadcast
        silently over every axis."""
        name = type(self).__name__
        x = jax.ShapeDtypeStruct((ndim,), jnp.float32)
        h = jax.eval_shape(self.hamiltonian, x, x)
        if h.shape != ():
            raise ConfigError(
                f"{name}.hamiltonian", f"must return a scalar per point, got shape {h.shape}"
            )
        b = jax.eval_shape(self.partial_bounds, x)
        if b.shape != (ndim,):
            raise ConfigError(
                f"{name}.partial_bounds",
                f"must return shape ({ndim},) (one bound per axis of the {ndim}-D grid), "
                f"got {b.shape}",
            )
        lb = jax.eval_shape(self.local_partial_bounds, x, x, x)
        if lb.shape != (ndim,):
            raise ConfigError(
                f"{name}.local_partial_bounds", f"must return shape ({ndim},), got {lb.shape}"
            )


def _sample_slopes_impl(dynamics, xs, p, h):
    """H at (x, p), the bounds at x, and H at (x, p + h_i e_i) for each axis i (one program per
    model and sample shape: the check traces the model once, not once per solve)."""
    ham = jax.vmap(jax.vmap(dynamics.hamiltonian, in_axes=(None, 0)), in_axes=(0, 0))
    hq = [ham(xs, p.at[..., i].add(h[..., i])) for i in range(xs.shape[-1])]
    return ham(xs, p), jax.vmap(dynamics.partial_bounds)(xs), jnp.stack(hq)


_sample_slopes = jax.jit(_sample_slopes_impl, static_argnums=(0,))


def check_partial_bounds(
    dynamics: Dynamics, grid, *, nodes: int = 256, pairs: int = 8, seed: int = 0
) -> None:
    """Sampled check that ``partial_bounds(x)_i >= |dH/dp_i|`` (a model's own claim).

    At up to ``nodes`` grid nodes (a fixed pseudo-random choice) and ``pairs`` random gradients
    ``p`` per node and axis, with ``q = p + h e_i``: ``|H(x, q) - H(x, p)| <= b_i(x) |h|`` must
    hold (float64, relative slack 1e-6). Bounds that understate the slope make the
    Lax-Friedrichs scheme non-monotone and the CFL step too long, with no error otherwise, so a
    violation raises `ConfigError` naming the axis and the state.
    """
    import numpy as np

    name = type(dynamics).__name__
    rng = np.random.default_rng(seed)
    k = min(nodes, grid.size)
    idx = rng.choice(grid.size, size=k, replace=False) if k < grid.size else np.arange(grid.size)
    sub = np.stack(np.unravel_index(idx, grid.shape), axis=-1)
    xs = np.asarray(grid.lo) + sub * np.asarray(grid.spacing)
    nd = grid.ndim
    scale = 10.0 ** rng.uniform(-2, 2, size=(k, pairs, 1))
    p = rng.standard_normal((k, pairs, nd)) * scale
    h = rng.standard_normal((k, pairs, nd)) * scale
    with jax.enable_x64(True):
        hp, b, hqs = (
            np.asarray(a, dtype=np.float64)
            for a in _sample_slopes(dynamics, jnp.asarray(xs), jnp.asarray(p), jnp.asarray(h))
        )
        for i in range(nd):
            hq = hqs[i]
            change = np.abs(hq - hp)
            allowed = b[:, None, i] * np.abs(h[..., i])
            slack = 1e-6 * (allowed + np.abs(hp) + np.abs(hq)) + 1e-12
            bad = change > allowed + slack
            if np.any(bad):
                j, m = np.argwhere(bad)[0]
                raise ConfigError(
                    f"{name}.partial_bounds",
                    f"understates |dH/dp_{i}| at x = {np.round(xs[j], 6).tolist()}: H changes by "
                    f"{change[j, m]:.4g} for a change of p_{i} by {abs(h[j, m, i]):.4g}, so the slope "
                    f"is at least {change[j, m] / abs(h[j, m, i]):.4g}, but the bound is {b[j, i]:.4g} "
                    "(the CFL step and the Lax-Friedrichs dissipation rely on it)",
                )


def _set_info(s: Box | Ball | None, field: str, owner: str):
    if s is None:
        return None
    if isinstance(s, Box):
        return (
            "box",
            tuple((a + b) / 2 for a, b in zip(s.lo, s.hi)),
            tuple((b - a) / 2 for a, b in zip(s.lo, s.hi)),
        )
    if isinstance(s, Ball):
        return ("ball", tuple(s.center), float(s.radius))
    raise ConfigError(
        f"{owner}.{field}", f"expected hjreach.sets.Box or Ball, got {type(s).__name__}"
    )


def _support(s: list, info, mode: str):
    """opt_{u in set} s.u for the set described by `info`, elementwise over a batch of s."""
    kind, c, h = info
    lin = sum(sj * cj for sj, cj in zip(s, c))
    if kind == "box":
        spread = sum(jnp.abs(sj) * hj for sj, hj in zip(s, h) if hj != 0.0)
    else:
        spread = h * jnp.sqrt(sum(sj * sj for sj in s)) if h != 0.0 else 0.0
    return lin + spread if mode == "max" else lin - spread


def _argopt(s: Array, info, mode: str) -> Array:
    """argopt_{u in set} s.u (a vector of shape (m,))."""
    kind, c, h = info
    c = jnp.asarray(c, dtype=s.dtype)
    sign = 1.0 if mode == "max" else -1.0
    if kind == "box":
        return c + sign * jnp.asarray(h, dtype=s.dtype) * jnp.sign(s)
    norm = jnp.sqrt(jnp.sum(s * s))
    safe = jnp.where(norm > 0, norm, 1.0)
    return c + sign * h * jnp.where(norm > 0, s / safe, 0.0)


def _cols(mat, p) -> list:
    """s_j = sum_i p_i M_ij written as scalar products (no dot: keeps the XLA loop fusible).
    ``mat`` is an (n, m) array or nested sequences of n rows of m entries."""
    n, m = len(mat), len(mat[0])
    return [sum(p[i] * mat[i][j] for i in range(n)) for j in range(m)]


class AffineDynamics(Dynamics):
    """``xdot = f(x) + G(x) u + D(x) d``, u in ``control_set``, d in ``disturbance_set``.

    A subclass (``@dataclass(frozen=True)``) defines ``drift``, ``control_matrix``,
    ``disturbance_matrix`` (if it has a disturbance) and the attributes (class attributes, fields
    or properties) ``control_set``, ``disturbance_set`` (``None``: no disturbance),
    ``control_mode`` and ``disturbance_mode`` (``"min"``/``"max"``; always stated: the solver
    refuses a model without them). Two cooperating players (both ``"min"``) model "some admissible
    input drives the state into the set"; ``control_mode="max"`` with ``disturbance_mode="min"``
    is the classic avoid game (the control keeps V large, the disturbance attacks).
    """

    control_set: Box | Ball
    disturbance_set: Box | Ball | None = None

    def drift(self, x: Array) -> Array:
        raise NotImplementedError(f"{type(self).__name__} must define drift(x) -> (n,)")

    def control_matrix(self, x: Array) -> Array:
        raise NotImplementedError(f"{type(self).__name__} must define control_matrix(x) -> (n, m)")

    def disturbance_matrix(self, x: Array) -> Array:
        raise NotImplementedError(
            f"{type(self).__name__} has a disturbance_set but no disturbance_matrix(x) -> (n, q)"
        )

    # ----------------------------------------------------------------------------------------
    def _infos(self):
        name = type(self).__name__
        return (
            _set_info(getattr(self, "control_set", None), "control_set", name),
            _set_info(getattr(self, "disturbance_set", None), "disturbance_set", name),
        )

    def check(self, ndim: int) -> None:
        """Refuse a model with missing roles, sets or wrong matrix shapes (before tracing)."""
        name = type(self).__name__
        try:
            hash(self)
        except TypeError as e:
            raise ConfigError(
                name,
                "dynamics must be hashable (use @dataclass(frozen=True)); "
                f"the solver passes it to jax.jit as a static argument ({e})",
            ) from None
        for role in ("control_mode", "disturbance_mode"):
            mode = getattr(self, role, None)
            if mode not in _MODES:
                raise ConfigError(
                    f"{name}.{role}", f"must be 'min' or 'max' (stated explicitly), got {mode!r}"
                )
        if getattr(self, "control_set", None) is None:
            raise ConfigError(
                f"{name}.control_set", "an AffineDynamics needs a control set (Box or Ball)"
            )
        cinfo, dinfo = self._infos()
        x = jax.ShapeDtypeStruct((ndim,), jnp.float32)
        f = jax.eval_shape(self.drift, x)
        if f.shape != (ndim,):
            raise ConfigError(
                f"{name}.drift", f"must return shape ({ndim},) for a {ndim}-D grid, got {f.shape}"
            )
        g = jax.eval_shape(self.control_matrix, x)
        m = self.control_set.ndim
        if g.shape != (ndim, m):
            raise ConfigError(
                f"{name}.control_matrix",
                f"must return shape ({ndim}, {m}) (state dim, control_set dim), got {g.shape}",
            )
        if dinfo is not None:
            dm = jax.eval_shape(self.disturbance_matrix, x)
            q = self.disturbance_set.ndim
            if dm.shape != (ndim, q):
                raise ConfigError(
                    f"{name}.disturbance_matrix",
                    f"must return shape ({ndim}, {q}) (state dim, disturbance_set dim), "
                    f"got {dm.shape}",
                )
        del cinfo

    def hamiltonian(self, x: Array, p: Array) -> Array:
        """``H(x, p) = p.f(x) + opt_u (G^T p).u + opt_d (D^T p).d`` (closed form, no argmax)."""
        dmat = self.disturbance_matrix(x) if self._infos()[1] is not None else None
        return self.hamiltonian_of_terms(self.drift(x), self.control_matrix(x), dmat, p)

    def hamiltonian_of_terms(self, f, g, d, p):
        """`hamiltonian` from the model's terms at x: ``f`` (n entries), ``g`` and ``d`` ((n, m)
        and (n, q) arrays or nested rows; ``d`` None without a disturbance) and ``p`` (n
        entries), each entry a scalar or an array of one shape. The solver evaluates the terms
        once per solve (`hjreach.solver.terms`) and calls this in its stage."""
        cinfo, dinfo = self._infos()
        h = sum(p[i] * f[i] for i in range(len(f)))
        h = h + _support(_cols(g, p), cinfo, self.control_mode)
        if dinfo is not None:
            h = h + _support(_cols(d, p), dinfo, self.disturbance_mode)
        return h

    def _bounds(self, x: Array, s_u=None, s_d=None) -> Array:
        """Per-axis |dH/dp_i| bound; with s ranges given (local LF), inputs whose switching
        function keeps its sign over the gradient box are fixed at their optimum."""
        cinfo, dinfo = self._infos()
        f = self.drift(x)
        n = f.shape[0]
        center = [f[i] for i in range(n)]
        spread = [0.0] * n
        for info, mat, mode, srange in (
            (cinfo, self.control_matrix(x), self.control_mode, s_u),
            (dinfo, self.disturbance_matrix(x) if dinfo else None, self.disturbance_mode, s_d),
        ):
            if info is None:
                continue
            kind, c, h = info
            if kind == "box":
                for j in range(len(c)):
                    if srange is None or h[j] == 0.0:
                        cj, hj = c[j], h[j]
                    else:
                        s_lo, s_hi = srange[0][j], srange[1][j]
                        sgn = 1.0 if mode == "max" else -1.0
                        fixed = (s_lo > 0) | (s_hi < 0)
                        # fixed sign: u_j = c_j + sgn h_j sign(s); else the whole interval
                        cj = jnp.where(fixed, c[j] + sgn * h[j] * jnp.sign(s_lo + s_hi), c[j])
                        hj = jnp.where(fixed, 0.0, h[j])
                    for i in range(n):
                        center[i] = center[i] + mat[i, j] * cj
                        if not (isinstance(hj, float) and hj == 0.0):
                            spread[i] = spread[i] + jnp.abs(mat[i, j]) * hj
            else:
                for i in range(n):
                    center[i] = center[i] + sum(mat[i, j] * c[j] for j in range(len(c)))
                    if h != 0.0:
                        spread[i] = spread[i] + h * jnp.sqrt(
                            sum(mat[i, j] ** 2 for j in range(len(c)))
                        )
        return jnp.stack([jnp.abs(center[i]) + spread[i] for i in range(n)])

    def partial_bounds(self, x: Array) -> Array:
        """``b_i(x) >= |dH/dp_i(x, p)|`` for every ``p`` (formula in the module docstring)."""
        return self._bounds(x)

    def local_partial_bounds(self, x: Array, p_lo: Array, p_hi: Array) -> Array:
        """Bound over the gradient box ``[p_lo, p_hi]``: a box input whose switching function
        ``s_j = (G^T p)_j`` keeps one sign over the box is fixed at its optimum (tighter than
        `partial_bounds`, never larger)."""
        cinfo, dinfo = self._infos()

        def srange(mat):
            n, m = mat.shape
            pc = [(p_lo[i] + p_hi[i]) / 2 for i in range(n)]
            pr = [(p_hi[i] - p_lo[i]) / 2 for i in range(n)]
            mid = [sum(pc[i] * mat[i, j] for i in range(n)) for j in range(m)]
            rad = [sum(pr[i] * jnp.abs(mat[i, j]) for i in range(n)) for j in range(m)]
            return [a - b for a, b in zip(mid, rad)], [a + b for a, b in zip(mid, rad)]

        s_u = srange(self.control_matrix(x)) if cinfo[0] == "box" else None
        s_d = (
            srange(self.disturbance_matrix(x)) if dinfo is not None and dinfo[0] == "box" else None
        )
        return self._bounds(x, s_u, s_d)

    def optimal_control(self, x: Array, p: Array) -> Array:
        """The control attaining the Hamiltonian's opt over u (bang-bang for a box)."""
        cinfo, _ = self._infos()
        s = jnp.stack(_cols(self.control_matrix(x), p))
        return _argopt(s, cinfo, self.control_mode)

    def optimal_disturbance(self, x: Array, p: Array) -> Array:
        """The disturbance attaining the Hamiltonian's opt over d (zeros of shape (0,) if none)."""
        _, dinfo = self._infos()
        if dinfo is None:
            return jnp.zeros((0,), dtype=p.dtype)
        s = jnp.stack(_cols(self.disturbance_matrix(x), p))
        return _argopt(s, dinfo, self.disturbance_mode)

    def dynamics(self, x: Array, u: Array, d: Array | None = None) -> Array:
        """``xdot = f(x) + G(x) u + D(x) d`` at one state (for rollouts and tests)."""
        out = self.drift(x) + self.control_matrix(x) @ u
        if d is not None and self._infos()[1] is not None:
            out = out + self.disturbance_matrix(x) @ d
        return out
