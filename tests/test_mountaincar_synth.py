"""Mountain car: the step map against gymnasium, the cell DP's soundness, the artifact and its checks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dynamics.mountaincar import MountainCar, cos3_range
from hjreach.errors import ConfigError
from synth import mountaincar as mc

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "artifacts" / "mountaincar_default.h5"


@pytest.fixture(scope="module")
def sol() -> mc.MountainCarSolution:
    return mc.solve(delta=1, resolution="coarse")


@pytest.fixture(scope="module")
def art(sol):
    return mc.to_artifact(
        sol, mc.resolve_params(None), resolution="coarse", ac_period=1, sc_period=1, command="test"
    )


@pytest.fixture(scope="module")
def tables(art) -> mc.Tables:
    return mc.Tables.from_artifact(art)


def _env():
    env = gym.make("MountainCarContinuous-v0")
    env.reset(seed=0)
    return env


# ------------------------------------------------------------------------------- the step map


def test_step_map_matches_gymnasium_step_by_step():
    m, env = MountainCar(), _env()
    rng = np.random.default_rng(1)
    # random states plus the clip corners: max speed both ways, the right end, the left wall
    states = [(rng.uniform(-1.2, 0.6), rng.uniform(-0.07, 0.07)) for _ in range(400)]
    states += [
        (0.59, 0.07),
        (0.0, 0.0699),
        (-0.5, -0.0699),
        (-1.19, -0.05),
        (0.45, 0.0),
        (0.6, 0.07),
    ]
    for k, (x, v) in enumerate(states):
        a = [-1.0, 0.0, 1.0, rng.uniform(-1, 1), 3.0, -7.0][k % 6]  # out-of-box actions are clipped
        env.unwrapped.state = np.array([x, v])
        obs, _, terminated, _, _ = env.step(np.array([a], dtype=np.float32))
        x1, v1 = m.step(x, v, np.float32(a))
        assert abs(obs[0] - x1) < 2e-7 and abs(obs[1] - v1) < 2e-7, (x, v, a, obs, x1, v1)
        assert terminated == bool(m.at_goal(x1, v1))


def test_trajectory_matches_gymnasium_over_an_episode():
    """200 steps of bang-bang energy pumping in the env (float32 state) vs the float64 map."""
    m, env = MountainCar(), _env()
    env.unwrapped.state = np.array([-0.5, 0.0])
    x, v = -0.5, 0.0
    for _ in range(200):
        a = 1.0 if v >= 0 else -1.0
        obs, _, terminated, _, _ = env.step(np.array([a], dtype=np.float32))
        x, v = m.step(x, v, a)
        assert abs(obs[0] - x) < 1e-5 and abs(obs[1] - v) < 1e-5
        if terminated:
            break
    assert terminated


def test_cos3_range_is_exact():
    rng = np.random.default_rng(2)
    x0 = rng.uniform(-1.2, 0.6, 300)
    x1 = x0 + rng.uniform(0, 1.5, 300)
    cmin, cmax = cos3_range(x0, x1)
    dense = np.cos(3 * np.linspace(x0, x1, 20001))
    assert np.allclose(cmin, dense.min(axis=0), atol=1e-8) and np.allclose(
        cmax, dense.max(axis=0), atol=1e-8
    )


def test_image_box_contains_the_image_and_is_tight_at_corners():
    m = MountainCar()
    rng = np.random.default_rng(3)
    for _ in range(50):
        x0, v0 = rng.uniform(-1.0, 0.55), rng.uniform(-0.07, 0.065)
        x1, v1 = x0 + rng.uniform(0, 0.05), v0 + rng.uniform(0, 0.005)
        a_lo = rng.uniform(-1, 1)
        a_hi = rng.uniform(a_lo, 1)
        box = m.image_box(np.array(x0), np.array(x1), np.array(v0), np.array(v1), a_lo, a_hi)
        xs, vs, a = (
            rng.uniform(x0, x1, 2000),
            rng.uniform(v0, v1, 2000),
            rng.uniform(a_lo, a_hi, 2000),
        )
        xn, vn = m.step(xs, vs, a)
        assert (
            (xn >= box[0]).all()
            and (xn <= box[1]).all()
            and (vn >= box[2]).all()
            and (vn <= box[3]).all()
        )
        # x' bounds are attained at the corners (monotone), so the box is tight in x
        assert np.isclose(m.step(x0, v0, a_lo)[0], box[0]) and np.isclose(
            m.step(x1, v1, a_hi)[0], box[1]
        )


def test_cliff_parameter_is_validated():
    with pytest.raises(ConfigError, match="cliff"):
        MountainCar(cliff=-1.15)  # gymnasium's wall would be reachable
    with pytest.raises(ConfigError, match="cliff"):
        MountainCar(cliff=0.5)


# ------------------------------------------------------------------------------- the sets


def test_sets_are_nested(sol):
    safe = sol.safe
    not_ttf = sol.v_table(2) > 0
    safer = sol.v_table(3) > 0
    assert safer.sum() > 0.6 * safe.sum()
    assert not (safer & ~not_ttf).any() and not (not_ttf & ~safe).any()
    assert (safe & ~not_ttf).sum() > 0  # a nonempty TTF2D band


def test_closed_form_states(tables):
    m = tables.model
    # at the goal: inside
    assert tables.phi_safe(0.5, 0.01) and tables.phi_safer(0.5, 0.01)
    # the task's start region (gymnasium reset: x ~ U(-0.6, -0.4), v = 0): inside
    xs = np.linspace(-0.6, -0.4, 41)
    assert tables.phi_safe(xs, np.zeros_like(xs)).all()
    # near the edge moving left fast: lost, and truly so: even full braking falls
    c = m.cliff
    for x, v in [(c + 0.1, -0.06), (c + 0.04, -0.03), (c + 0.01, -0.02)]:
        assert not tables.phi_safe(x, v)
        xx, vv = x, v
        for _ in range(40):
            xx, vv = m.step(xx, vv, 1.0)
            if m.fallen(xx):
                break
        assert m.fallen(xx), (x, v)
    # over the edge: outside; off the grid: outside
    assert not tables.phi_safe(c - 0.01, 0.05) and not tables.phi_safe(0.0, 0.08)


def test_sc_in_gymnasium_reaches_goal_without_falling(sol, tables):
    """The table SC, run in gymnasium's own env (float32 state), from sampled φ_safe states."""
    env = _env()
    m = tables.model
    rng = np.random.default_rng(4)
    idx = np.argwhere(sol.safe & ~mc.goal_cells(m, sol.grid))
    pick = idx[rng.choice(len(idx), 150, replace=False)]
    x0, x1, v0, v1 = sol.grid.cells()
    worst_ratio = 0.0
    for i, j in pick:
        x = rng.uniform(x0[i, j], x1[i, j])
        v = rng.uniform(v0[i, j], v1[i, j])
        n_cert = sol.steps[i, j]
        env.unwrapped.state = np.array([x, v])
        for step in range(1, int(n_cert) + 1):
            a = float(tables.sc(x, v))
            obs, _, terminated, _, _ = env.step(np.array([a], dtype=np.float32))
            x, v = float(obs[0]), float(obs[1])
            assert not m.fallen(x)
            if terminated:
                break
            assert tables.phi_safe(x, v), "left φ_safe under the SC"
        assert terminated, f"not at the goal within the certified {n_cert} steps"
        worst_ratio = max(worst_ratio, step / n_cert)
    assert worst_ratio <= 1.0


def test_ttf2d_is_sound_against_worst_case_inputs(sol, tables):
    """From states outside TTF2D, every input sequence in {-1, -0.5, 0, 0.5, 1}^2 stays in φ_safe;
    and the TTF2D band is not vacuous: from some of its states an input sequence leaves φ_safe
    within 2 steps, or at the band's edge within 3."""
    m = tables.model
    rng = np.random.default_rng(5)
    x0, x1, v0, v1 = sol.grid.cells()
    cells = np.argwhere(sol.safe & (sol.v_table(2) > 0))
    pick = cells[rng.choice(len(cells), 3000, replace=False)]
    xs = rng.uniform(x0[pick[:, 0], pick[:, 1]], x1[pick[:, 0], pick[:, 1]])
    vs = rng.uniform(v0[pick[:, 0], pick[:, 1]], v1[pick[:, 0], pick[:, 1]])
    levels = np.linspace(-1, 1, 5)
    for a1 in levels:
        for a2 in levels:
            x, v = m.step(xs, vs, a1)
            ok1 = tables.phi_safe(x, v) | m.at_goal(x, v)
            x2, v2 = m.step(x, v, a2)
            ok2 = m.at_goal(x, v) | tables.phi_safe(x2, v2) | m.at_goal(x2, v2)
            assert ok1.all() and ok2.all()
    # the band: states with T = 1 are left by a = -1 (towards the cliff) within one step somewhere
    band = np.argwhere(sol.T == 1)
    xb, vb = sol.grid.xs[band[:, 0]], sol.grid.vs[band[:, 1]]
    xn, vn = m.step(xb, vb, -1.0)
    assert (~tables.phi_safe(xn, vn)).any()


def test_refinement_grows_phi_safe():
    fracs = [mc.solve(nx=n + 1, nv=n).safe.mean() for n in (150, 300)]
    assert fracs[0] < fracs[1]


# ------------------------------------------------------------------------------- the artifact


def test_shipped_artifact_matches_resynthesis(sol):
    from hjreach.artifact import read_artifact

    shipped = read_artifact(SHIPPED)
    fresh = mc.to_artifact(
        sol,
        mc.resolve_params(None),
        resolution="coarse",
        ac_period=1,
        sc_period=1,
        command=shipped.command,
    )
    assert list(shipped.tables) == list(fresh.tables)
    for name, t in fresh.tables.items():
        s = shipped.tables[name]
        assert s.grid == t.grid and s.sets == t.sets and s.interpolation == t.interpolation
        np.testing.assert_allclose(s.values, t.values, rtol=0, atol=1e-6)
    assert shipped.params == fresh.params and shipped.delta == fresh.delta
    assert SHIPPED.stat().st_size < 2 * 2**20


def test_runtime_lookup_agrees_with_the_cells(tables):
    from hjreach.rta.lookup import load_artifact

    la = load_artifact(SHIPPED)
    rng = np.random.default_rng(6)
    X = np.stack([rng.uniform(-1.05, 0.62, 5000), rng.uniform(-0.072, 0.072, 5000)], axis=-1)
    X = X.astype(np.float32).astype(np.float64)  # the env's float32 states
    ref = mc.Tables.from_artifact(la.artifact)
    assert np.array_equal(la.phi_safe(X), ref.phi_safe(X[:, 0], X[:, 1]))
    assert np.array_equal(la.ttf2d(X), ~(ref.lookup(ref.v2, X[:, 0], X[:, 1], -1.0) > 0))
    assert np.array_equal(la.phi_safer(X), ref.phi_safer(X[:, 0], X[:, 1]))
    inside = la.phi_safe(X)
    assert np.array_equal(la.control(X[inside])[:, 0], ref.sc(X[inside, 0], X[inside, 1]))
    # the clipped extremes of gymnasium's float32 state are on the grid
    assert la.phi_safe([0.5, float(np.float32(0.07))]) and la.phi_safe(
        [float(np.float32(0.6)), 0.01]
    )


def test_artifact_reads_back_identically(sol, tmp_path):
    from hjreach.artifact import read_artifact, write_artifact

    art = mc.to_artifact(
        sol, mc.resolve_params(None), resolution="coarse", ac_period=1, sc_period=1, command="t"
    )
    back = read_artifact(write_artifact(tmp_path / "mc_rt.h5", art))
    assert back.same_content(art)
    for name, t in art.tables.items():
        assert (
            np.array_equal(back.tables[name].values, t.values)
            and back.tables[name].checksum == t.checksum
        )


def test_write_read_roundtrip(tmp_path):
    from hjreach.artifact import read_artifact

    out = mc.synthesize(
        delta=1,
        out=tmp_path / "mc.h5",
        resolution="coarse",
        params={"cliff": -1.0},
        progress=False,
        command="t",
    )
    back = read_artifact(out)
    assert back.params["cliff"] == -1.0 and back.ac_period == 1 and back.sc_period == 1
    assert back.input_set == {"type": "box", "lo": [-1.0], "hi": [1.0], "topic": "action"}
    assert "φ_safe" in mc.summary(back)


# ------------------------------------------------------------------------------- checks


def test_check_passes_on_the_shipped_artifact():
    from hjreach.artifact import read_artifact

    results = mc.check(read_artifact(SHIPPED), ac_period=1, sc_period=1, samples=1500)
    assert all(r.passed for r in results), [r.line() for r in results if not r.passed]


def _with_values(art, name, values):
    t = art.tables[name]
    tables = dict(art.tables)
    tables[name] = dataclasses.replace(t, values=values)
    return dataclasses.replace(art, tables=tables)


def test_check_fails_when_phi_safer_claims_too_much(art, sol):
    # PhiSafer := ¬TTF2D with k = 1 effectively (T > 1): then 2Δ-step reach can leave φ_safe
    bad = _with_values(art, "v_kdelta", sol.v_table(1))
    results = {r.name: r for r in mc.check(bad, samples=4000)}
    assert not results["nested PhiSafer ⊂ ¬TTF2D ⊂ φ_safe"].passed
    assert not results["P3 per-cell bound (forward interval reach, 2Δ steps)"].passed
    assert not results["P3 rollouts: Reach(PhiSafer, *, 2Δ) ⊂ φ_safe"].passed


def test_check_fails_when_phi_safe_is_not_sc_invariant(art, sol):
    # claim the whole box is safe: the SC cannot save states moving left fast near the edge
    bad = _with_values(art, "phi_safe", np.zeros_like(sol.steps))
    results = {r.name: r for r in mc.check(bad, samples=2000)}
    assert not results["P2a/P2b SC rollouts: φ_safe → goal without falling"].passed


def test_check_fails_on_a_slow_sc_period(art):
    results = {r.name: r for r in mc.check(art, sc_period=2, samples=200)}
    assert not results["SC period = 1 step"].passed


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="valid parameters: .*cliff"):
        mc.synthesize(delta=1, out=tmp_path / "x.h5", params={"clif": -1.0}, progress=False)
    with pytest.raises(ConfigError, match="whole plant steps"):
        mc.synthesize(delta=1.5, out=tmp_path / "x.h5", progress=False)
    with pytest.raises(ConfigError, match="k"):
        mc.synthesize(delta=1, out=tmp_path / "x.h5", params={"k": 1}, progress=False)
    with pytest.raises(ConfigError, match="map"):
        mc.synthesize(delta=1, out=tmp_path / "x.h5", map_file="city.json", progress=False)
    with pytest.raises(ConfigError, match="sc-period"):
        mc.synthesize(delta=2, out=tmp_path / "x.h5", sc_period=2, progress=False)
    with pytest.raises(ConfigError, match="resolution"):
        mc.solve(resolution="huge")
