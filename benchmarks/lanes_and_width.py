"""One stage's time against the innermost axis's length: padded to whole vectors or not, at 256-
and 512-bit vectors (`SolverSettings.lanes`, `SolverSettings.vector_width`).

For a benchmark problem (`solver_vs_hj_reachability.py`'s Air3D or quad x-subsystem, WENO5 + RK3 +
global LF, float32) on ``BASE x n`` for each ``n`` given, this jits the solver's right-hand side
(one RK stage) under four settings and times them alternately (the median of ``--rounds`` rounds
of ``--calls`` calls each, so a slow spell of the machine hits all four alike):

- ``256/1``: 256-bit vectors, the innermost axis unpadded (lanes 1);
- ``256/8``: 256-bit vectors, the axis padded to a multiple of 8 nodes;
- ``512/1``: 512-bit vectors, unpadded;
- ``512/16``: 512-bit vectors, padded to a multiple of 16 (the defaults since 2026-12-25).

A setting whose padding equals another's at the same width is timed once. The row length that
XLA:CPU's loops see is ``n`` plus the slots (`solvers._lane_fill`).

    python benchmarks/lanes_and_width.py --problem air3d --base 101 101 --n 13 31 41 101
    python benchmarks/lanes_and_width.py --problem quad --base 31 31 31 --n 13 31 41
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from solver_vs_hj_reachability import hjreach_problem
from stage_profile import stage_rhs

SETTINGS = {"256/1": (256, 1), "256/8": (256, 8), "512/1": (512, 1), "512/16": (512, 16)}


def stage_times(problem: str, shape: tuple[int, ...], rounds: int, calls: int) -> dict:
    """{setting: (slots, median ms per stage)} for one grid shape."""
    import numpy as np

    from hjreach.solver import solvers as S

    dyn, grid, l, kw, base = hjreach_problem(problem, shape)
    fns, seen = {}, set()
    for name, (width, lanes) in SETTINGS.items():
        settings = dataclasses.replace(base, vector_width=width, lanes=lanes)
        _, prog, v0, _ = S._prepare(dyn, grid, l, kw["kind"], settings, None, kw.get("cost"))
        fill = S._lane_fill(grid, prog)
        if (width, fill) in seen:
            continue
        seen.add((width, fill))
        rhs, v = stage_rhs(dyn, grid, prog, v0)
        rhs(v).block_until_ready()
        fns[name] = (rhs, v, fill)
    ms = {k: [] for k in fns}
    for _ in range(rounds):
        for k, (f, v, _) in fns.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                out = f(v)
            out.block_until_ready()
            ms[k].append((time.perf_counter() - t0) / calls * 1e3)
    return {k: (fns[k][2], float(np.median(t))) for k, t in ms.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problem", choices=["air3d", "quad"], default="air3d")
    ap.add_argument("--base", nargs="+", type=int, default=[101, 101], help="the outer axes")
    ap.add_argument("--n", nargs="+", type=int, default=[13, 31, 41, 101], help="innermost axis")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--calls", type=int, default=5)
    args = ap.parse_args()
    import jax

    print(
        f"{args.problem}, one stage (WENO5 + global LF, float32), jax {jax.__version__}, "
        f"{os.cpu_count()} CPU cores; median ms of {args.rounds} rounds x {args.calls} calls"
    )
    for n in args.n:
        shape = (*args.base, n)
        res = stage_times(args.problem, shape, args.rounds, args.calls)
        best = min(t for _, t in res.values())
        cells = ", ".join(
            f"{k} (+{fill}) {t:.2f} ms{' *' if t == best else ''}" for k, (fill, t) in res.items()
        )
        print(f"  {'x'.join(map(str, shape))}: {cells}", flush=True)
    print("(+k: slots padded past the innermost axis's last node; *: the fastest)")


if __name__ == "__main__":
    main()
