"""Refinement study of the quad x-subsystem's tracking error bound.

For each tracking grid, the FaSTrack max-cost solve of `synth.quad10d.tracking._max_cost` (cost
x_r^2, capped at (0.8 x_range)^2 = 5.76 m^2, far above every level used; zero-slope ghost cells;
run until the interior rate has stopped) against the double-integrator reference, then the
hand-over level c = max V(0, 0, theta, omega) over the take-over set and the one-hold allowance of
`hold_allowance`. Prints per grid: tau at which the solve stopped, converged, wall time, sqrt(c),
sqrt(c + hold), and the TEB the synthesis ships from that table (`_smooth_and_hold`,
`teb_from_level`: sqrt(c + (f + 1) hold) with the hold taken over the region the tracker holds,
for the default preset's parameters). Then extrapolations in
h = 1 / (n_x - 1) (the grids are refined along every axis together): order 1 from the two finest
grids and Richardson, c(h) = c0 + A h^p with the order p observed on the three finest.
Measured figures: benchmarks/README.md, "quad_teb_refinement.py".

    python benchmarks/quad_teb_refinement.py                       # 17/25/33, the default scheme
    python benchmarks/quad_teb_refinement.py --grids 25,25,13,17 33,33,17,23 41,41,21,29
    python benchmarks/quad_teb_refinement.py --scheme eno2         # the scheme the presets had
    python benchmarks/quad_teb_refinement.py --grids 21,21,21,21 31,31,31,31 --uncapped
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

DEFAULT_GRIDS = ("17,17,9,11", "25,25,13,17", "33,33,17,23")


def one(
    shape: tuple[int, ...],
    max_time: float,
    scheme: str,
    tol: float | None = None,
    capped: bool = True,
) -> dict:
    import numpy as np

    from synth.quad10d.config import (
        handover_set,
        make_config,
        models,
        teb_from_level,
        tracked_attitudes,
    )
    from synth.quad10d.tracking import (
        _max_cost,
        _smooth_and_hold,
        _track_grid,
        attitude_nodes,
        handover_level,
        hold_allowance,
    )

    cfg = make_config(
        delta=0.1,
        resolution="default",
        params={"track_max_time": max_time, **({} if tol is None else {"track_tol": tol})},
        ac_period=0.01,
        sc_period=0.01,
    )
    p = cfg.p
    g = _track_grid(
        shape,
        (p["track_x_range"], p["track_v_range"], p["track_theta_range"], p["track_omega_range"]),
    )
    t0 = time.perf_counter()
    sol = _max_cost(models(p)[0], g, p, scheme, False, capped=capped)
    wall = time.perf_counter() - t0
    v = np.asarray(sol.final, float)
    c, arg = handover_level(g, v, handover_set(p))
    tracked = attitude_nodes(g, tracked_attitudes(p))
    hold = hold_allowance(models(p)[0], g, v, c, cfg.sc_period, tracked)
    # the shipped TEB, as synth.quad10d.tracking.solve_tracking derives it from this table
    f = p["teb_hold_factor"]
    level, ship_hold = _smooth_and_hold(
        models(p)[0], g, v, c, p["smooth_teb_xy"], f, cfg.sc_period, tracked
    )
    return {
        "shape": list(shape),
        "tau": float(sol.times[-1]),
        "converged": bool(sol.converged),
        "residual": float(sol.residual),
        "steps": int(sol.steps),
        "v_max": float(v.max()),
        "wall_s": wall,
        "c": c,
        "sqrt_c": math.sqrt(c),
        "hold": hold,
        "teb": math.sqrt(c + hold),
        "ship_hold": ship_hold,
        "teb_shipped": teb_from_level(level, ship_hold, f),
        "argmax": arg,
    }


def richardson(h: list[float], f: list[float]) -> tuple[float, float]:
    """(f0, p) with f = f0 + A h^p through three points (bisection on p; h decreasing)."""
    (h1, h2, h3), (f1, f2, f3) = h, f
    d12, d23 = f1 - f2, f2 - f3
    if d12 == 0 or d23 == 0 or (d12 > 0) != (d23 > 0):
        return float("nan"), float("nan")

    def g(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - d12 / d23

    lo, hi = 0.05, 6.0
    if g(lo) * g(hi) > 0:
        return float("nan"), float("nan")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(lo) * g(mid) <= 0:
            hi = mid
        else:
            lo = mid
    p = 0.5 * (lo + hi)
    a = d23 / (h2**p - h3**p)
    return f3 - a * h3**p, p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grids", nargs="+", default=list(DEFAULT_GRIDS))
    ap.add_argument("--max-time", type=float, default=60.0)
    ap.add_argument(
        "--uncapped", action="store_true", help="the plain x_r^2 cost (the synthesis caps it)"
    )
    ap.add_argument(
        "--tol", type=float, default=None, help="track_tol, m^2/s (default: the parameter's)"
    )
    ap.add_argument(
        "--scheme", default=None, help="tracking scheme (default: the 'default' preset's)"
    )
    args = ap.parse_args()
    if args.scheme is None:
        from synth.quad10d.config import PRESETS

        args.scheme = PRESETS["default"]["track_scheme"]
    print(
        f"tracking scheme {args.scheme}, cost {'x_r^2' if args.uncapped else 'capped'}", flush=True
    )
    rows = []
    for s in args.grids:
        shape = tuple(int(v) for v in s.split(","))
        r = one(shape, args.max_time, args.scheme, args.tol, not args.uncapped)
        rows.append(r)
        print(
            f"{'x'.join(map(str, shape)):>14}  tau {r['tau']:6.2f} s  converged {r['converged']!s:5}  "
            f"residual {r['residual']:.2e}  {r['wall_s']:7.1f} s  sqrt(c) {r['sqrt_c']:.4f} m  "
            f"sqrt(c + hold) {r['teb']:.4f} m  shipped TEB {r['teb_shipped']:.4f} m  "
            f"argmax {r['argmax']}",
            flush=True,
        )
        print("ROW " + json.dumps(r), flush=True)
    if len(rows) >= 2:
        (ha, fa), (hb, fb) = ((1.0 / (r["shape"][0] - 1), r) for r in rows[-2:])
        for key in ("sqrt_c", "teb", "teb_shipped"):
            f0 = fb[key] - (fa[key] - fb[key]) * hb / (ha - hb)
            print(f"order-1 extrapolation of {key} from the two finest grids: {f0:.4f} m")
    if len(rows) >= 3:
        h = [1.0 / (r["shape"][0] - 1) for r in rows[-3:]]
        for key in ("sqrt_c", "teb", "teb_shipped"):
            f0, order = richardson(h, [r[key] for r in rows[-3:]])
            print(
                f"Richardson {key} from the three finest grids: {f0:.4f} m (observed order {order:.2f})"
            )


if __name__ == "__main__":
    main()
