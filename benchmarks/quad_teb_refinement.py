"""Refinement study of the quad x-subsystem's tracking error bound.

For each tracking grid, the FaSTrack max-cost solve of `synth.quad10d.tracking._max_cost` (cost
x_r^2, capped at (0.8 x_range)^2 = 5.76 m^2, far above every level used; zero-slope ghost cells;
run until the interior rate has stopped) against the double-integrator reference, then the
hand-over level c = max V(0, 0, theta, omega) over the take-over set and the one-hold allowance of
`hold_allowance`. Prints per grid: tau at which the solve stopped, converged, wall time, sqrt(c),
sqrt(c + hold), and the TEB the synthesis ships from that table (`_smooth_and_hold`,
`teb_from_level`: sqrt(c + (f + 1) hold) with the hold taken over the region the tracker holds,
for the default preset's parameters). Then extrapolations in
h = 1 / (n - 1), n the node count of the first axis the grids refine (x when every axis is refined
together, v for a series that refines v and omega only): order 1 from the two finest grids and
Richardson, c(h) = c0 + A h^p with the order p observed on the three finest.
Measured figures: benchmarks/README.md, "quad_teb_refinement.py".

    python benchmarks/quad_teb_refinement.py                       # 17/25/33, the default scheme
    python benchmarks/quad_teb_refinement.py --grids 25,25,13,17 33,33,17,23 41,41,21,29
    python benchmarks/quad_teb_refinement.py --scheme eno2         # the scheme the presets had
    python benchmarks/quad_teb_refinement.py --grids 21,21,21,21 31,31,31,31 --uncapped
    python benchmarks/quad_teb_refinement.py --scheme eno2 --horizons 5,10 --grids 25,25,13,17 33,33,17,23
    python benchmarks/quad_teb_refinement.py --scheme eno2 --horizons 5 --grids 29,29,15,21 29,57,15,41 29,113,15,81
    python benchmarks/quad_teb_refinement.py --grids 29,29,15,21 --set track_x_range=1.5
    python benchmarks/quad_teb_refinement.py --scheme eno2 --grids 81,81 161,161 321,321 641,641

Two-axis grids (``--grids 81,81 ...``) study the vertical (z, v_z) tracking table instead: its
hand-over level is the table at the origin and its hold is taken over the whole level set.

``--horizons T1,T2,..``: instead of running each grid until its interior rate has stopped, solve
every grid to the same fixed horizons and give the figures and extrapolations per horizon. The
stopping time of the rate test moves from grid to grid, and the discrete max-cost solution keeps
creeping long after it (numerical dissipation fills the well of V: at 29 x 29 x 15 x 21 ENO2
sqrt(c) is 0.80 m at the stop, 0.85 m at tau = 60 s), so only a fixed horizon refines one
quantity; two horizons whose grid limits agree show that the continuous value has stopped rising.
``--warm`` (with ``--horizons``): each grid starts from the previous grid's last table,
interpolated (and raised to the cost), instead of from the cost: the discrete max-cost problem
has more than one steady state, and this shows which one a start reaches.
``--set NAME=VALUE`` changes a quadrotor parameter (`synth.quad10d.config.DEFAULT_PARAMS`), e.g.
the tracking grid's half-widths.
``--hold-rule ring cells``: read each table with both of the hold allowance's slope rules
(`tracking.hold_allowance`), a row for each (default: the default preset's rule for the table);
``--hold-split`` prints, per row, where the hold's slopes and H*+ come from (`hold_split`).

    python benchmarks/quad_teb_refinement.py --scheme weno5 --horizons 5 --hold-rule ring cells --grids 21,41,11,29 29,57,15,41 41,81,21,57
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
    horizons: tuple[float, ...] = (),
    start=None,
    overrides: dict | None = None,
    split: bool = False,
    rules: tuple[str, ...] = ("ring",),
) -> tuple[list[dict], tuple]:
    """The study's figures for one grid: one row (the solve run until its rate test stops), or one
    row per fixed horizon in ``horizons``; and (grid, last table). ``start`` (grid, table): a
    coarser solve's table to start the fixed-horizon solve from (interpolated, at least the cost).
    ``overrides``: quadrotor parameters (`synth.quad10d.config.DEFAULT_PARAMS`) to change, e.g.
    the tracking grid's half-widths. ``split``: add `hold_split` at the TEB's level to each row.
    ``rules``: the hold's slope rules (`tracking.hold_allowance`), one row per table and rule."""
    import numpy as np

    from synth.quad10d.config import make_config, models, teb_from_level, tracked_attitudes
    from synth.quad10d.tracking import (
        _max_cost,
        attitude_nodes,
        hold_allowance,
        table_levels,
        tracking_grid,
    )

    cfg = make_config(
        delta=0.1,
        resolution="default",
        params={
            "track_max_time": max_time,
            **({} if tol is None else {"track_tol": tol}),
            **(overrides or {}),
        },
        ac_period=0.01,
        sc_period=0.01,
    )
    p = cfg.p
    vertical = len(shape) == 2
    g = tracking_grid(p, shape)
    model = models(p)[1 if vertical else 0]
    t0 = time.perf_counter()
    if horizons:
        from hjreach.solver import solve
        from synth.quad10d.tracking import max_cost_problem

        l, settings = max_cost_problem(g, scheme, capped=capped)
        v0 = l
        if start is not None:
            g0, table0 = start
            at = np.clip(g.states.reshape(-1, g.ndim), g0.lo, g0.hi)
            v0 = np.maximum(np.asarray(g0.interpolate(table0, at), float).reshape(g.shape), l)
        sol = solve(model, g, v0, [0.0, *horizons], kind="max_cost", settings=settings, cost=l)
        tables = [(float(t), np.asarray(v, float)) for t, v in zip(sol.times[1:], sol.values[1:])]
        status = {"converged": None, "residual": None, "steps": None}
    else:
        sol = _max_cost(model, g, p, scheme, False, capped=capped)
        tables = [(float(sol.times[-1]), np.asarray(sol.final, float))]
        status = {
            "converged": bool(sol.converged),
            "residual": float(sol.residual),
            "steps": int(sol.steps),
        }
    wall = time.perf_counter() - t0
    tracked = None if vertical else attitude_nodes(g, tracked_attitudes(p))
    f = p["teb_hold_factor"]
    rows = []
    for (tau, v), rule in ((t, r) for t in tables for r in rules):
        # the hand-over level and the shipped TEB, as synth.quad10d.tracking.solve_tracking
        # derives them from this table; hold: the allowance at the level c alone
        lev = table_levels(model, g, v, p, cfg.sc_period, rule)
        c, arg, level, ship_hold = lev.c, lev.argmax, lev.smooth, lev.hold
        hold = hold_allowance(model, g, v, c, cfg.sc_period, tracked, rule)
        rows.append(
            {
                "shape": list(shape),
                "tau": tau,
                "rule": rule,
                **status,
                "v_max": float(v.max()),
                "v_origin": float(g.interpolate(v, np.zeros((1, g.ndim)))[0]),
                "wall_s": wall,
                "c": c,
                "sqrt_c": math.sqrt(c),
                "hold": hold,
                "teb": math.sqrt(c + hold),
                "ship_hold": ship_hold,
                "teb_shipped": teb_from_level(level, ship_hold, f),
                "hold_factor": f,
                "argmax": arg,
            }
        )
        if split:
            within = None if tracked is None else np.broadcast_to(tracked, v.shape)
            rows[-1]["split"] = hold_split(model, g, v, level + (f + 1.0) * ship_hold, within)
    return rows, (g, tables[-1][1])


def hold_split(model, grid, values, level: float, within) -> dict:
    """Where `tracking.hold_allowance`'s slopes come from, at the TEB's level: per axis, the
    largest secant slope over {V <= level} grown by one node in every direction (what the "ring"
    rule reads: the corners of every cell that meets the set), over pairs with both ends in the
    set, the largest central difference in the set, and the "cells" rule's slope; and the largest
    H*+ over either set."""
    import numpy as np
    from scipy.ndimage import binary_dilation

    from synth.quad10d.tracking import _HoldTerms, edge_max

    v = np.asarray(values, float)
    terms = _HoldTerms.of(model, grid, v)
    inside = v <= level
    grown = binary_dilation(inside, np.ones((3,) * v.ndim, bool))
    if within is not None:
        inside, grown = inside & within, grown & within
    central = np.gradient(v, *grid.spacing)
    out = {
        "h_star_grown": max(float(terms.h_star[grown].max()), 0.0),
        "h_star_set": max(float(terms.h_star[inside].max()), 0.0),
    }
    cells = terms.terms(level, within, "cells")[1]
    for i, d in enumerate(terms.slopes):
        out[f"axis{i}"] = (
            edge_max(d, grown, i),
            edge_max(d, inside, i),
            float(np.abs(central[i][inside]).max()) if inside.any() else 0.0,
            float(cells[i]),
        )
    return out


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
        "--scheme", default=None, help="tracking scheme (default: the default preset's)"
    )
    ap.add_argument(
        "--horizons",
        default=None,
        help="comma-separated fixed horizons (s): solve every grid to these instead of its stop",
    )
    ap.add_argument(
        "--warm",
        action="store_true",
        help="start each grid from the previous grid's last table (with --horizons)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a quadrotor parameter to change (repeatable), e.g. track_x_range=1.5",
    )
    ap.add_argument(
        "--hold-split",
        action="store_true",
        help="print where the hold's slopes come from (`hold_split`) for each row",
    )
    ap.add_argument(
        "--hold-rule",
        nargs="+",
        default=None,
        choices=("ring", "cells"),
        help="the hold allowance's slope rules (tracking.hold_allowance), a row for each "
        "(default: the default preset's)",
    )
    args = ap.parse_args()
    from hjreach.cli import _parse_sets
    from synth.quad10d.config import DEFAULT_PARAMS, MODEL, PRESETS

    overrides = _parse_sets(MODEL, args.set, DEFAULT_PARAMS)
    default = PRESETS["default"]
    print(
        f"tracking scheme {args.scheme or 'as the default preset'}, "
        f"cost {'x_r^2' if args.uncapped else 'capped'}, "
        f"hold rules {', '.join(args.hold_rule or ['as the default preset'])}",
        flush=True,
    )
    horizons = tuple(float(t) for t in args.horizons.split(",")) if args.horizons else ()
    if args.warm and not horizons:
        ap.error("--warm needs --horizons")
    groups: dict[str, list[dict]] = {}
    last = None
    for s in args.grids:
        shape = tuple(int(v) for v in s.split(","))
        group = "z" if len(shape) == 2 else "xy"
        rows, end = one(
            shape,
            args.max_time,
            args.scheme or default["track_scheme"][group],
            args.tol,
            not args.uncapped,
            horizons,
            last if args.warm else None,
            overrides,
            args.hold_split,
            tuple(args.hold_rule or [default["hold_rule"][group]]),
        )
        last = end
        for r in rows:
            stop = (
                f"converged {r['converged']!s:5}  residual {r['residual']:.2e}"
                if r["converged"] is not None
                else "fixed horizon"
            )
            print(
                f"{'x'.join(map(str, shape)):>14}  {r['rule']:5}  tau {r['tau']:6.2f} s  {stop}  "
                f"{r['wall_s']:7.1f} s  sqrt(c) {r['sqrt_c']:.4f} m  V(0) {r['v_origin']:.4f} m^2  "
                f"sqrt(c + hold) {r['teb']:.4f} m  shipped TEB {r['teb_shipped']:.4f} m  "
                f"argmax {r['argmax']}",
                flush=True,
            )
            if "split" in r:
                sp = r["split"]
                print(
                    f"{'':>14}  H*+ max {sp['h_star_grown']:.3f} over the grown set, "
                    f"{sp['h_star_set']:.3f} over the set; slopes (grown secant, secant in the set, "
                    "central in the set, cells rule): "
                    + "; ".join(
                        f"axis {i} " + ", ".join(f"{x:.3f}" for x in sp[f"axis{i}"])
                        for i in range(len(shape))
                    ),
                    flush=True,
                )
            print("ROW " + json.dumps(r), flush=True)
            at = f"tau = {r['tau']:g} s" if horizons else "at the stop"
            groups.setdefault(f"{at}, {r['rule']} rule", []).append(r)
    for name, rows in groups.items():
        extrapolate(rows, name)


def extrapolate(rows: list[dict], name: str) -> None:
    """Print the order-1 and Richardson extrapolations of one group of rows (coarse to fine), of
    sqrt(c), sqrt(c + hold) and the shipped TEB, and of c and the shipped hold apart: c falls
    under refinement while the hold (a largest secant slope) need not, so their sum need not
    converge monotonically even where each part does."""
    # h along the first axis the study refines (x for uniform refinement, v for a v/omega series)
    first, last = rows[0]["shape"], rows[-1]["shape"]
    axis = next((i for i in range(len(first)) if first[i] != last[i]), 0)
    h = [1.0 / (r["shape"][axis] - 1) for r in rows]
    keys = ("sqrt_c", "teb", "teb_shipped", "c", "ship_hold")
    if len(rows) >= 2:
        for key in keys:
            fa, fb = rows[-2][key], rows[-1][key]
            f0 = fb - (fa - fb) * h[-1] / (h[-2] - h[-1])
            print(f"{name}: order-1 extrapolation of {key} from the two finest grids: {f0:.4f}")
    if len(rows) >= 3:
        rich = {}
        for key in keys:
            rich[key], order = richardson(h[-3:], [r[key] for r in rows[-3:]])
            print(
                f"{name}: Richardson {key} from the three finest grids: {rich[key]:.4f} "
                f"(observed order {order:.2f})"
            )
        f1 = rows[-1]["hold_factor"] + 1.0
        if math.isfinite(rich["c"]):
            print(
                f"{name}: TEB from Richardson c and the finest grid's hold: "
                f"sqrt({rich['c']:.4f} + {f1:g} x {rows[-1]['ship_hold']:.4f}) = "
                f"{math.sqrt(rich['c'] + f1 * rows[-1]['ship_hold']):.4f} m"
            )


if __name__ == "__main__":
    main()
