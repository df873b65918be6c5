"""Benchmark: one DM decision (phi_safer + ttf2d on one state: two 4D lookups, margins and domain
checks included) and the import time of the runtime, which must not load jax.

    python benchmarks/dm_lookup.py [--n 41] [--decisions 20000]

Targets: decision p99 <= 50 us warm; `import hjreach.rta` < 0.3 s in a fresh process.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

IMPORT_PROBE = (
    "import sys, time\n"
    "t = time.perf_counter()\n"
    "import hjreach.rta, hjreach.rta.lookup\n"
    "dt = time.perf_counter() - t\n"
    "print(dt, int('jax' in sys.modules), int(any(m.startswith(('dynamics', 'synth')) for m in sys.modules)))\n"
)


def import_time(repeats: int = 5) -> tuple[float, bool, bool]:
    """Median wall time of `import hjreach.rta` (with lookup) in fresh interpreters."""
    times, jax_loaded, model_loaded = [], False, False
    for _ in range(repeats):
        out = subprocess.run(
            [sys.executable, "-c", IMPORT_PROBE], capture_output=True, text=True, check=True
        )
        dt, j, m = out.stdout.split()
        times.append(float(dt))
        jax_loaded |= j == "1"
        model_loaded |= m == "1"
    return float(np.median(times)), jax_loaded, model_loaded


def build_artifact(path: Path, n: int) -> None:
    from hjreach.artifact import Artifact, Grid, SetSpec, Table, write_artifact

    g = Grid.named(
        ("px", "py", "vx", "vy"),
        ("m", "m", "m/s", "m/s"),
        (-10.0, -10.0, -3.0, -3.0),
        (10.0, 10.0, 3.0, 3.0),
        (n,) * 4,
    )
    X = g.states
    # braking-distance-like value: positive away from the walls |px|, |py| = 10
    v = np.minimum(
        10 - np.abs(X[..., 0] + X[..., 2] * np.abs(X[..., 2]) / 4),
        10 - np.abs(X[..., 1] + X[..., 3] * np.abs(X[..., 3]) / 4),
    )
    tables = {
        "v_2delta": Table(
            "v_2delta", g, v, "value", {"ttf2d": SetSpec(0.0, "le", "TTF2D where <= 0")}, 0.05
        ),
        "v_3delta": Table(
            "v_3delta",
            g,
            v - 0.3,
            "value",
            {"phi_safer": SetSpec(0.0, "gt", "PhiSafer where > 0")},
            0.05,
        ),
    }
    art = Artifact(
        "bench",
        0.1,
        {},
        "benchmarks/dm_lookup.py",
        {"type": "box", "lo": [-1, -1], "hi": [1, 1], "topic": "cmd"},
        0.01,
        0.01,
        tables,
    )
    write_artifact(path, art)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--n", type=int, default=41, help="points per axis of the 4D tables (default 41)"
    )
    ap.add_argument("--decisions", type=int, default=20000, help="timed decisions (default 20000)")
    args = ap.parse_args()

    imp, jax_loaded, model_loaded = import_time()
    print(
        f"import hjreach.rta (fresh process, median of 5): {imp * 1e3:.1f} ms "
        f"(target < 300 ms); jax in sys.modules: {jax_loaded}; dynamics/synth loaded: {model_loaded}"
    )

    from hjreach.rta.lookup import load_artifact

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "bench.h5"
        build_artifact(p, args.n)
        t = time.perf_counter()
        la = load_artifact(p)
        load_s = time.perf_counter() - t
    print(
        f"tables: 2 x {args.n}^4 float32 ({2 * args.n**4 * 4 / 2**20:.1f} MiB); load_artifact: {load_s * 1e3:.0f} ms"
    )

    rng = np.random.default_rng(0)
    states = rng.uniform(
        [-10.5, -10.5, -3.1, -3.1], [10.5, 10.5, 3.1, 3.1], size=(args.decisions + 2000, 4)
    )
    for s in states[:2000]:  # warm up
        la.phi_safer(s), la.ttf2d(s)
    ts = np.empty(args.decisions)
    clock = time.perf_counter
    for k, s in enumerate(states[2000:]):
        t0 = clock()
        la.phi_safer(s)
        la.ttf2d(s)
        ts[k] = clock() - t0
    us = ts * 1e6
    p50, p99, pmax = np.percentile(us, 50), np.percentile(us, 99), us.max()
    print(
        f"DM decision (phi_safer + ttf2d, one state, numpy array input): p50 {p50:.1f} us, "
        f"p99 {p99:.1f} us (target <= 50 us), max {pmax:.0f} us over {args.decisions} decisions"
    )
    t0 = clock()
    la.phi_safer(states)
    la.ttf2d(states)
    dt = clock() - t0
    print(
        f"batched: {len(states)} states in {dt * 1e3:.1f} ms ({dt / len(states) * 1e6:.2f} us/state)"
    )
    ok = p99 <= 50 and imp < 0.3 and not jax_loaded
    print("PASS" if ok else "FAIL")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
