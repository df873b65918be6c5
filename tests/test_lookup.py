"""Run-time lookups: exact multilinear interpolation, periodic wrap, conservative margins, soundness."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hjreach.artifact import Artifact, Grid, SetSpec, Table, write_artifact
from hjreach.errors import ArtifactError, ConfigError
from hjreach.rta.lookup import LoadedArtifact, load_artifact
from synth.margins import (
    discretization_term,
    float32_term,
    hold_drift_term,
    interpolation_term,
    lipschitz,
    table_margin,
)

BOX = {"type": "box", "lo": [-1.0], "hi": [1.0], "topic": "cmd"}


def artifact(tables: list[Table], state_axes: tuple[str, ...] = ()) -> Artifact:
    return Artifact(
        "toy", 0.1, {}, "test", BOX, 0.01, 0.01, {t.name: t for t in tables}, state_axes=state_axes
    )


def loaded(tmp_path: Path, tables: list[Table], state_axes: tuple[str, ...] = ()) -> LoadedArtifact:
    """Through the file, as the runtime sees it."""
    return load_artifact(write_artifact(tmp_path / "t.h5", artifact(tables, state_axes)))


# ------------------------------------------------------------------------------ interpolation


def multilinear(x, y, z):
    return 3.0 + 2.0 * x - 1.0 * y + 0.5 * z + 0.25 * x * y - 0.75 * y * z + 0.125 * x * y * z


def test_multilinear_function_reproduced_exactly(tmp_path):
    # integer nodes and dyadic coefficients: node values are exact in float32
    g = Grid.named(("x", "y", "z"), ("m",) * 3, (0.0, -2.0, 0.0), (4.0, 2.0, 8.0), (5, 5, 9))
    X = g.states
    la = loaded(tmp_path, [Table("v", g, multilinear(X[..., 0], X[..., 1], X[..., 2]))])
    rng = np.random.default_rng(0)
    S = rng.uniform(g.lo, g.hi, size=(2000, 3))
    S[:3] = [g.lo, g.hi, [4.0, 0.0, 8.0]]  # corners and faces are inside
    want = multilinear(S[:, 0], S[:, 1], S[:, 2])
    got = la.value("v", S)
    assert np.max(np.abs(got - want)) < 1e-12
    assert all(abs(la.value("v", s) - w) < 1e-12 for s, w in zip(S[:50], want[:50]))
    # a function that is not multilinear is not reproduced: the check above can fail
    la2 = loaded(tmp_path, [Table("v", g, X[..., 0] ** 2)])
    assert abs(la2.value("v", [0.5, 0.0, 0.0]) - 0.25) > 0.2


def test_periodic_axis_wraps(tmp_path):
    n = 8
    g = Grid.named(
        ("theta", "w"), ("rad", "rad/s"), (-np.pi, 0.0), (np.pi, 1.0), (n, 2), (True, False)
    )
    vals = np.arange(n, dtype=float)[:, None] * np.array([1.0, 2.0])[None, :]  # v = j * (1 + w)
    la = loaded(tmp_path, [Table("v", g, vals)])
    dx = 2 * np.pi / n
    last = -np.pi + (n - 1) * dx
    # halfway between the last node and hi (== lo): the mean of node n-1 and node 0
    assert la.value("v", [last + dx / 2, 0.0]) == pytest.approx((7 + 0) / 2)
    assert la.value("v", [np.pi, 0.0]) == pytest.approx(0.0)  # hi is the same point as lo
    for th in (-3.0, -0.3, 1.1, 3.0):
        for k in (-2, 1, 3):
            assert la.value("v", [th + 2 * np.pi * k, 0.5]) == pytest.approx(
                la.value("v", [th, 0.5]), abs=1e-9
            )
    assert np.isnan(la.value("v", [np.inf, 0.5])) and np.isnan(la.value("v", [np.nan, 0.5]))
    assert np.isnan(la.value("v", [0.0, 1.5]))  # the other axis still has a boundary


def test_periodic_wrap_matches_an_independent_interpolator(tmp_path):
    """Two periodic axes and one bounded: the lookup equals scipy's linear interpolation on the grid
    extended by its wrap-around node (no off-by-one at the seam), for batches and single states."""
    from scipy.interpolate import RegularGridInterpolator

    g = Grid.named(
        ("a", "b", "c"),
        ("rad", "m", "1"),
        (-np.pi, 0.0, 0.0),
        (np.pi, 2.0, 1.0),
        (7, 5, 6),
        (True, False, True),
    )
    rng = np.random.default_rng(1)
    V = rng.normal(size=g.shape).astype(np.float32)
    la = loaded(tmp_path, [Table("v", g, V)])
    Ve = np.concatenate([V, V[:1]], axis=0)
    Ve = np.concatenate([Ve, Ve[:, :, :1]], axis=2).astype(np.float64)
    c = g.coordinates
    ref = RegularGridInterpolator((np.append(c[0], np.pi), c[1], np.append(c[2], 1.0)), Ve)
    S = rng.uniform([-3 * np.pi, 0.0, -2.0], [3 * np.pi, 2.0, 3.0], size=(5000, 3))
    S[:4, 0] = [np.pi, -np.pi, 3 * np.pi, np.nextafter(np.pi, 0)]  # on and next to the seam
    W = S.copy()
    W[:, 0] = np.mod(S[:, 0] + np.pi, 2 * np.pi) - np.pi
    W[:, 2] = np.mod(S[:, 2], 1.0)
    want = ref(W)
    assert np.max(np.abs(la.value("v", S) - want)) < 1e-12
    assert max(abs(la.value("v", s) - w) for s, w in zip(S[:300], want[:300])) < 1e-12


def make_4d(tmp_path, margin=0.05):
    g = Grid.named(
        ("px", "py", "vx", "vy"),
        ("m", "m", "m/s", "m/s"),
        (-2.0, -2.0, -1.0, -1.0),
        (2.0, 2.0, 1.0, 1.0),
        (9, 7, 5, 6),
        (False, True, False, False),
    )
    X = g.states
    v2 = (
        1.0
        - np.abs(X[..., 0])
        - 0.5 * X[..., 2] * np.abs(X[..., 2])
        + 0.1 * np.sin(np.pi * X[..., 1] / 2)
    )
    ttf = Table(
        "v_2delta",
        g,
        v2,
        "value",
        {"ttf2d": SetSpec(0.0, "le", "TTF2D where <= 0")},
        margin,
        "test",
    )
    saf = Table(
        "v_3delta",
        g,
        v2 - 0.2,
        "value",
        {"phi_safer": SetSpec(0.0, "gt", "PhiSafer where > 0")},
        margin,
        "test",
    )
    ctl = Table(
        "control",
        g,
        np.stack([X[..., 0] * X[..., 2], np.sign(X[..., 3])], axis=-1),
        "control",
        channels=("ax", "ay"),
    )
    bang = Table(
        "bang", g, np.sign(X[..., 0:1]) + 0.0, "control", channels=("u",), interpolation="nearest"
    )
    return loaded(tmp_path, [ttf, saf, ctl, bang])


def test_out_of_domain_and_nan_are_unsafe(tmp_path):
    la = make_4d(tmp_path)
    inside = np.array([0.0, 0.0, 0.0, 0.0])
    assert la.phi_safer(inside) is True and la.ttf2d(inside) is False
    for bad in (
        [2.5, 0, 0, 0],
        [0, 0, -1.01, 0],
        [np.nan, 0, 0, 0],
        [0, 0, 0, np.inf],
        [0, np.nan, 0, 0],
    ):
        assert la.phi_safer(bad) is False, bad
        assert la.ttf2d(bad) is True, bad
        assert np.isnan(la.value("v_2delta", bad))
    # a periodic axis has no outside: py = 7.9 wraps
    assert la.phi_safer([0.0, 7.9, 0.0, 0.0]) is True
    batch = np.array([inside, [2.5, 0, 0, 0], [np.nan] * 4])
    assert la.phi_safer(batch).tolist() == [True, False, False]
    assert la.ttf2d(batch).tolist() == [False, True, True]
    assert np.all(np.isnan(la.control([3.0, 0, 0, 0], "control")))
    assert np.allclose(la.control([3.0, 0, 0.5, 0], "control", outside="clamp"), [2 * 0.5, 0.0])


@pytest.mark.parametrize(
    "holds,when_unsure", [("gt", False), ("le", False), ("le", True), ("gt", True)]
)
def test_margin_applied_in_the_conservative_direction(tmp_path, holds, when_unsure):
    eps, level = 0.1, 0.3
    g = Grid.named(("x",), ("m",), (-1.0,), (1.0,), (3,))
    la = loaded(
        tmp_path,
        [
            Table(
                "v",
                g,
                [-1.0, 0.0, 1.0],
                "value",
                {"s": SetSpec(level, holds, "test", when_unsure)},
                eps,
            )
        ],
    )
    # v(x) = x exactly: points on either side of the level, within and beyond epsilon
    far_in, near_in, near_out, far_out = (
        (0.45, 0.35, 0.25, 0.15) if holds == "gt" else (0.15, 0.25, 0.35, 0.45)
    )
    got = [la.holds("s", [x]) for x in (far_in, near_in, near_out, far_out)]
    if not when_unsure:  # membership claims safety: only clearly-in is in
        assert got == [True, False, False, False]
    else:  # non-membership claims safety: only clearly-out is out
        assert got == [True, True, True, False]
    assert la.holds("s", np.array([[far_in], [near_in], [near_out], [far_out]])).tolist() == got


def test_batch_equals_loop_of_singles(tmp_path):
    la = make_4d(tmp_path)
    rng = np.random.default_rng(3)
    S = rng.uniform([-2.3, -5.0, -1.1, -1.1], [2.3, 5.0, 1.1, 1.1], size=(400, 4))
    S[::37, 2] = np.nan
    for f in (la.phi_safer, la.ttf2d):
        b = f(S)
        assert b.dtype == bool and b.shape == (400,)
        assert b.tolist() == [f(s) for s in S]
        assert f(S.reshape(20, 20, 4)).shape == (20, 20)
        assert np.array_equal(f(S.reshape(20, 20, 4)).reshape(-1), b)
    vb = la.value("v_2delta", S)
    vs = np.array([la.value("v_2delta", s) for s in S])
    assert np.array_equal(vb, vs, equal_nan=True)  # bit for bit
    for name in ("control", "bang"):
        cb = la.control(S, name)
        cs = np.array([la.control(s, name) for s in S])
        assert cb.shape == cs.shape and np.array_equal(cb, cs, equal_nan=True)
    # lists and tuples are single states too
    assert la.phi_safer(list(S[1])) == la.phi_safer(S[1]) == la.phi_safer(tuple(S[1].tolist()))


def test_control_tables(tmp_path):
    la = make_4d(tmp_path)
    # channel 0 is px * vx: multilinear, reproduced; channel 1 is sign(vy) at nodes
    s = [0.3, 0.1, -0.7, 0.0]
    assert la.control(s, "control")[0] == pytest.approx(0.3 * -0.7, abs=1e-6)
    # nearest-node bang-bang: exactly a node value (+-1), never a blend
    for x in (-1.9, -0.3, -0.2, 0.2, 0.6, 1.9):
        assert la.control([x, 0, 0, 0], "bang")[0] == (np.sign(round(x / 0.5) * 0.5) or 0.0)
    with pytest.raises(ConfigError, match="name the control table"):
        la.control(s)
    with pytest.raises(ConfigError, match="expected 4 entries"):
        la.phi_safer([0.0, 0.0])


def test_scalar_threshold_rule_battery_style(tmp_path):
    """Battery's TTF2D(b) = b - cost* < T_max is a 1-D table over b through the same path."""
    cost_star, t_max = 0.07, 0.2
    g_b = Grid.named(("b",), ("1",), (0.0,), (1.0,), (2,))  # two nodes hold v(b) = b exactly
    ttf = Table(
        "ttf2d_rule",
        g_b,
        [0.0, 1.0],
        "value",
        {"ttf2d": SetSpec(cost_star + t_max, "le", "TTF2D holds where b <= cost* + T_max")},
        1e-6,
    )
    saf = Table(
        "phi_safer_rule",
        g_b,
        [0.0, 1.0],
        "value",
        {"phi_safer": SetSpec(0.85, "gt", "PhiSafer holds where b > 0.85")},
        1e-6,
    )
    g_bh = Grid.named(("b", "h"), ("1", "m"), (0.0, 0.0), (1.0, 50.0), (11, 6))
    X = g_bh.states
    reserve = Table(
        "reserve",
        g_bh,
        X[..., 0] - 0.004 * X[..., 1],
        "value",
        {"phi_safe": SetSpec(0.0, "gt", "phi_safe holds where b > T_max(h)")},
        0.0,
    )
    la = loaded(tmp_path, [ttf, saf, reserve], state_axes=("b", "h"))
    assert la.axes == ("b", "h")
    for b in np.linspace(0.0, 1.0, 101):
        if abs(b - (cost_star + t_max)) > 1e-5:
            assert la.ttf2d([b, 10.0]) == (b - cost_star < t_max)
        if abs(b - 0.85) > 1e-5:
            assert la.phi_safer([b, 10.0]) == (b > 0.85)
    assert la.ttf2d([1.01, 10.0]) is True and la.phi_safer([1.01, 10.0]) is False  # off the grid
    assert la.phi_safe([0.3, 50.0]) is True and la.phi_safe([0.1, 50.0]) is False


def test_set_split_over_tables_planar_and_vertical(tmp_path):
    """T = min(T_planar, T_vertical): TTF2D is the union, PhiSafer the intersection of the parts."""
    gp = Grid.named(("px", "vx"), ("m", "m/s"), (-1.0, -1.0), (1.0, 1.0), (3, 3))
    gz = Grid.named(("z", "vz"), ("m", "m/s"), (0.0, -1.0), (4.0, 1.0), (3, 3))
    Xp, Xz = gp.states, gz.states
    vp = Xp[..., 0]  # planar part: positive for px > 0
    vz = Xz[..., 0] - 2.0  # vertical part: positive for z > 2
    ttf = SetSpec(0.0, "le", "TTF2D part")
    saf = SetSpec(0.0, "gt", "PhiSafer part")
    la = loaded(
        tmp_path,
        [
            Table("v2_planar", gp, vp, "value", {"ttf2d": ttf}, 0.01),
            Table("v2_vertical", gz, vz, "value", {"ttf2d": ttf}, 0.01),
            Table("vk_planar", gp, vp, "value", {"phi_safer": saf}, 0.01),
            Table("vk_vertical", gz, vz, "value", {"phi_safer": saf}, 0.01),
        ],
        state_axes=("px", "z", "vx", "vz"),
    )
    for px in (-0.5, 0.5):
        for z in (1.0, 3.0):
            s = [px, z, 0.0, 0.0]
            both_safe = px > 0 and z > 2
            assert la.phi_safer(s) is both_safe
            assert la.ttf2d(s) is (not both_safe)


def test_refused_file_is_refused_by_load(tmp_path):
    p = tmp_path / "bad.h5"
    p.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    with pytest.raises(ArtifactError) as ei:
        load_artifact(p)
    assert ei.value.check == "open" and str(p) in str(ei.value)
    la = make_4d(tmp_path)
    with pytest.raises(ArtifactError, match="no predicate set 'phi_safe'"):
        la.phi_safe([0.0, 0.0, 0.0, 0.0])


def test_runtime_import_leaves_jax_out(tmp_path):
    code = (
        "import sys, time; t = time.perf_counter(); import hjreach.rta, hjreach.rta.lookup, "
        "hjreach.rta.executor, hjreach.rta.mcap_export, hjreach.artifact; dt = time.perf_counter() - t; "
        "bad = [m for m in sys.modules if m in ('jax', 'mcap') "
        "or m.startswith(('jax.', 'mcap.', 'dynamics', 'synth'))]; "
        "print(dt); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert r.returncode == 0, r.stdout + r.stderr


# ------------------------------------------------------------------------------ margins


def test_interpolation_bound_is_tight_on_the_worst_case():
    """|x| on a grid whose node sits off the kink: error at the kink reaches L dx / 2 exactly."""
    g = Grid.named(("x",), ("m",), (-1.0,), (1.0,), (3,))
    # nodes -1, 0, 1 hold |x - 0| ; V_true(x) = |x - 0.5| would have error 0.5 at x = 0.5:
    # V_true(nodes) = 1.5, 0.5, 0.5 ; interpolant at 0.5 = 0.5 ; true = 0 ; L = 1, dx = 1 -> bound 0.5
    vals = np.abs(np.array([-1.0, 0.0, 1.0]) - 0.5)
    term = interpolation_term(g, vals)
    assert term.value == pytest.approx(0.5)
    assert lipschitz(g, vals).tolist() == [1.0]


def test_interpolation_bound_holds_with_a_periodic_axis(tmp_path):
    """Interpolating V(theta, w) = |sin theta| + |w - 0.3| (kinks off the nodes) never errs by more
    than the interpolation term, including across the periodic seam; the band version is no larger."""
    g = Grid.named(
        ("theta", "w"), ("rad", "1"), (-np.pi, -1.0), (np.pi, 1.0), (12, 9), (True, False)
    )

    def f(th, w):
        return np.abs(np.sin(th + 0.1)) + np.abs(w - 0.3)

    X = g.states
    vals = f(X[..., 0], X[..., 1])
    la = loaded(tmp_path, [Table("v", g, vals)])
    S = np.random.default_rng(5).uniform((-np.pi, -1.0), (np.pi, 1.0), size=(50_000, 2))
    err = np.max(np.abs(la.value("v", S) - f(S[:, 0], S[:, 1])))
    term = interpolation_term(g, vals)
    assert err <= term.value + 1e-6
    assert err > 0.3 * term.value  # the bound is not vacuous
    assert interpolation_term(g, vals, level=1.0).value <= term.value


def test_discretization_term_from_two_resolutions():
    gc = Grid.named(("x", "y"), ("m", "m"), (0.0, 0.0), (1.0, 1.0), (5, 5))
    gf = Grid.named(("x", "y"), ("m", "m"), (0.0, 0.0), (1.0, 1.0), (9, 9))
    truth = lambda X: np.sin(X[..., 0]) + X[..., 1] ** 2
    err = lambda X, h: h * np.cos(3 * X[..., 0]) * np.cos(2 * X[..., 1])
    vc = truth(gc.states) + err(gc.states, 0.25)
    vf = truth(gf.states) + err(gf.states, 0.125)
    term = discretization_term((gc, vc), (gf, vf))
    actual_fine_error = np.max(np.abs(vf - truth(gf.states)))
    assert term.value == pytest.approx(0.125, rel=1e-6)  # max |h_c - h_f| * |s| at a shared node
    assert term.value >= actual_fine_error - 1e-12
    with pytest.raises(ConfigError, match="not a refinement"):
        discretization_term(
            (gc, vc), (Grid.named(gf.axes, gf.units, gf.lo, gf.hi, (8, 9)), np.zeros((8, 9)))
        )


def test_hold_and_float32_terms_and_record():
    t = hold_drift_term([2.0, 1.0], 0.01, [3.0, 0.5])
    assert t.value == pytest.approx((3 * 2 + 0.5 * 1) * 0.01)
    assert float32_term(np.array([-4.0, 2.0])).value == pytest.approx(4 * 2**-24)
    g = Grid.named(("x",), ("m",), (0.0,), (1.0,), (11,))
    m = table_margin(g, np.linspace(0, 2, 11), f_bound=[1.0], period=0.01)
    assert set(m.components) == {"interpolation", "command hold", "float32 storage"}
    assert m.total == pytest.approx(2.0 * 0.1 / 2 + 2.0 * 1.0 * 0.01 + 2 * 2**-24)
    assert m.source.startswith("epsilon = ") and "interpolation" in m.source


# ------------------------------------------------------------------------------ soundness


def viability_value(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Double integrator x' = v, v' = u, |u| <= 1, stay in |x| <= 1: the viability kernel is
    {|x + v|v|/2| <= 1 and |x| <= 1} (brake at full effort); this Lipschitz V is > 0 inside."""
    return np.minimum(1.0 - np.abs(x + v * np.abs(v) / 2), 1.0 - np.abs(x))


def _score(tmp_path, grid, values, sets, eps, S, truth):
    """(false-safe phi_safer, false-stay not-ttf2d, fraction of the true set given up) of a lookup
    of `values` with margin eps on samples S whose true membership is `truth`."""
    la = loaded(tmp_path, [Table("v", grid, values, "value", sets, eps)])
    safe, stay = la.phi_safer(S), ~la.ttf2d(S)
    return (
        int(np.sum(safe & ~truth)),
        int(np.sum(stay & ~truth)),
        float(np.sum(truth & ~safe) / np.sum(truth)),
    )


def test_soundness_against_closed_form(tmp_path, capsys):
    """No sampled state the lookup calls safe lies outside the true set; report what the margin costs.

    The table is the closed form sampled on a coarse grid plus a simulated first-order solver error
    C h s(x) (s smooth, |s| <= 1); the margin is measured the way pipelines do (two resolutions).
    """
    lo, hi = (-2.0, -3.0), (2.0, 3.0)

    def table(n: tuple[int, int]) -> tuple[Grid, np.ndarray]:
        g = Grid.named(("x", "v"), ("m", "m/s"), lo, hi, n)
        X = g.states
        h = max(g.spacing)
        return g, viability_value(X[..., 0], X[..., 1]) + 0.5 * h * np.sin(
            3 * X[..., 0] + 1
        ) * np.cos(2 * X[..., 1])

    rng = np.random.default_rng(7)
    S = rng.uniform(lo, hi, size=(200_000, 2))
    truth = viability_value(S[:, 0], S[:, 1]) > 0
    sets = {
        "phi_safer": SetSpec(0.0, "gt", "safe where V > 0"),
        "ttf2d": SetSpec(0.0, "le", "switch where V <= 0"),
    }
    given_up = {}
    for coarse_n, fine_n in (((11, 16), (21, 31)), ((21, 31), (41, 61))):
        gc, vc = table(coarse_n)
        gf, vf = table(fine_n)
        margin = table_margin(gf, vf, level=0.0, coarse=(gc, vc))  # cells near the level only
        global_margin = table_margin(gf, vf, coarse=(gc, vc))  # every cell
        assert margin.total <= global_margin.total
        results = {
            label: _score(tmp_path, gf, vf, sets, eps, S, truth)
            for label, eps in (
                ("margin", margin.total),
                ("global", global_margin.total),
                ("no margin", 0.0),
            )
        }
        with capsys.disabled():
            print(
                f"\n[soundness] {fine_n[0]}x{fine_n[1]} table: {margin.source}\n[soundness]   band margin "
                f"{margin.total:.4f}: {results['margin'][0]} false-safe of {len(S)}, gives up "
                f"{100 * results['margin'][2]:.1f}% of the true set | global margin {global_margin.total:.4f}: "
                f"{results['global'][0]} false-safe, gives up {100 * results['global'][2]:.1f}% | no margin: "
                f"{results['no margin'][0]} false-safe, gives up {100 * results['no margin'][2]:.1f}%"
            )
        assert results["margin"][:2] == (0, 0)  # sound: zero false-safe
        assert results["global"][:2] == (0, 0)
        assert (
            results["no margin"][0] > 0
        )  # the check can fail: without the margin unsafe states pass
        given_up[fine_n] = results["margin"][2]
    # what the margin costs shrinks with resolution (the bound is O(dx))
    assert given_up[(41, 61)] < 0.75 * given_up[(21, 31)]


def finite_horizon_safe(x: np.ndarray, v: np.ndarray, tau: float) -> np.ndarray:
    """Double integrator, |u| <= 1: states that can stay in |x| <= 1 for tau seconds (brake fully,
    then hold). Braking from speed w >= 0 covers w^2/2 if it stops within tau, else w tau - tau^2/2."""

    def g(w):
        w = np.maximum(w, 0.0)
        return np.where(w <= tau, w**2 / 2, w * tau - tau**2 / 2)

    return (np.abs(x) <= 1) & (x + g(v) <= 1) & (x - g(-v) >= -1)


def test_soundness_of_solver_tables_against_closed_form(tmp_path, capsys):
    """The same check on tables computed by hjreach.solver.solvers (BRT of |x| > 1, control avoiding)."""
    import os

    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from dataclasses import dataclass

    import jax.numpy as jnp

    from hjreach import solver
    from hjreach.grid import Grid
    from hjreach.sets import Box
    from hjreach.solver.system import AffineDynamics

    @dataclass(frozen=True)
    class Brake(AffineDynamics):
        control_mode: str = "max"  # the controller avoids the failure set
        disturbance_mode: str = "min"

        @property
        def control_set(self):
            return Box([-1.0], [1.0])

        @property
        def disturbance_set(self):
            return None

        def drift(self, x):
            return jnp.array([x[1], 0.0 * x[0]])

        def control_matrix(self, x):
            return jnp.array([[0.0], [1.0]], dtype=x.dtype)

        def disturbance_matrix(self, x):
            return jnp.zeros((2, 1), dtype=x.dtype)

    tau, lo, hi = 1.0, (-2.0, -3.0), (2.0, 3.0)

    def table(n):
        g = Grid(lo, hi, n)
        X = np.asarray(g.states)
        sol = solver.solve(Brake(), g, 1.0 - np.abs(X[..., 0]), [0.0, tau], kind="brt")
        return Grid.named(("x", "v"), ("m", "m/s"), lo, hi, n), np.asarray(
            sol.values[-1], dtype=np.float64
        )

    gc, vc = table((21, 31))
    gf, vf = table((41, 61))
    margin = table_margin(gf, vf, level=0.0, coarse=(gc, vc))
    rng = np.random.default_rng(11)
    S = rng.uniform(lo, hi, size=(200_000, 2))
    truth = finite_horizon_safe(S[:, 0], S[:, 1], tau)
    sets = {
        "phi_safer": SetSpec(0.0, "gt", "safe for tau where V > 0"),
        "ttf2d": SetSpec(0.0, "le", "may fail within tau where V <= 0"),
    }
    # "wrong side": the margin added to the values instead of required of them, i.e. the lookup
    # erring by epsilon in the unsafe direction. The sampling must catch that (so the check can fail).
    out = {
        label: _score(tmp_path, gf, vf + shift, sets, eps, S, truth)
        for label, shift, eps in (
            ("margin", 0.0, margin.total),
            ("no margin", 0.0, 0.0),
            ("wrong side", margin.total, 0.0),
        )
    }
    with capsys.disabled():
        print(
            f"\n[soundness/solver] 41x61 BRT (hjreach.solver.solvers, coarse 21x31 for the discretization "
            f"term), tau = {tau} s: {margin.source}"
            + "".join(
                f"\n[soundness/solver]   {k}: {v[0]} false-safe (phi_safer), {v[1]} false-stay "
                f"(not ttf2d) of {len(S)}; gives up {100 * v[2]:.1f}% of the true set"
                for k, v in out.items()
            )
        )
    assert out["margin"][:2] == (0, 0)  # sound: nothing called safe lies outside the true set
    assert out["margin"][2] < 0.5  # and not vacuous
    assert (
        out["wrong side"][0] > 0 and out["wrong side"][1] > 0
    )  # the sampling detects an epsilon error


def test_time_to_failure_table_with_inf(tmp_path):
    """+inf ("never within the horizon") stays inf where it has weight, never turns into NaN."""
    g = Grid.named(("x", "v"), ("m", "m/s"), (0.0, 0.0), (2.0, 1.0), (3, 2))
    T = np.array([[0.5, 1.0], [1.5, np.inf], [2.0, np.inf]])
    la = loaded(tmp_path, [Table("ttf", g, T, "time_to_failure")])
    pts = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.5], [1.5, 1.0], [0.5, 0.5]])
    want = [0.5, 1.0, 1.5, np.inf, np.inf, np.inf]
    assert [la.value("ttf", p) for p in pts] == want
    assert la.value("ttf", pts).tolist() == want
