"""Side-by-side: hjreach vs hj_reachability 0.7.0 on the same problems, grid and scheme.

Scheme for both: WENO5, TVD-RK3, CFL 0.75, global Lax-Friedrichs (node-wise coefficients from the
partial bounds over all gradients, as ToolboxLS and hj_reachability define GLF), ghost cells
extrapolated away from zero (both libraries' default), float32, fixed horizon.

Problems:

* Air3D: two Dubins cars (speed 5, turn rate 1, collision radius 5), evader controls (max),
  pursuer disturbs (min); grid 101^3 over [-6, 20] x [-10, 10] x [0, 2 pi) periodic in theta;
  BRT (min(0, H)) to 2.8 s; l = |(x, y)| - 5.
* Quad x-subsystem of the 10D quadrotor relative to FaSTrack's kinematic planner
  (x_r' = v - b + d_x, v' = g tan(theta), theta' = -d1 theta + omega, omega' = -d0 theta + n0 u;
  |u| <= 20 deg, |b| <= 0.5, |d_x| <= 0.1; n0 = 10, d1 = 8, d0 = 10); the tracker minimizes, the
  planner and disturbance maximize; cost l = x_r^2 with V <- max(V, l) after every step; grid 31^4
  over [-1, 1] x [-2, 2] x [-0.6, 0.6] x [-4, 4]; horizon 5 s.

Same-scheme agreement: with ``--float64`` (default with ``--quick``) both libraries also solve each
problem in float64 (hj_reachability under ``jax_enable_x64`` with float64 arrays) and the max
difference relative to the value range is printed (the issue's 1e-4 criterion, free of float32
round-off), with each float32 answer's error against the float64 one. ``--sensitivity`` adds
float64 hjreach solves with ``l`` rounded to float32 everywhere / near the non-periodic edges /
inside, which shows where round-off is amplified (see benchmarks/README.md).

``--float32-gap`` prints only the float32 drift table: each library's float32 answer against its
own float64 answer, with both ghost-cell closures (``extrapolate_away``, both libraries' default,
and the zero-slope ``constant``; hj_reachability gets it as an ``"edge"`` pad), on the
double-integrator avoid tube (failure |p| >= 1, T = 3 s) at 101^2, 201^2, 401^2 and on Air3D,
normalized by ``steps * 2^-24 * max|V|`` (constant under refinement: round-off not amplified).

Timing: ``--runs N`` (default 3) timed runs per library and problem, interleaved (hjreach, peer,
hjreach, peer, ...), and the ratio of the medians. Each problem also gets a floor line: the
scheme's work per grid point per stage (`FLOP_PER_AXIS`, derived below) at this machine's attainable
float32 flop rate and copy bandwidth, both measured by small kernels at the start of the same run,
and each library's time as a multiple of it.

``--quick`` uses 51^3 and 21^4. Each (library, problem) runs in its own subprocess so that its peak
memory (ru_maxrss, which includes the ~0.3 GB of a process that imported jax) is its own. For each
library the compile time is measured apart from the run (hj_reachability: ``jit.lower().compile()``;
hjreach: first call minus a second identical call). Finally the time to convergence of the real
use, the x/y tracking max-cost solve of ``hjreach synth quad10d`` (default parameters and preset:
`ReferenceTrackingX` on 29 x 57 x 15 x 41, cost min(x_r^2, 2.4^2), zero-slope ghost cells, its
own test: interior rate < track_tol and < 1 % of its peak, cells >= 2 from the edges, checked
every 100 CFL steps, `track_problem`): hjreach runs the synthesis' own call, hj_reachability the
same model, grid, cost and closure to the same test with the same check interval
(``--convergence-only`` runs just this; ``--quick``: 15 x 29 x 9 x 21). The children also take
``--problem quad --convergence [--cap C]``: the 31^4 problem above to hjreach's test every 20
steps, which it does not pass by 60 s (benchmarks/README.md).

Usage::

    python benchmarks/solver_vs_hj_reachability.py --quick
    python benchmarks/solver_vs_hj_reachability.py            # full sizes (~20 min on 2 cores)
    python benchmarks/solver_vs_hj_reachability.py --float64  # full sizes + float64 agreement
    python benchmarks/solver_vs_hj_reachability.py --float32-gap --gap-max-cells 2e5  # ~15 min
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

SIZES = {
    "full": {"air3d": (101, 101, 101), "quad": (31, 31, 31, 31), "di": (401, 401)},
    "quick": {"air3d": (51, 51, 51), "quad": (21, 21, 21, 21), "di": (201, 201)},
}
#: the convergence run's grid: the default preset's x/y tracking grid (synth/quad10d/config.py),
#: or a coarser one of the same ranges with --quick
TRACK_SHAPES = {"full": None, "quick": (15, 29, 9, 21)}
HORIZON = {"air3d": 2.8, "quad": 5.0, "di": 3.0}
DOMAIN = {
    "air3d": ((-6.0, -10.0, 0.0), (20.0, 10.0, 2 * math.pi), (False, False, True)),
    "di": ((-2.0, -2.0), (2.0, 2.0), (False, False)),
    "quad": ((-1.0, -2.0, -0.6, -4.0), (1.0, 2.0, 0.6, 4.0), (False,) * 4),
}
EDGE_BAND = 5  # --sensitivity: cells from a non-periodic edge that count as the edge band
#: ghost cells of the convergence runs: the zero-slope closure the synthesis' tracking solves use
#: (hj_reachability gets it as an "edge" pad); with extrapolated ghosts the quad 31^4 capped cost
#: still rises at the edges after 60 s (rate 0.033 m^2/s, 658 s of hjreach, 2026-12-24 night)
CONV_BOUNDARY = "constant"
CONV_TOL, CONV_MAX_TIME = 1e-2, 60.0  # max |dV/dtau| (m^2/s) over cells >= 3 from the boundary
#: --float32-gap: grids per problem (the double integrator over three refinements)
GAP_SHAPES = {
    "di": [(101, 101), (201, 201), (401, 401)],
    "air3d": [(51, 51, 51), (101, 101, 101)],
    "quad": [(21, 21, 21, 21)],
}
BOUNDARIES = ("extrapolate_away", "constant")
QUAD = {
    "n0": 10.0,
    "d1": 8.0,
    "d0": 10.0,
    "g": 9.81,
    "u_max": math.pi / 9,
    "b_max": 0.5,
    "d_max": 0.1,
}


# ---------------------------------------------------------------------------------------- the floor
#: Work of one WENO5 + TVD-RK3 + global-LF stage per grid point, counted once from the scheme as
#: `hjreach.solver.upwind` writes it (an add, a multiply or a divide each count 1 flop):
#:
#: - one-sided differences d_k = (v_{k+1} - v_k) / dx: 2 per axis;
#: - the WENO5 pair, per five-difference window (one window per node: the left-biased derivative
#:   at node i + 1 and the right-biased one at node i read it, reversed, and share its three
#:   smoothness indicators), in the centre-difference-plus-corrections form of `upwind.weno5`: the
#:   second differences A_k and Dl, Dr (9 + 2), the indicators' B_k (5) and 13/12 A^2 + B^2/4
#:   (5 each: 15), 1 / (beta + eps)^2 (3 each: 9), both sides' weights (6), the corrections (three
#:   per side from A_k/3, A_k/6, Dl/2, Dr/2: 14 for both), both normalised combinations added to the
#:   centre difference (3 multiplies, 4 adds, a divide and an add each: 18): 78 (94 in the textbook
#:   stencils until 2026-12-24 late; 130 with the two sides apart, as `upwind.weno5` was written
#:   until 2026-12-24 evening; hj_reachability also computes the indicators once per window);
#: - Lax-Friedrichs: the average gradient (2) and alpha_i (p+ - p-) / 2 accumulated (3): 5 per axis;
#: - the Hamiltonian at the average gradient with its drift, control and disturbance terms
#:   precomputed per node: p . f (2 d - 1), |p . g_u| u_max and |p . g_d| d_max (about 2 d + 3):
#:   FLOP_HAM = 15 for both problems here (d = 3, 4);
#: - the RK3 stage combination (v + dt L, then the convex combination) and the tube's min or the
#:   cost's max: 5.
#:
#: So FLOP_PER_POINT(d) = 85 d + 20: Air3D (d = 3) 275, the quad x-subsystem (d = 4) 360. (The
#: count was 101 d + 20 until 2026-12-24 late, with the textbook stencils, and 137 d + 20 until
#: 2026-12-24 evening, with the two WENO sides apart; the floors in benchmarks/README.md before
#: then use those.)
#:
#: Bytes: a stage that makes one pass over the grid reads the stage value and the step's start value
#: and writes the new value, 12 B per point in float32 (the drift and bound coefficients broadcast
#: from the few axes they vary on, `hjreach.solver.terms`, rather than read). The floor of a solve
#: is steps x 3 stages x points x max(FLOP_PER_POINT / F, BYTES_PER_POINT / B), with F and B this
#: machine's attainable float32 flop rate and copy bandwidth, measured in the same run (`_machine`).
FLOP_PER_AXIS, FLOP_FIXED, BYTES_PER_POINT = 85, 20, 12


def flop_per_point(ndim: int) -> int:
    return FLOP_PER_AXIS * ndim + FLOP_FIXED


def best_time(f, x, reps: int, *, chain: bool = False) -> float:
    """Best of `reps` timed calls of a jitted `f` on `x` (seconds), after one untimed call that
    compiles it. `chain`: feed each output back as the next input (needed when `f` donates its
    argument, and keeps an in-place kernel in place)."""
    import jax

    y = jax.block_until_ready(f(x))
    ts = []
    for _ in range(reps):
        arg = y if chain else x
        t0 = time.perf_counter()
        y = jax.block_until_ready(f(arg))
        ts.append(time.perf_counter() - t0)
    return min(ts)


def _machine() -> dict:
    """Attainable float32 flop rate (eight independent fused degree-32 Horner chains summed: 522
    flop per element over 1 M elements, the size of the full grids, so arithmetic and not memory
    bounds it; the better of 256- and 512-bit vectors, the widths `SolverSettings.vector_width`
    offers on an AVX-512 machine) and copy bandwidth (y = x + 1 in place over 64 M elements,
    256 MB: 8 B per element), best of 7, with every core XLA uses. Runs in its own process, as
    the solves do."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from hjreach.solver.solvers import _compile_options

    # 8 independent chains per element (degree 32 each), so the FMA latency is hidden as in a
    # stencil's independent terms
    coefs = np.linspace(-0.99, 0.99, 8 * 33).reshape(8, 33)

    def horner(x):
        acc = jnp.zeros_like(x)
        ys = [jnp.full_like(x, float(c[0])) for c in coefs]
        for k in range(1, coefs.shape[1]):
            ys = [y * x + float(c[k]) for y, c in zip(ys, coefs)]
        for y in ys:
            acc = acc + y
        return acc * 1e-3 + x  # stays in [-0.5, 0.5]: the next call sees the same kind of input

    x = jnp.asarray(np.random.default_rng(0).uniform(-0.5, 0.5, 1 << 20), jnp.float32)
    rates = {}
    for width in (256, 512):
        f = jax.jit(horner, compiler_options=_compile_options(width))
        rates[width] = (2 * 32 * 8 + 8 + 2) * x.size / best_time(f, x, 7, chain=True)
    big = jnp.zeros(1 << 26, jnp.float32)
    bw = 8 * big.size / best_time(jax.jit(lambda a: a + 1.0, donate_argnums=0), big, 7, chain=True)
    return {
        "gflops": max(rates.values()) / 1e9,
        "gflops_by_width": {w: r / 1e9 for w, r in rates.items()},
        "gbs": bw / 1e9,
        "devices": jax.device_count(),
    }


def floor_s(problem: str, shape, steps: int, machine: dict) -> tuple[float, float]:
    """(arithmetic, memory) floor in seconds of one solve (see FLOP_PER_AXIS)."""
    pts = math.prod(shape) * 3 * steps
    return (
        pts * flop_per_point(len(shape)) / (machine["gflops"] * 1e9),
        pts * BYTES_PER_POINT / (machine["gbs"] * 1e9),
    )


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ---------------------------------------------------------------------------------------------
def hjreach_problem(
    problem: str,
    shape,
    dtype: str = "float32",
    cap: float | None = None,
    boundary: str = "extrapolate_away",
):
    """(dynamics, grid, l, solve kwargs, settings) of one benchmark problem for hjreach (the
    scheme of the module docstring). Also used by `stage_profile.py`."""
    from dataclasses import dataclass

    import jax.numpy as jnp
    import numpy as np

    from hjreach.grid import Grid
    from hjreach.sets import Box
    from hjreach.solver import SolverSettings
    from hjreach.solver.system import AffineDynamics

    lo, hi, per = DOMAIN[problem]
    grid = Grid(lo, hi, shape, per)
    settings = SolverSettings(
        scheme="weno5",
        integrator="rk3",
        cfl=0.75,
        dissipation="global",
        boundary=boundary,
        dtype=dtype,
    )
    if problem == "di":

        @dataclass(frozen=True)
        class AvoidDI(AffineDynamics):
            control_mode = "max"
            disturbance_mode = "min"
            control_set = Box([-1.0], [1.0])

            def drift(self, x):
                return jnp.array([x[1], 0.0 * x[0]])

            def control_matrix(self, x):
                return jnp.array([[0.0], [1.0]], dtype=x.dtype)

        dyn = AvoidDI()
        l = 1.0 - np.abs(grid.states[..., 0])
        kw = {"kind": "brt"}
    elif problem == "air3d":

        @dataclass(frozen=True)
        class Air3D(AffineDynamics):
            control_mode = "max"
            disturbance_mode = "min"
            control_set = Box([-1.0], [1.0])
            disturbance_set = Box([-1.0], [1.0])

            def drift(self, x):
                return jnp.array([-5.0 + 5.0 * jnp.cos(x[2]), 5.0 * jnp.sin(x[2]), 0.0 * x[0]])

            def control_matrix(self, x):
                return jnp.array([[x[1]], [-x[0]], [-1.0 + 0 * x[0]]])

            def disturbance_matrix(self, x):
                return jnp.array([[0.0], [0.0], [1.0]], dtype=x.dtype)

        dyn = Air3D()
        states = grid.states
        l = np.linalg.norm(states[..., :2], axis=-1) - 5.0
        kw = {"kind": "brt"}
    else:
        q = QUAD

        @dataclass(frozen=True)
        class QuadX(AffineDynamics):
            control_mode = "min"
            disturbance_mode = "max"
            control_set = Box([-q["u_max"]], [q["u_max"]])
            disturbance_set = Box([-q["b_max"], -q["d_max"]], [q["b_max"], q["d_max"]])

            def drift(self, x):
                return jnp.array(
                    [x[1], q["g"] * jnp.tan(x[2]), -q["d1"] * x[2] + x[3], -q["d0"] * x[2]]
                )

            def control_matrix(self, x):
                return jnp.array([[0.0], [0.0], [0.0], [q["n0"]]], dtype=x.dtype)

            def disturbance_matrix(self, x):
                return jnp.array([[-1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], dtype=x.dtype)

        dyn = QuadX()
        l = grid.states[..., 0] ** 2
        if cap is not None:  # cost capped at cap^2: level sets below it are unchanged
            l = np.minimum(l, cap**2)
        kw = {"kind": "max_cost", "cost": l}
    return dyn, grid, l, kw, settings


def run_hjreach(
    problem: str,
    shape,
    out: str,
    convergence: bool = False,
    dtype: str = "float32",
    cap: float | None = None,
    horizon: float | None = None,
    round_l: str | None = None,
    every: float | None = None,
    boundary: str = "extrapolate_away",
) -> dict:
    import numpy as np

    from hjreach.solver import solve, solve_to_convergence

    dyn, grid, l, kw, settings = hjreach_problem(problem, shape, dtype, cap, boundary)
    per = DOMAIN[problem][2]
    if round_l is not None:  # sensitivity check: round l to float32 in a band of cells only
        band = np.zeros(grid.shape, bool)
        for i, (p, n) in enumerate(zip(per, shape)):
            if not p:
                idx = [slice(None)] * grid.ndim
                idx[i] = np.r_[0:EDGE_BAND, n - EDGE_BAND : n]
                band[tuple(idx)] = True
        where = {"all": np.ones_like(band), "edge": band, "interior": ~band}[round_l]
        l = np.where(where, np.asarray(l).astype(np.float32).astype(np.float64), l)
        if "cost" in kw:
            kw["cost"] = l
    res = {"lib": "hjreach", "problem": problem, "shape": list(shape), "rss_setup_mb": _peak_mb()}
    if convergence:
        ckw = {"tol": CONV_TOL, "interior_margin": 3, "settings": settings, "check_every": 20, **kw}
        t0 = time.perf_counter()
        solve_to_convergence(dyn, grid, l, max_time=1e-3, **ckw)  # compiles the same program
        res.update(conv_compile_s=time.perf_counter() - t0)
        t0 = time.perf_counter()
        sol = solve_to_convergence(dyn, grid, l, max_time=CONV_MAX_TIME, **ckw)
        res.update(
            conv_s=time.perf_counter() - t0,
            conv_tau=float(sol.times[-1]),
            converged=sol.converged,
            residual=sol.residual,
            conv_steps=sol.steps,
            dt=sol.dt,
            v_origin=float(grid.interpolate(sol.final, np.zeros(grid.ndim))),
        )
        return res
    # compile: a solve over one tiny step traces and compiles the same program (same shapes)
    t0 = time.perf_counter()
    solve(dyn, grid, l, [1e-6], settings=settings, **kw)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    horizon = HORIZON[problem] if horizon is None else horizon
    if every is None:
        times = [horizon]
    else:  # output every `every` s (each output time adds a short step): saves all, shape (k, *grid)
        times = [min(every * k, horizon) for k in range(1, math.ceil(horizon / every - 1e-9) + 1)]
    sol = solve(dyn, grid, l, times, settings=settings, **kw)
    run = time.perf_counter() - t0
    np.save(out, np.asarray(sol.final if every is None else sol.values))  # float32/64, as solved
    res.update(run_s=run, compile_s=compile_s, steps=sol.steps, dt=sol.dt, peak_mb=_peak_mb())
    return res


def _same_input(l, ours, grid, dtype: str):
    """hjreach's initial values ``l`` (or the quad's cost) on its grid ``ours``, computed in
    float64, rounded to ``dtype`` for the peer on its ``grid``: both libraries start every solve
    from the same array, so that their float32 answers' distances from float64 measure the
    solvers' round-off only (the peer's own ``l`` from its float32 nodes differs by a few ulp,
    which the Air3D edges amplify)."""
    import jax.numpy as jnp
    import numpy as np

    if not np.allclose(np.asarray(grid.states, np.float64), ours.states, rtol=0, atol=1e-5):
        raise RuntimeError("hj_reachability's grid nodes differ from hjreach's")
    return jnp.asarray(np.asarray(l, np.float64).astype(dtype))


def _peer_dynamics(hj, model):
    """An hjreach `AffineDynamics` behind hj_reachability's `ControlAndDisturbanceAffineDynamics`:
    the same drift, input matrices, modes and input boxes (hj_reachability runs hjreach's model)."""
    import jax.numpy as jnp

    def box(s):
        return hj.sets.Box(jnp.asarray(s.lo), jnp.asarray(s.hi))

    class Peer(hj.ControlAndDisturbanceAffineDynamics):
        def __init__(self):
            super().__init__(
                model.control_mode,
                model.disturbance_mode,
                box(model.control_set),
                box(model.disturbance_set),
            )

        def open_loop_dynamics(self, x, t):
            return model.drift(x)

        def control_jacobian(self, x, t):
            return model.control_matrix(x)

        def disturbance_jacobian(self, x, t):
            return model.disturbance_matrix(x)

    return Peer()


def run_peer(
    problem: str,
    shape,
    out: str,
    dtype: str = "float32",
    horizon: float | None = None,
    boundary: str = "extrapolate_away",
    convergence: bool = False,
    cap: float | None = None,
    every: float | None = None,
) -> dict:
    import jax

    if dtype == "float64":  # hj_reachability computes in the dtype of the arrays it is given
        jax.config.update("jax_enable_x64", True)
    import hj_reachability as hj
    import jax.numpy as jnp
    import numpy as np

    lo, hi, per = DOMAIN[problem]
    pdims = tuple(i for i, p in enumerate(per) if p) or None
    if boundary == "extrapolate_away":
        grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
            hj.sets.Box(np.array(lo), np.array(hi)),
            shape,
            periodic_dims=pdims[0] if pdims and len(pdims) == 1 else pdims,
        )
    else:  # zero-slope ghost cells, hjreach's "constant" (not built into hj_reachability)

        def edge(x, w):
            return jnp.pad(x, ((w, w),), "edge")

        bcs = tuple(hj.boundary_conditions.periodic if p else edge for p in per)
        grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
            hj.sets.Box(np.array(lo), np.array(hi)), shape, boundary_conditions=bcs
        )
    ours_dyn, ours_grid, l, _, _ = hjreach_problem(problem, shape, "float64", cap)
    values = _same_input(l, ours_grid, grid, dtype)
    if problem == "di":

        class AvoidDI(hj.ControlAndDisturbanceAffineDynamics):
            def __init__(self):
                super().__init__(
                    "max",
                    "min",
                    hj.sets.Box(jnp.array([-1.0]), jnp.array([1.0])),
                    hj.sets.Box(jnp.zeros(1), jnp.zeros(1)),
                )

            def open_loop_dynamics(self, x, t):
                return jnp.array([x[1], 0.0 * x[0]])

            def control_jacobian(self, x, t):
                return jnp.array([[0.0], [1.0]])

            def disturbance_jacobian(self, x, t):
                return jnp.zeros((2, 1))

        dyn = AvoidDI()
        settings = hj.SolverSettings.with_accuracy(
            "very_high", hamiltonian_postprocessor=hj.solver.backwards_reachable_tube
        )
    elif problem == "air3d":
        dyn = hj.systems.Air3d()
        settings = hj.SolverSettings.with_accuracy(
            "very_high", hamiltonian_postprocessor=hj.solver.backwards_reachable_tube
        )
    else:
        dyn = _peer_dynamics(hj, ours_dyn)
        cost = values
        settings = hj.SolverSettings.with_accuracy(
            "very_high", value_postprocessor=lambda t, v: jnp.maximum(v, cost)
        )
    horizon = HORIZON[problem] if horizon is None else horizon
    times = jnp.array([0.0, -horizon])
    res = {
        "lib": "hj_reachability",
        "version": hj.__version__ if hasattr(hj, "__version__") else "0.7.0",
        "problem": problem,
        "shape": list(shape),
        "rss_setup_mb": _peak_mb(),
    }
    if convergence:
        res.update(_peer_convergence(hj, settings, dyn, grid, values, every, per))
        return res
    t0 = time.perf_counter()
    compiled = hj.solve.lower(settings, dyn, grid, times, values, progress_bar=False).compile()
    res["compile_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    out_values = compiled(settings, grid, times, values)
    out_values = jax.block_until_ready(out_values)
    res["run_s"] = time.perf_counter() - t0
    res["dtype"] = str(out_values.dtype)
    if str(out_values.dtype) != dtype:
        raise RuntimeError(f"hj_reachability solved in {out_values.dtype}, asked for {dtype}")
    np.save(out, np.asarray(out_values[-1]))
    res["peak_mb"] = _peak_mb()
    return res


def track_problem(shape=None):
    """The x/y tracking max-cost solve of ``hjreach synth quad10d`` with the default parameters and
    preset (the real use of the solver): its parameters ``p``, ``preset``, ``model``, ``grid``,
    ``cost``, ``settings`` and convergence ``test``, exactly as `synth.quad10d.tracking._max_cost`
    sets them up; ``shape`` replaces the preset's grid."""
    from synth.quad10d import config, tracking

    p = dict(config.DEFAULT_PARAMS)
    preset = config.PRESETS["default"]
    model = config.models(p)[0]
    grid = tracking.tracking_grid(p, tuple(shape or preset["track_xy"]))
    scheme = preset["track_scheme"]["xy"]
    cost, settings = tracking.max_cost_problem(grid, scheme, solver=preset["solver"])
    test = tracking.convergence_test(p)
    return {
        "p": p,
        "preset": preset,
        "model": model,
        "grid": grid,
        "cost": cost,
        "settings": settings,
        "test": test,
    }


def run_track_hjreach(shape, out: str) -> dict:
    """hjreach on `track_problem`: the synthesis' own call (`tracking._max_cost`), timed after a
    call with a tiny safeguard that compiles the same program."""
    import numpy as np

    from synth.quad10d import tracking

    tp = track_problem(shape)
    p, preset, model, grid = tp["p"], tp["preset"], tp["model"], tp["grid"]
    scheme = preset["track_scheme"]["xy"]
    res = {"lib": "hjreach", "shape": list(grid.shape), "rss_setup_mb": _peak_mb()}
    t0 = time.perf_counter()
    tracking._max_cost(
        model, grid, {**p, "track_max_time": 1e-3}, scheme, False, solver=preset["solver"]
    )
    res["conv_compile_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = tracking._max_cost(model, grid, p, scheme, False, solver=preset["solver"])
    res.update(
        conv_s=time.perf_counter() - t0,
        conv_tau=float(sol.times[-1]),
        converged=bool(sol.converged),
        residual=float(sol.residual),
        conv_steps=int(sol.steps),
        dt=float(sol.dt),
        v_origin=float(grid.interpolate(sol.final, np.zeros(grid.ndim))),
        settings=repr(sol.settings),
    )
    np.save(out, np.asarray(sol.final))
    return res


def run_track_peer(shape, out: str, every: float) -> dict:
    """hj_reachability on `track_problem`: the same model (hjreach's drift and input matrices
    behind hj_reachability's affine-dynamics interface), grid, capped cost with V <- max(V, l),
    zero-slope ("edge") ghost cells, WENO5 + TVD-RK3 + global LF ("very_high"), float32, run to
    the same interior test in chunks of ``every`` seconds (hjreach's check interval)."""
    import hj_reachability as hj
    import jax.numpy as jnp
    import numpy as np

    tp = track_problem(shape)
    model, grid, cost, settings, test = (
        tp[k] for k in ("model", "grid", "cost", "settings", "test")
    )
    if (settings.scheme, settings.integrator, settings.dissipation, settings.cfl) != (
        "weno5",
        "rk3",
        "global",
        0.75,
    ):
        raise RuntimeError(f"the peer has no run of the synthesis' settings {settings}")

    def edge(x, w):
        return jnp.pad(x, ((w, w),), "edge")

    hgrid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array(grid.lo), np.array(grid.hi)),
        grid.shape,
        boundary_conditions=(edge,) * grid.ndim,
    )
    if not np.allclose(np.asarray(hgrid.states), grid.states, rtol=0, atol=1e-6):
        raise RuntimeError("hj_reachability's grid nodes differ from hjreach's")

    values = jnp.asarray(cost, jnp.float32)
    hj_settings = hj.SolverSettings.with_accuracy(
        "very_high", value_postprocessor=lambda t, v: jnp.maximum(v, values)
    )
    res = {"lib": "hj_reachability", "shape": list(grid.shape), "rss_setup_mb": _peak_mb()}
    res.update(
        _peer_convergence(
            hj,
            hj_settings,
            _peer_dynamics(hj, model),
            hgrid,
            values,
            every,
            grid.periodic,
            tol=test["tol"],
            rtol=test["rtol"],
            margin=test["interior_margin"],
            max_time=test["max_time"],
            steps_per_check=test["check_every"],
            out=out,
        )
    )
    res["v_origin"] = float(grid.interpolate(np.load(out), np.zeros(grid.ndim)))
    return res


def _peer_convergence(
    hj,
    settings,
    dyn,
    grid,
    values,
    every: float,
    per,
    *,
    tol: float = CONV_TOL,
    rtol: float = 1e-2,
    margin: int = 3,
    max_time: float = CONV_MAX_TIME,
    steps_per_check: int = 20,
    out: str | None = None,
) -> dict:
    """hj_reachability to the convergence test of `hjreach.solver.solve_to_convergence`: the rate
    max |dV| / D over the cells >= ``margin`` from the non-periodic edges, D = ``every`` (hjreach's
    check interval, ``steps_per_check`` of its CFL steps, which are hj_reachability's: the same
    bound), stopped when below ``tol`` and below ``rtol`` times the largest rate so far (this one
    included) or below 16 eps max|V| / D; in chunks of D with `hj.step`. ``out``: save V there."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    inner = tuple(
        slice(None) if p else slice(margin, n - margin) for p, n in zip(per, values.shape)
    )
    dtype = values.dtype

    def chunk(t, v, d):
        return hj.step(
            settings, dyn, grid, jnp.asarray(t, dtype), v, jnp.asarray(t - d, dtype), False
        )

    t0 = time.perf_counter()
    jax.block_until_ready(chunk(0.0, values, every))  # compiles (the same program every chunk)
    compile_s = time.perf_counter() - t0
    eps = float(jnp.finfo(dtype).eps)
    t, v, peak, rate, checks, converged = 0.0, values, 0.0, float("inf"), 0, False
    t0 = time.perf_counter()
    while -t < max_time * (1 - 1e-9):
        d = min(every, max_time + t)
        v1 = chunk(t, v, d)
        rate = float(jnp.max(jnp.abs(v1 - v)[inner])) / d
        floor = 16 * eps * float(jnp.max(jnp.abs(v1)[inner])) / d
        peak, t, v, checks = max(peak, rate), t - d, v1, checks + 1
        if rate < tol and (rate <= rtol * peak or rate <= floor):
            converged = True
            break
    v = jax.block_until_ready(v)
    if out:
        np.save(out, np.asarray(v))
    centre = tuple(n // 2 for n in values.shape)  # the origin: every axis is symmetric, n odd
    return {
        "conv_s": time.perf_counter() - t0,
        "conv_compile_s": compile_s,
        "conv_tau": -t,
        "converged": converged,
        "residual": rate,
        "conv_steps": steps_per_check * checks,
        "v_origin": float(v[centre]),
    }


# ---------------------------------------------------------------------------------------------
def _child(args) -> None:
    if args.child == "machine":
        print("RESULT " + json.dumps(_machine()), flush=True)
        return
    if args.problem == "track":
        shape = tuple(args.shape) if args.shape else None
        res = (
            run_track_hjreach(shape, args.out)
            if args.child == "hjreach"
            else run_track_peer(shape, args.out, args.every)
        )
        print("RESULT " + json.dumps(res), flush=True)
        return
    dtype = "float64" if args.child.endswith("64") else "float32"
    if args.child.startswith("hjreach"):
        res = run_hjreach(
            args.problem,
            tuple(args.shape),
            args.out,
            convergence=args.convergence,
            dtype=dtype,
            cap=args.cap,
            horizon=args.horizon,
            round_l=args.round_l,
            every=args.every,
            boundary=args.boundary,
        )
    else:
        res = run_peer(
            args.problem,
            tuple(args.shape),
            args.out,
            dtype=dtype,
            horizon=args.horizon,
            boundary=args.boundary,
            convergence=args.convergence,
            cap=args.cap,
            every=args.every,
        )
    print("RESULT " + json.dumps(res), flush=True)


def _spawn(
    lib: str,
    problem: str,
    shape,
    out: str,
    convergence: bool = False,
    cap: float | None = None,
    round_l: str | None = None,
    boundary: str = "extrapolate_away",
    every: float | None = None,
) -> dict:
    cmd = (
        [
            sys.executable,
            __file__,
            "--child",
            lib,
            "--problem",
            problem,
            "--out",
            out,
            "--boundary",
            boundary,
            "--shape",
            *map(str, shape),
        ]
        + (["--convergence"] if convergence else [])
        + (["--cap", str(cap)] if cap is not None else [])
        + (["--round-l", round_l] if round_l is not None else [])
        + (["--every", repr(every)] if every is not None else [])
    )
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"{lib} {problem} failed (rc {proc.returncode}):\n{proc.stderr[-3000:]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="51^3 and 21^4 instead of 101^3 and 31^4")
    ap.add_argument(
        "--problems",
        nargs="+",
        default=None,
        choices=["air3d", "quad", "di"],
        help="default: air3d quad (with --float32-gap: di air3d)",
    )
    ap.add_argument(
        "--float32-gap",
        action="store_true",
        help="only the float32 drift table: both libraries, both ghost-cell closures, each "
        "float32 answer against the same library's float64 answer, over refinements",
    )
    ap.add_argument(
        "--gap-max-cells",
        type=float,
        default=2e6,
        help="--float32-gap: skip grids with more nodes than this",
    )
    ap.add_argument(
        "--boundary", choices=BOUNDARIES, default="extrapolate_away", help=argparse.SUPPRESS
    )
    ap.add_argument(
        "--runs",
        type=int,
        default=3,
        help="timed runs per library and problem, interleaved (hjreach, peer, hjreach, ...); the "
        "ratio is that of the medians (default 3)",
    )
    ap.add_argument("--no-convergence", action="store_true", help="skip the convergence run")
    ap.add_argument(
        "--convergence-only",
        action="store_true",
        help="only the convergence run (both libraries; the preset's grid, 15x29x9x21 with --quick)",
    )
    ap.add_argument(
        "--no-reference",
        action="store_true",
        help="skip hjreach's float64 reference solve (when the float64 agreement is off)",
    )
    ap.add_argument(
        "--float64",
        action="store_true",
        help="also solve with both libraries in float64 and print their same-scheme agreement "
        "(on by default with --quick; adds ~2 min at quick sizes)",
    )
    ap.add_argument(
        "--no-float64", action="store_true", help="skip the float64 agreement with --quick"
    )
    ap.add_argument(
        "--child",
        choices=["hjreach", "hjreach64", "peer", "peer64", "machine"],
        help=argparse.SUPPRESS,
    )
    ap.add_argument("--horizon", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--every", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument(
        "--round-l", choices=["all", "edge", "interior"], default=None, help=argparse.SUPPRESS
    )
    ap.add_argument(
        "--sensitivity",
        action="store_true",
        help="float64 hjreach: effect of rounding l to float32 (everywhere / only within "
        f"{EDGE_BAND} cells of the non-periodic edges / only inside them), per problem",
    )
    ap.add_argument("--problem", help=argparse.SUPPRESS)
    ap.add_argument("--shape", nargs="+", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--convergence", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--cap", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args)
        return

    import numpy as np

    if args.float32_gap:
        float32_gap_table(args.problems or ["di", "air3d"], args.gap_max_cells)
        return
    args.problems = args.problems or ["air3d", "quad"]
    size = "quick" if args.quick else "full"
    if args.convergence_only:
        with tempfile.TemporaryDirectory() as tmp:
            track_convergence(tmp, TRACK_SHAPES[size])
        return
    float64 = args.float64 or (args.quick and not args.no_float64)
    agree: list[float] = []
    print(
        f"hjreach vs hj_reachability, {size} sizes, WENO5 + TVD-RK3 + CFL 0.75 + global LF, float32, "
        f"{os.cpu_count()} CPU cores"
    )
    ratios = []
    runs = max(1, int(args.runs))
    with tempfile.TemporaryDirectory() as tmp:
        machine = _spawn("machine", "none", [1], str(Path(tmp) / "machine.npy"))
        print(
            f"machine: attainable {machine['gflops']:.1f} Gflop/s float32 (fused Horner polynomial; "
            + ", ".join(f"{v:.1f} at {w} bits" for w, v in machine["gflops_by_width"].items())
            + f"), copy bandwidth {machine['gbs']:.1f} GB/s (y = x + 1, 256 MB), {machine['devices']} "
            f"XLA device(s); floor counts {FLOP_PER_AXIS} d + {FLOP_FIXED} flop and "
            f"{BYTES_PER_POINT} B per point per stage (the derivation is in this script)"
        )
        for problem in args.problems:
            shape = SIZES[size][problem]
            a_out, b_out = (
                str(Path(tmp) / f"{problem}_hjreach.npy"),
                str(Path(tmp) / f"{problem}_peer.npy"),
            )
            r_out = str(Path(tmp) / f"{problem}_ref64.npy")
            a_runs, b_runs = [], []
            for k in range(runs):  # interleaved, so that a change in the machine's load hits both
                a_runs.append(_spawn("hjreach", problem, shape, a_out))
                b_runs.append(_spawn("peer", problem, shape, b_out))
            a = {**a_runs[0], "run_s": statistics.median(r["run_s"] for r in a_runs)}
            b = {**b_runs[0], "run_s": statistics.median(r["run_s"] for r in b_runs)}
            a["peak_mb"] = max(r["peak_mb"] for r in a_runs)
            b["peak_mb"] = max(r["peak_mb"] for r in b_runs)
            va, vb = np.load(a_out), np.load(b_out)
            diff = float(np.max(np.abs(va - vb)))
            vrange = float(vb.max() - vb.min())
            per = DOMAIN[problem][2]
            inner = tuple(slice(None) if p else slice(3, n - 3) for p, n in zip(per, shape))
            diff_in = float(np.max(np.abs(va - vb)[inner]))
            ratio = b["run_s"] / a["run_s"]
            ratios.append(ratio)
            grid_s = "x".join(map(str, shape))
            print(
                f"\n{problem} {grid_s}, horizon {HORIZON[problem]} s ({a['steps']} steps of <= {a['dt']:.4g} s)"
            )
            print(
                f"  hjreach          run {a['run_s']:8.2f} s   compile {a['compile_s']:6.2f} s   "
                f"peak RSS {a['peak_mb']:7.0f} MB"
            )
            print(
                f"  hj_reachability  run {b['run_s']:8.2f} s   compile {b['compile_s']:6.2f} s   "
                f"peak RSS {b['peak_mb']:7.0f} MB"
            )
            if runs > 1:
                print(
                    "  runs (s, in order): hjreach "
                    + ", ".join(f"{r['run_s']:.2f}" for r in a_runs)
                    + "; hj_reachability "
                    + ", ".join(f"{r['run_s']:.2f}" for r in b_runs)
                    + f"; the run times above are the medians of {runs}"
                )
            print(f"  ratio (hj_reachability / hjreach run time): {ratio:.2f}x")
            ar, mem = floor_s(problem, shape, int(a["steps"]), machine)
            fl = max(ar, mem)
            print(
                f"  floor: arithmetic {ar:.2f} s ({flop_per_point(len(shape))} flop x "
                f"{math.prod(shape)} points x 3 stages x {a['steps']} steps at "
                f"{machine['gflops']:.1f} Gflop/s), memory {mem:.2f} s ({BYTES_PER_POINT} B per "
                f"point per stage at {machine['gbs']:.1f} GB/s); hjreach {a['run_s'] / fl:.2f}x the "
                f"floor, hj_reachability {b['run_s'] / fl:.2f}x"
            )
            print(
                f"  max |V_hjreach - V_hj_reachability| = {diff:.3e}  "
                f"(value range {vrange:.3g}; relative {diff / vrange:.2e}); "
                f">= 3 cells from non-periodic edges: {diff_in:.3e} (relative {diff_in / vrange:.2e})"
            )
            if float64 or not args.no_reference:
                a64 = _spawn("hjreach64", problem, shape, r_out)
                ref = np.load(r_out)
                if float64:
                    p_out = str(Path(tmp) / f"{problem}_peer64.npy")
                    b64 = _spawn("peer64", problem, shape, p_out)
                    ref_b = np.load(p_out)
                    d64 = float(np.max(np.abs(ref - ref_b)))
                    r64 = float(ref_b.max() - ref_b.min())
                    agree.append(d64 / r64)
                    print(
                        f"  SAME SCHEME, float64 (both libraries, jax_enable_x64): max |V_hjreach - "
                        f"V_hj_reachability| = {d64:.3e} (relative {d64 / r64:.2e} of the value range; "
                        f"criterion 1e-4: {'met' if d64 / r64 <= 1e-4 else 'NOT met'}); float64 run "
                        f"{a64['run_s']:.2f} s vs {b64['run_s']:.2f} s"
                    )
                ea, eb = float(np.max(np.abs(va - ref))), float(np.max(np.abs(vb - ref)))
                ea_in, eb_in = (
                    float(np.max(np.abs(va - ref)[inner])),
                    float(np.max(np.abs(vb - ref)[inner])),
                )
                if args.sensitivity:
                    parts = []
                    for w in ("all", "edge", "interior"):
                        s_out = str(Path(tmp) / f"{problem}_round_{w}.npy")
                        _spawn("hjreach64", problem, shape, s_out, round_l=w)
                        ds = np.abs(np.load(s_out) - ref)
                        parts.append(
                            f"{w} {float(ds.max()) / vrange:.2e} (>= 3 cells: "
                            f"{float(ds[inner].max()) / vrange:.2e})"
                        )
                    print(
                        f"  float64 sensitivity, l rounded to float32 in cells [all | within {EDGE_BAND} of "
                        f"non-periodic edges | the rest], relative change: " + ", ".join(parts)
                    )
                print(
                    f"  float32 error against the float64 answer: hjreach {ea:.3e}, hj_reachability "
                    f"{eb:.3e} (relative {ea / vrange:.2e}, {eb / vrange:.2e}); >= 3 cells from "
                    f"non-periodic edges: relative {ea_in / vrange:.2e}, {eb_in / vrange:.2e}"
                )
        if "quad" in args.problems and not args.no_convergence:
            track_convergence(tmp, TRACK_SHAPES[size])
    if agree:
        print(
            f"\nsame-scheme agreement in float64: max relative difference {max(agree):.2e} "
            f"(criterion 1e-4: {'met' if max(agree) <= 1e-4 else 'NOT met'})"
        )
    print(f"\nspeedup vs hj_reachability: min {min(ratios):.2f}x")


def track_convergence(tmp: str, shape=None) -> dict:
    """Time to convergence of the x/y tracking solve of ``hjreach synth quad10d`` (`track_problem`)
    for both libraries, the peer under the same interior test with the same check interval; prints
    both runs, the ratio and the two converged tables' difference."""
    import numpy as np

    tp = track_problem(shape)
    model, grid, settings, test = tp["model"], tp["grid"], tp["settings"], tp["test"]
    shape = grid.shape
    out = {k: str(Path(tmp) / f"track_{k}.npy") for k in ("hjreach", "peer")}
    a = _spawn("hjreach", "track", shape, out["hjreach"])
    every = test["check_every"] * a["dt"] * (1 - 1e-6)  # (check_every steps, the last a hair short)
    b = _spawn("peer", "track", shape, out["peer"], every=every)
    print(
        f"\nFaSTrack x/y tracking solve of `hjreach synth quad10d` (default parameters, "
        f"{type(model).__name__}, grid {'x'.join(map(str, shape))}, cost min(x_r^2, "
        f"{float(tp['cost'].max()):g}), {settings.scheme.upper()} + {settings.integrator.upper()} + "
        f"global LF, zero-slope ghost cells, {settings.dtype}) to convergence: max |dV/dtau| < "
        f"{test['tol']:g} m^2/s and < {test['rtol']:g} x its peak over cells >= "
        f"{test['interior_margin']} from the boundary, checked every {test['check_every']} CFL "
        f"steps ({every:.4g} s), safeguard {test['max_time']:g} s:"
    )
    for lib, r in (("hjreach", a), ("hj_reachability", b)):
        print(
            f"  {lib:<15} converged={r['converged']} at tau = {r['conv_tau']:.3f} s "
            f"({r['conv_steps']} steps, last rate {r['residual']:.3e}) in {r['conv_s']:.2f} s "
            f"(+ compile {r['conv_compile_s']:.2f} s); V(0) = {r['v_origin']:.4f} m^2 -> sqrt = "
            f"{math.sqrt(max(r['v_origin'], 0)):.4f} m"
        )
    va, vb = np.load(out["hjreach"]), np.load(out["peer"])
    rng = float(va.max() - va.min())
    print(
        f"  ratio (time to convergence): {b['conv_s'] / a['conv_s']:.2f}x; converged tables: "
        f"max |V_hjreach - V_hj_reachability| = {float(np.abs(va - vb).max()):.3e} (relative "
        f"{float(np.abs(va - vb).max()) / rng:.2e} of the range)"
    )
    return {"hjreach": a, "peer": b}


def float32_gap_table(problems, max_cells: float) -> None:
    """Each library's float32 answer against its own float64 answer, per ghost-cell closure and grid.

    ``rel`` is the max gap over the value range; ``norm`` divides the gap by what a stable scheme
    accumulates, ``steps * 2^-24 * max|V|`` (steps of hjreach's schedule, which hj_reachability
    shares): a constant ``norm`` under refinement is round-off that is not amplified.
    """
    import numpy as np

    print(
        f"float32 - float64 gap per library (WENO5 + TVD-RK3 + CFL 0.75 + global LF), "
        f"{os.cpu_count()} CPU cores; rel = gap / value range, norm = gap / (steps 2^-24 max|V|)"
    )
    print(
        f"{'problem':>8} {'grid':>12} {'boundary':>17} {'steps':>6} | {'hjreach rel':>11} {'norm':>7} | "
        f"{'hj_reach. rel':>13} {'norm':>7} | wall s (hjreach f32, hj_reach. f32)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for problem in problems:
            for shape in GAP_SHAPES[problem]:
                if math.prod(shape) > max_cells:
                    continue
                for bnd in BOUNDARIES:
                    out = {
                        k: str(Path(tmp) / f"{k}.npy")
                        for k in ("hjreach", "hjreach64", "peer", "peer64")
                    }
                    res = {k: _spawn(k, problem, shape, out[k], boundary=bnd) for k in out}
                    steps = res["hjreach"]["steps"]
                    row = []
                    for lib in ("hjreach", "peer"):
                        v32 = np.load(out[lib]).astype(np.float64)
                        v64 = np.load(out[lib + "64"])
                        gap = float(np.max(np.abs(v32 - v64)))
                        row += [
                            gap / float(v64.max() - v64.min()),
                            gap / (steps * 2.0**-24 * float(np.abs(v64).max())),
                        ]
                    print(
                        f"{problem:>8} {'x'.join(map(str, shape)):>12} {bnd:>17} {steps:>6} | "
                        f"{row[0]:11.2e} {row[1]:7.2f} | {row[2]:13.2e} {row[3]:7.2f} | "
                        f"{res['hjreach']['run_s']:.1f}, {res['peer']['run_s']:.1f}",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
