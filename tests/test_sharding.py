"""Sharded solves (`hjreach.solver.sharding`) equal the unsharded ones to float rounding.

XLA's device count is fixed when jax starts, and this suite's process has one CPU device, so the
multi-device checks run in a child interpreter started with
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` (this file, run as a script: one child per
group of checks, each check a row of its JSON report that one test asserts). The two-process run
starts two interpreters that meet over ``jax.distributed.initialize`` on localhost (gloo CPU
collectives). In-process tests cover the option's validation and the one-device default.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------------------------------
# the child: checks on 4 CPU devices (no jax import at this file's top level)
def _air3d(shape):
    from dynamics.analytic import Air3D
    from hjreach.grid import Grid

    g = Grid((-6.0, -10.0, 0.0), (20.0, 10.0, 2 * np.pi), shape, periodic=(False, False, True))
    return Air3D(), g, np.linalg.norm(g.states[..., :2], axis=-1) - 5.0


def _near_cuts(plan, values_moved: np.ndarray, width: int) -> float:
    """Largest |V(T) - V(0)| at nodes whose stencil reads another block (within ``width`` nodes of
    a cut): the answer changes where the halo exchange matters."""
    near = np.zeros(plan.shape, bool)
    for s in plan.splits:
        j = np.arange(s.length)
        cuts = np.arange(1, s.count) * s.block
        d = np.min(np.abs(j[:, None] - cuts[None, :] + 0.5), axis=1)
        shape = [1] * len(plan.shape)
        shape[s.axis] = s.length
        near |= (d < width).reshape(shape)
    return float(np.max(np.abs(values_moved)[near]))


def _row(name, got, ref, *, tol, width=3, plan=None, moved=None, **extra):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    fin = np.isfinite(ref)
    row = {
        "name": name,
        "diff": float(np.max(np.abs(got[fin] - ref[fin]))) if fin.any() else 0.0,
        "same_inf": bool(np.array_equal(np.isfinite(got), fin)),
        "scale": float(np.max(np.abs(ref[fin]))),
        "tol": tol,
        "crossing": _near_cuts(plan, moved, width) if plan is not None else None,
        **extra,
    }
    return row


def _quick_checks() -> list[dict]:
    from hjreach.solver import solve
    from hjreach.solver.sharding import Sharding

    dyn, g, l = _air3d((16, 15, 12))
    ref = solve(dyn, g, l, [0.25, 0.5], kind="brt")
    rows = []
    for name, sh in (
        ("weno5 brt, axis 0 in 2 blocks", Sharding(2, (0,))),
        ("weno5 brt, periodic axis 2 in 4 blocks of 3 (wraps)", Sharding(4, (2,))),
        ("weno5 brt, axes 0 and 1 in 2 x 2 blocks (15 padded to 16)", Sharding(4, (0, 1))),
    ):
        s = solve(dyn, g, l, [0.25, 0.5], kind="brt", sharding=sh)
        rows.append(
            _row(
                name,
                s.values,
                ref.values,
                tol=1e-12,
                plan=s.sharding,
                moved=ref.final - l,
                devices=len(s.device_bytes),
                dt_equal=abs(s.dt - ref.dt) <= 1e-13 * ref.dt and s.steps == ref.steps,
            )
        )
    return rows


def _full_checks() -> list[dict]:
    import jax
    from jax import lax

    from dynamics.analytic import DoubleIntegrator
    from dynamics.planar_quad import PlanarQuadrotor, failure_value, workspace_grid
    from hjreach.errors import ConfigError
    from hjreach.grid import Grid
    from hjreach.solver import SolverSettings, solve, solve_to_convergence, time_to_reach
    from hjreach.solver import sharding as sh

    rows = []
    # time-to-reach (its own crossing times), local Lax-Friedrichs (grid-wide gradient box), 27 -> 4 x 7
    g = Grid((-2.0, -2.0), (2.0, 2.0), (27, 30))
    l = np.max(np.abs(g.states), axis=-1) - 0.5
    llf = SolverSettings(dissipation="local")
    ref, rs = time_to_reach(DoubleIntegrator(), g, l, 1.0, settings=llf, return_solution=True)
    got, gs = time_to_reach(
        DoubleIntegrator(), g, l, 1.0, settings=llf, return_solution=True, sharding=sh.Sharding(4)
    )
    rows.append(
        _row(
            "time_to_reach, local LF, axis 0 (27 nodes) in 4 blocks",
            got,
            ref,
            tol=1e-12,
            plan=gs.sharding,
            moved=rs.final - l,
            reached=float(np.mean(np.isfinite(ref) & (ref > 0))),
        )
    )
    # infinite horizon: the Air3D avoid tube to convergence, periodic axis padded (23 -> 2 x 12)
    dyn, gd, ld = _air3d((20, 18, 23))
    kw = {"max_time": 6.0, "check_every": 4, "tol": 0.05, "rtol": 0.05}
    ref = solve_to_convergence(dyn, gd, ld, **kw)
    got = solve_to_convergence(dyn, gd, ld, sharding=sh.Sharding(2, (2,)), **kw)
    rows.append(
        _row(
            "solve_to_convergence brt, periodic axis 2 (23 nodes) in 2 blocks",
            got.final,
            ref.final,
            tol=1e-12,
            plan=got.sharding,
            moved=ref.final - ld,
            same_stop=[got.steps, got.converged] == [ref.steps, ref.converged]
            and abs(got.residual - ref.residual) <= 1e-9 * ref.residual,
            converged=bool(ref.converged),
        )
    )
    # reach-avoid, ENO2, float32 (the quad pipeline's dtype), axis 1
    obstacle = np.linalg.norm(g.states - np.array([1.0, 0.0]), axis=-1) - 0.3
    st = SolverSettings(scheme="eno2", dtype="float32")
    ref = solve(DoubleIntegrator(), g, l, [0.5], kind="reach_avoid", obstacle=obstacle, settings=st)
    got = solve(
        DoubleIntegrator(),
        g,
        l,
        [0.5],
        kind="reach_avoid",
        obstacle=obstacle,
        settings=st,
        sharding=sh.Sharding(2, (1,)),
    )
    rows.append(
        _row(
            "reach_avoid ENO2 float32, axis 1 in 2 blocks",
            got.values,
            ref.values,
            tol=4e-7,
            width=2,
            plan=got.sharding,
            moved=ref.final - np.maximum(l, -obstacle),
            dt_equal=abs(got.dt - ref.dt) <= 1e-6 * ref.dt and got.steps == ref.steps,
        )
    )
    # the 6D planar quadrotor at a reduced size, 2 x 2 blocks; the bytes each device holds
    gq = workspace_grid((12, 9, 8, 7, 7, 7))
    lq = failure_value(gq.states)
    quad = PlanarQuadrotor(wind=0.2)
    ref = solve(quad, gq, lq, [0.01], kind="brt")
    got = solve(quad, gq, lq, [0.01], kind="brt", sharding=sh.Sharding(4, (0, 1)))
    rows.append(
        _row(
            "planar quadrotor 6D (12, 9, 8, 7, 7, 7), axes 0 and 1 in 2 x 2 blocks",
            got.values,
            ref.values,
            tol=1e-12,
            plan=got.sharding,
            moved=ref.final - lq,
            device_bytes=sorted(got.device_bytes.values()),
            bytes_whole=int(np.prod(got.sharding.padded_shape) * 8),
        )
    )
    # refusals on 4 devices
    refusals = {}
    g10 = Grid((-2.0, -2.0), (2.0, 2.0), (10, 10))
    l10 = np.linalg.norm(g10.states, axis=-1) - 0.5
    for name, call in (
        ("more devices than jax sees", lambda: solve(dyn, gd, ld, [0.1], sharding=sh.Sharding(8))),
        (  # 10 nodes over 4: blocks of 3, the last holds 1
            "an axis too short for the halo",
            lambda: solve(DoubleIntegrator(), g10, l10, [0.1], sharding=sh.Sharding(4)),
        ),
    ):
        try:
            call()
            refusals[name] = None
        except ConfigError as e:
            refusals[name] = str(e)
    rows.append({"name": "refusals", "refusals": refusals})
    # control: with the halo exchange replaced by zeros the comparison does fail
    dyn, g3, l3 = _air3d((16, 14, 12))
    ref = solve(dyn, g3, l3, [0.5], kind="brt")
    real = lax.ppermute
    lax.ppermute = lambda x, *a, **k: 0.0 * x
    jax.clear_caches()
    try:
        got = solve(dyn, g3, l3, [0.5], kind="brt", sharding=sh.Sharding(2, (0,)))
    finally:
        lax.ppermute = real
        jax.clear_caches()
    rows.append(_row("control: no halo exchange", got.values, ref.values, tol=1e-12))
    return rows


# ------------------------------------------------------------------------------------------------
# the two-process child: one CPU device per process, gloo collectives
def _distributed_child(process_id: int, port: int, out: str) -> None:
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=process_id
    )
    from hjreach.solver import solve
    from hjreach.solver.sharding import Sharding

    dyn, g, l = _air3d((16, 15, 12))
    s = solve(dyn, g, l, [0.25, 0.5], kind="brt", sharding=Sharding(2, (1,)))
    np.savez(
        out,
        values=s.values,
        steps=s.steps,
        dt=s.dt,
        devices=jax.device_count(),
        local=jax.local_device_count(),
        held=sum(s.device_bytes.values()),
    )


if __name__ == "__main__":
    if sys.argv[1] == "distributed":
        _distributed_child(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
    else:
        rows = _quick_checks() if sys.argv[1] == "quick" else _full_checks()
        print("ROWS " + json.dumps(rows))
    sys.exit(0)


# ------------------------------------------------------------------------------------------------
# the parent's tests
def _child(group: str, timeout: float) -> dict[str, dict]:
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, __file__, group],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=timeout,
    )
    line = [x for x in out.stdout.splitlines() if x.startswith("ROWS ")]
    assert out.returncode == 0 and line, out.stderr[-4000:]
    return {r["name"]: r for r in json.loads(line[-1][5:])}


@pytest.fixture(scope="module")
def quick():
    return _child("quick", 300)


@pytest.fixture(scope="module")
def full():
    return _child("full", 600)


def _assert_equal(row):
    assert row["same_inf"], row
    assert row["diff"] <= row["tol"] * max(row["scale"], 1.0), row
    # the front moved across the cuts: a wrong halo would show in the comparison
    assert row["crossing"] is None or row["crossing"] > 0.01 * row["scale"], row


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_sharded_weno5_brt_equals_unsharded_on_4_devices(quick):
    assert len(quick) == 3
    for row in quick.values():
        _assert_equal(row)
        assert row["dt_equal"], row  # the CFL bound reduced over the blocks: the same step
    assert [r["devices"] for r in quick.values()] == [2, 4, 4]


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "time_to_reach, local LF, axis 0 (27 nodes) in 4 blocks",
        "solve_to_convergence brt, periodic axis 2 (23 nodes) in 2 blocks",
        "reach_avoid ENO2 float32, axis 1 in 2 blocks",
        "planar quadrotor 6D (12, 9, 8, 7, 7, 7), axes 0 and 1 in 2 x 2 blocks",
    ],
)
def test_sharded_solves_equal_unsharded(full, name):
    row = full[name]
    _assert_equal(row)
    if "same_stop" in row:  # the convergence test's reduction over the blocks: the same stop
        assert row["same_stop"] and row["converged"], row
    if "dt_equal" in row:
        assert row["dt_equal"], row
    if "reached" in row:
        assert row["reached"] > 0.05, row
    if "device_bytes" in row:  # each device holds its quarter of V (no replicated copy)
        assert row["device_bytes"] == [row["bytes_whole"] // 4] * 4, row


@pytest.mark.slow
def test_sharded_refusals_and_the_control(full):
    ref = full["refusals"]["refusals"]
    assert "8 devices requested but jax sees 4" in ref["more devices than jax sees"]
    assert "each block needs at least 3" in ref["an axis too short for the halo"]
    control = full["control: no halo exchange"]
    assert control["diff"] > 100 * control["tol"] * control["scale"], control


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_on_localhost_equal_one(tmp_path):
    """Two interpreters, one CPU device each, sharing a solve over gloo collectives."""
    from hjreach.solver import solve

    port = _free_port()
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    env.pop("XLA_FLAGS", None)
    outs = [tmp_path / f"p{i}.npz" for i in range(2)]
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, "distributed", str(i), str(port), str(outs[i])],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    try:
        logs = [p.communicate(timeout=240) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert all(p.returncode == 0 for p in procs), [e[-3000:] for _, e in logs]
    dyn, g, l = _air3d((16, 15, 12))
    ref = solve(dyn, g, l, [0.25, 0.5], kind="brt")
    for out in outs:
        r = np.load(out)
        assert int(r["devices"]) == 2 and int(r["local"]) == 1
        np.testing.assert_allclose(r["values"], ref.values, rtol=0, atol=1e-12 * 20)
        # the CFL bound reduced across the two processes: the same steps
        assert int(r["steps"]) == ref.steps and abs(float(r["dt"]) - ref.dt) <= 1e-13 * ref.dt
        assert int(r["held"]) == 16 * 8 * 12 * 8  # this process's block of V (15 padded to 16)


# ------------------------------------------------------------------------------------------------
# in-process: validation, plan resolution, the one-device default
def test_sharding_option_is_validated():
    from hjreach.errors import ConfigError
    from hjreach.solver.sharding import Sharding

    for bad in (
        {"devices": 0},
        {"devices": 2.5},
        {"devices": True},
        {"axes": (0, 0)},
        {"axes": (-1,)},
    ):
        with pytest.raises(ConfigError, match="Sharding"):
            Sharding(**bad)
    assert Sharding(4, 1).axes == (1,)


def test_plans_pad_uneven_axes_and_refuse_short_ones(monkeypatch):
    from hjreach.errors import ConfigError
    from hjreach.grid import Grid
    from hjreach.solver import sharding as sh

    monkeypatch.setattr(sh.jax, "device_count", lambda: 4)
    g = Grid((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (33, 13, 17))
    p = sh.plan(sh.Sharding(4), g, 3)  # the longest axis
    assert [(s.axis, s.count, s.block, s.pad) for s in p.splits] == [(0, 4, 9, 3)]
    assert p.padded_shape == (36, 13, 17) and tuple(p.spec()) == ("g0", None, None)
    p = sh.plan(sh.Sharding(4, (1, 2)), g, 3)  # 2 x 2: 13 -> 2 x 7, 17 -> 2 x 9
    assert [(s.axis, s.count, s.block) for s in p.splits] == [(1, 2, 7), (2, 2, 9)]
    with pytest.raises(ConfigError, match="last with 1 real node"):
        sh.plan(sh.Sharding(4, (1,)), g, 3)  # 13 over 4: blocks of 4, the last holds 1
    with pytest.raises(ConfigError, match="needs at least 2"):
        sh.plan(sh.Sharding(4, (1,)), g, 1)  # upwind1: a halo of 1, but 2 nodes at the edge
    with pytest.raises(ConfigError, match="does not exist"):
        sh.plan(sh.Sharding(2, (3,)), g, 3)
    with pytest.raises(ConfigError, match="5 devices requested but jax sees 4"):
        sh.plan(sh.Sharding(5), g, 3)
    assert sh.plan(sh.Sharding(1), g, 3) is None
    assert sh._factorizations(8, 2)[:2] == [(4, 2), (2, 4)]


def test_one_device_is_the_unsharded_solve_and_the_default_is_read():
    from dynamics.analytic import DoubleIntegrator
    from hjreach.errors import ConfigError
    from hjreach.grid import Grid
    from hjreach.solver import solve
    from hjreach.solver.sharding import Sharding, use_sharding

    g = Grid((-2.0, -2.0), (2.0, 2.0), (21, 21))
    l = np.linalg.norm(g.states, axis=-1) - 0.5
    ref = solve(DoubleIntegrator(), g, l, [0.3])
    one = solve(DoubleIntegrator(), g, l, [0.3], sharding=Sharding(devices=1))
    assert one.sharding is None and np.array_equal(one.values, ref.values)
    assert ref.device_bytes == {"cpu:0": ref.final.nbytes}
    with use_sharding(Sharding(devices=2)), pytest.raises(ConfigError, match="jax sees 1"):
        solve(DoubleIntegrator(), g, l, [0.3])  # the default reaches the solver
    with pytest.raises(ConfigError, match="expected hjreach.solver.sharding.Sharding"):
        solve(DoubleIntegrator(), g, l, [0.3], sharding=2)


def test_cli_devices_after_jax_started_is_a_usage_error(tmp_path):
    import contextlib
    import io

    import jax

    from hjreach import cli

    jax.devices()  # this process's backends are up (with one CPU device)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli.main(
            [
                "synth",
                "battery",
                "--delta",
                "0.1",
                "--devices",
                "2",
                "--out",
                str(tmp_path / "b.h5"),
            ]
        )
    assert rc == cli.EXIT_USAGE
    assert "--devices: 2 devices requested but jax sees 1" in err.getvalue()
    assert not (tmp_path / "b.h5").exists()


@pytest.mark.slow
def test_cli_synth_with_devices_shards_the_pipeline_solves(tmp_path):
    """`hjreach synth battery --devices 2` in a fresh interpreter: it makes the CPU devices itself,
    the HJ solve runs on both, and the tables equal the unsharded pipeline's."""
    from hjreach.artifact import read_artifact
    from synth import battery

    out = tmp_path / "b2.h5"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    env.pop("XLA_FLAGS", None)
    code = "import sys; from hjreach.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["synth", "battery", "--delta", "0.1", "--resolution", "coarse", "--devices", "2"]
    done = subprocess.run(
        [sys.executable, "-c", code, *argv, "--out", str(out)],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "reach_avoid (161, 29) on 2 devices: done" in done.stderr
    got = read_artifact(out)
    ref = battery.make_artifact(delta=0.1, resolution="coarse")
    assert set(got.tables) == set(ref.tables)
    for name, table in ref.tables.items():
        np.testing.assert_allclose(got.tables[name].values, table.values, rtol=1e-6, atol=1e-9)
