"""Where one solver step's time goes: the passes XLA makes over the grid, and what each piece costs.

For a benchmark problem (`solver_vs_hj_reachability.py`'s Air3D or quad x-subsystem, same scheme),
this compiles hjreach's stepping loop and prints, from XLA's optimized HLO of the loop body:

- every fusion that writes a grid-sized (or padded-grid-sized) array, in execution order, with its
  output shape: each one is a pass over the grid whose result is materialized in memory;
- the count of such passes per RK stage (three stages per TVD-RK3 step);

then times the pieces in isolation (best of ``--reps``, jitted, float32): the ghost-cell padding of
one axis, the WENO5 one-sided derivative pair of one axis, one whole right-hand side (a stage), and
one RK3 step inside the solver's loop (from a solve of ``--steps`` steps). The figures set the
per-stage work against `solver_vs_hj_reachability.py`'s floor count (`FLOP_PER_AXIS`).

    python benchmarks/stage_profile.py --problem quad --shape 31 31 31 31
    python benchmarks/stage_profile.py --problem air3d --shape 101 101 101 --hlo air3d.hlo

On a shared machine the timings move by 10-30 % between runs: compare pieces within one run.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from solver_vs_hj_reachability import SIZES, best_time, flop_per_point, hjreach_problem

FUSION = re.compile(r"^\s*(?:ROOT )?%(\S+) = (\S+?)\[([\d,]*)\]\S* fusion\(")


def grid_passes(hlo: str, shape: tuple[int, ...]) -> list[tuple[str, tuple[int, ...]]]:
    """(name, output shape) of the fusions in the loop body that write an array with at least the
    grid's number of points (padded copies included), in the order of the scheduled HLO."""
    loop = re.search(r"while\([^)]*\), condition=%\S+, body=%([^,\s]+)", hlo)
    if loop is None:
        raise SystemExit("no while loop in the HLO: the stepping loop was not found")
    m = re.search(r"\n%" + re.escape(loop.group(1)) + r" [^\n]*\{\n(.*?)\n\}", hlo, re.DOTALL)
    body = m.group(1) if m else hlo
    n = math.prod(shape)
    out = []
    for line in body.splitlines():
        f = FUSION.match(line)
        if not f:
            continue
        dims = tuple(int(x) for x in f.group(3).split(",") if x)
        if dims and math.prod(dims) >= n:
            out.append((f.group(1), dims))
    return out


def stage_rhs(dyn, grid, prog, v0):
    """(the solver's right-hand side, one RK stage, jitted as its loops are, with the program's
    vector width; ``v0`` carried with the program's lane slots), as the stepping loop runs it."""
    import jax
    import jax.numpy as jnp

    from hjreach.solver import solvers as S

    fill = S._lane_fill(grid, prog)
    alpha = S._alpha_grid(dyn, grid, jnp.dtype(prog.dtype), None, fill)
    rhs = jax.jit(
        S._make_rhs(dyn, grid, prog, alpha),
        compiler_options=S._compile_options(prog.vector_width),
    )
    return rhs, S._lane_pad(jnp.asarray(v0), grid.ndim, fill)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problem", choices=["air3d", "quad"], default="quad")
    ap.add_argument("--shape", nargs="+", type=int, help="default: the benchmark's full size")
    ap.add_argument("--reps", type=int, default=10, help="timed repetitions per piece (best of)")
    ap.add_argument("--steps", type=int, default=30, help="RK3 steps in the timed solve")
    ap.add_argument("--hlo", help="also write the loop's optimized HLO to this file")
    ap.add_argument(
        "--lanes",
        type=int,
        default=None,
        help="SolverSettings.lanes (default: the settings' own; 1: the innermost axis unpadded)",
    )
    ap.add_argument(
        "--vector-width",
        type=int,
        default=None,
        help="SolverSettings.vector_width in bits (default: the settings' own)",
    )
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np

    from hjreach.solver import boundary as bc_mod
    from hjreach.solver import solve
    from hjreach.solver import solvers as S
    from hjreach.solver import upwind as U

    shape = tuple(args.shape or SIZES["full"][args.problem])
    dyn, grid, l, kw, settings = hjreach_problem(args.problem, shape)
    import dataclasses

    if args.lanes is not None:
        settings = dataclasses.replace(settings, lanes=args.lanes)
    if args.vector_width is not None:
        settings = dataclasses.replace(settings, vector_width=args.vector_width)
    _, prog, v0, aux = S._prepare(
        dyn, grid, l, kw["kind"], settings, None, kw.get("cost"), track_ttr=False
    )
    dt = np.float32(1e-4)
    aux_j = {k: jnp.asarray(v) for k, v in aux.items()}
    lowered = S._advance(prog.vector_width).lower(
        dyn, grid, prog, jnp.asarray(v0), None, np.float32(0), 3, dt, dt, aux_j
    )
    hlo = lowered.compile().as_text()
    if args.hlo:
        Path(args.hlo).write_text(hlo)
    passes = grid_passes(hlo, shape)
    pts = math.prod(shape)
    print(
        f"{args.problem} {'x'.join(map(str, shape))} ({pts} points), WENO5 + TVD-RK3 + global LF, "
        f"float32, jax {jax.__version__}, {os.cpu_count()} CPU cores, innermost axis carried "
        f"with {S._lane_fill(grid, prog)} lane slots (lanes={prog.lanes}), vectors of "
        f"{prog.vector_width} bits"
    )
    print(f"grid-sized passes in one RK3 step (XLA's fusions that write >= {pts} values):")
    for name, dims in passes:
        print(f"  {name:<34} -> {'x'.join(map(str, dims))}")
    print(
        f"  {len(passes)} passes per step, {len(passes) / 3:.1f} per stage (one pass per stage is "
        "the fewest the scheme allows)"
    )

    v = jnp.asarray(v0)
    options = S._compile_options(prog.vector_width)
    width = U.SCHEMES["weno5"][1]
    print(f"pieces (best of {args.reps}):")
    for i in range(grid.ndim):
        bc = bc_mod.periodic if grid.periodic[i] else bc_mod.BOUNDARIES[settings.boundary]
        pad = jax.jit(lambda v, i=i, bc=bc: bc(v, i, width), compiler_options=options)
        pair = jax.jit(
            lambda v, i=i, bc=bc: U.weno5(bc(v, i, width), i, grid.spacing[i]),
            compiler_options=options,
        )
        tp, tw = best_time(pad, v, args.reps), best_time(pair, v, args.reps)
        print(
            f"  axis {i}: ghost cells {tp * 1e3:7.2f} ms, pad + WENO5 pair {tw * 1e3:7.2f} ms "
            f"({tw / pts * 1e9:.2f} ns per point)"
        )
    rhs, v_in = stage_rhs(dyn, grid, prog, v0)
    t_rhs = best_time(rhs, v_in, args.reps)
    flop = flop_per_point(grid.ndim)
    print(
        f"  one right-hand side (a stage, alone): {t_rhs * 1e3:.2f} ms = {t_rhs / pts * 1e9:.2f} ns "
        f"per point, {flop * pts / t_rhs / 1e9:.1f} Gflop/s at the floor's {flop} flop per point"
    )
    step = float(solve(dyn, grid, l, [1e-6], settings=settings, **kw).dt)  # compiles; the CFL step
    t0 = time.perf_counter()
    sol = solve(dyn, grid, l, [step * args.steps], settings=settings, **kw)
    t_solve = time.perf_counter() - t0
    per_stage = t_solve / sol.steps / 3
    print(
        f"  in the solver's loop: {sol.steps} steps in {t_solve:.2f} s = {per_stage * 1e3:.2f} ms "
        f"per stage ({per_stage / pts * 1e9:.2f} ns per point, "
        f"{flop * pts / per_stage / 1e9:.1f} Gflop/s at the floor's count)"
    )


if __name__ == "__main__":
    main()
