"""Benchmark: the 6D planar quadrotor's avoid tube (`dynamics.planar_quad`) on 1, 2 and 4 devices.

Each device count runs in its own interpreter (XLA's CPU device count is fixed when jax starts:
``XLA_FLAGS=--xla_force_host_platform_device_count=N``; on a GPU host the N GPUs are used as they
are). Per count it prints how the grid was cut, the bytes of V's shards on each device
(``Solution.device_bytes``, from the arrays' ``addressable_shards``: the state the stepping loop
keeps; XLA's stage temporaries come on top and shrink with the blocks the same way), the wall
time of a first solve (compile + one step) and of the timed solve, seconds per step, the
process's peak RSS, and the largest difference from the one-device answer relative to its range.

    python benchmarks/sharded_6d.py                                   # 17^2 x 16 x 13^3, ~5 min on 2 cores
    python benchmarks/sharded_6d.py --shape 21,21,20,15,15,15 --horizon 0.004
    python benchmarks/sharded_6d.py --devices 1,2,4,8 --axes 0,1      # cut x and z (2 x 2 for 4)

On one host's CPUs the devices share the same cores and memory, so the times show the cost of
the halo exchange, not a speed-up; the per-device bytes are what decides whether a grid fits
accelerators whose memory is each their own.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(shape, devices, axes, horizon, dtype, out) -> dict:
    import numpy as np

    from dynamics.planar_quad import PlanarQuadrotor, failure_value, workspace_grid
    from hjreach.solver import SolverSettings, solve
    from hjreach.solver.sharding import Sharding

    grid = workspace_grid(shape)
    l = failure_value(grid.states)
    model = PlanarQuadrotor(wind=0.2)
    settings = SolverSettings(dtype=dtype)
    sharding = Sharding(devices, tuple(axes) if axes else None) if devices > 1 else None
    t0 = time.perf_counter()
    first = solve(model, grid, l, [1e-4], kind="brt", settings=settings, sharding=sharding)
    t1 = time.perf_counter()
    sol = solve(model, grid, l, [horizon], kind="brt", settings=settings, sharding=sharding)
    t2 = time.perf_counter()
    np.save(out, sol.final)
    held = sol.device_bytes
    return {
        "devices": devices,
        "cut": sol.sharding.describe() if sol.sharding is not None else "unsharded",
        "per_device_bytes": sorted(set(held.values())),
        "total_bytes": sum(held.values()),
        "first_s": t1 - t0,
        "run_s": t2 - t1,
        "steps": sol.steps,
        "first_steps": first.steps,
        "dt": sol.dt,
        "avoidable": float(np.mean(sol.final > 0)),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def run(shape, devices, axes, horizon, dtype, out) -> dict:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    flags = env.get("XLA_FLAGS", "")
    env["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={max(devices, 1)}".strip()
    args = [
        sys.executable,
        __file__,
        "--child",
        json.dumps([shape, devices, axes, horizon, dtype, str(out)]),
    ]
    done = subprocess.run(args, capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{devices} devices failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--shape", default="17,17,16,13,13,13", help="x, z, theta, v_x, v_z, omega nodes"
    )
    ap.add_argument("--devices", default="1,2,4", help="device counts, comma-separated")
    ap.add_argument(
        "--axes",
        default="auto",
        help="grid axes to cut, comma-separated (default: the longest that fits)",
    )
    ap.add_argument("--horizon", type=float, default=0.01, help="BRT horizon in s (default 0.01)")
    ap.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        shape, devices, axes, horizon, dtype, out = json.loads(a.child)
        print(json.dumps(child(tuple(shape), devices, axes, horizon, dtype, out)))
        return
    import numpy as np

    shape = [int(s) for s in a.shape.split(",")]
    axes = None if a.axes == "auto" else [int(s) for s in a.axes.split(",")]
    counts = [int(s) for s in a.devices.split(",")]
    nodes = int(np.prod(shape))
    print(
        f"planar quadrotor 6D avoid tube, grid {tuple(shape)} = {nodes / 1e6:.1f} M nodes, "
        f"{a.dtype}, WENO5 + RK3 + global LF, horizon {a.horizon} s, axes cut: {a.axes}",
        flush=True,
    )
    ref = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            out = Path(tmp) / f"v{n}.npy"
            r = run(shape, n, axes, a.horizon, a.dtype, out)
            v = np.load(out)
            if ref is None:
                ref = v
            diff = float(np.max(np.abs(v - ref)) / np.ptp(ref))
            per = ", ".join(f"{b / 2**20:.1f}" for b in r["per_device_bytes"])
            print(
                f"{n} device(s): {r['cut']}\n"
                f"  V per device {per} MiB (all devices {r['total_bytes'] / 2**20:.1f} MiB)   "
                f"first solve {r['first_s']:.1f} s ({r['first_steps']} step, with compile)   "
                f"run {r['run_s']:.1f} s for {r['steps']} steps ({r['run_s'] / r['steps']:.2f} s/step)   "
                f"peak RSS {r['peak_rss_mb']:.0f} MB   max |V - V_1| / range {diff:.1e}   "
                f"avoidable {r['avoidable']:.1%}",
                flush=True,
            )


if __name__ == "__main__":
    main()
