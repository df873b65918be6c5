"""The audit: a closed-form table shifted by less than its true slack passes, by more
than its slack plus the audit's resolution fails; tampered quad artifacts are refused by `check`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hjreach.artifact import SetSpec, Table
from hjreach.grid import Grid
from synth.audit import audit_table
from synth.quad10d import rollouts as ro
from synth.workspace import SafeSetSpec, load_map

pytestmark = pytest.mark.slow  # pipeline-sized: kept out of the fast subset (-m "not slow")

H = 0.3  # horizon (s)
A_RANGE, DP, DV = (-2.0, 2.0), 0.1, 0.1


@pytest.fixture(scope="module")
def vertical_model():
    """The vertical workspace model (z' = v + d_p, v' = a + d_v) against ground and ceiling, whose
    exact value min_inputs min_t l(x(t)) is `ro.vertical_exact_slack` (two constant bang signals)."""
    wmap = load_map()
    spec = SafeSetSpec(
        teb_xy=1.0, teb_z=0.2, a_brake_xy=0.5, a_brake_z=2.0, v_max_xy=2.0, v_max_z=2.0
    )
    grid = Grid.named(("p_z", "v_z"), ("m", "m/s"), (0.0, -2.2), (6.0, 2.2), (41, 41))

    def exact(X):
        return ro.vertical_exact_slack(X, wmap, spec, A_RANGE, DP, DV, horizon=H, samples=600)

    return grid, exact


def _table(grid, values, margin=0.0):
    return Table(
        "v_kdelta_vertical",
        grid,
        np.asarray(values, np.float32),
        "value",
        {"phi_safer": SetSpec(0.0, "gt", "test")},
        margin,
        "test",
    )


def _audit(t, exact):
    return audit_table(
        t, "phi_safer", exact, horizon=H, band=0.3, adversaries="exact", refine=4, n_random=0
    )


def test_exact_witness_is_the_minimum_over_held_bang_bang_inputs(vertical_model):
    """Random piecewise-constant inputs (held 0.01 s) never go below the two-signal witness."""
    _grid, exact = vertical_model
    rng = np.random.default_rng(1)
    X = rng.uniform((0.5, -1.8), (5.5, 1.8), (200, 2))
    ref = exact(X)
    wmap = load_map()
    spec = SafeSetSpec(1.0, 0.2, 0.5, 2.0, 2.0, 2.0)
    from synth.workspace import vertical_margin

    for _ in range(20):
        z, v = X[:, 0].copy(), X[:, 1].copy()
        worst = vertical_margin(np.stack([z, v], -1), wmap, spec)
        for _k in range(30):
            a = rng.uniform(A_RANGE[0] - DV, A_RANGE[1] + DV, 200)
            dp = rng.uniform(-DP, DP, 200)
            for _j in range(4):  # 4 sub-steps per hold, exact per sub-step
                dt = 0.01 / 4
                z, v = z + (v + dp) * dt + 0.5 * a * dt**2, v + a * dt
                worst = np.minimum(worst, vertical_margin(np.stack([z, v], -1), wmap, spec))
        assert np.all(worst >= ref - 1e-9)


def test_shift_below_the_true_slack_passes_and_above_slack_plus_resolution_fails(vertical_model):
    grid, exact = vertical_model
    v_nodes = exact(grid.states.reshape(-1, 2)).reshape(grid.shape)
    from synth.margins import interpolation_term

    e = interpolation_term(grid, v_nodes, level=0.0).value
    shipped = v_nodes - e  # a sound table: interpolation bound subtracted
    # its true slack s*: the largest raise that keeps every called-safe state truly safe, from a
    # lattice 8x finer than the audit's (the exact value on it)
    xs = np.stack(
        np.meshgrid(np.linspace(0, 6, 321), np.linspace(-2.2, 2.2, 321), indexing="ij"), -1
    ).reshape(-1, 2)
    vt = exact(xs)
    interp = grid.interpolate(shipped, xs)
    s_star = float(-np.max(interp[vt <= 0]))
    assert s_star > 0.0
    ok = _audit(_table(grid, shipped + 0.8 * s_star), exact)
    assert ok.passed and ok.tried > 1000 and ok.worst_slack >= 0
    bad = _audit(_table(grid, shipped + s_star + ok.resolution + 1e-3), exact)
    assert not bad.passed and bad.counterexamples > 0 and bad.worst_slack < 0
    assert "counterexamples" in bad.result().line() and bad.result().tried == bad.tried
    # the margin field moves the threshold the same way (sure_test applies it)
    assert _audit(
        _table(grid, shipped + s_star + ok.resolution + 1e-3, margin=2 * ok.resolution + s_star),
        exact,
    ).passed


def test_flipped_direction_is_audited_as_the_file_states(vertical_model):
    grid, exact = vertical_model
    v_nodes = exact(grid.states.reshape(-1, 2)).reshape(grid.shape)
    t = _table(grid, v_nodes - 0.2)
    flipped = dataclasses.replace(t, sets={"phi_safer": SetSpec(0.0, "le", "flipped")})
    assert _audit(t, exact).passed
    res = _audit(flipped, exact)
    assert not res.passed and res.counterexamples > 100 and res.worst_slack < -0.05


# ---------------------------------------------------------------------------------------------
# tampering with the shipped quad artifact


@pytest.fixture(scope="module")
def shipped():
    from hjreach.artifact import read_artifact
    from hjreach.resources import data_file

    return read_artifact(data_file("quad10d_default.h5"))


def _rewrite(art, tmp_path, **changes):
    """Write a tampered copy with `write_artifact` (checksums recomputed) and read it back."""
    from hjreach.artifact import read_artifact, write_artifact

    path = tmp_path / "tampered.h5"
    write_artifact(path, dataclasses.replace(art, **changes))
    return read_artifact(path)


def _failed(results):
    return {r.name for r in results if not r.passed}


def test_ttf2d_raised_by_5m_with_checksum_updated_is_refused(shipped, tmp_path):
    from synth.quad10d.checks import audit

    t = shipped.tables["v_2delta_planar"]
    raised = dataclasses.replace(t, values=np.asarray(t.values) + 5.0)
    bad = _rewrite(shipped, tmp_path, tables={**shipped.tables, "v_2delta_planar": raised})
    res = [a for a in audit(bad, tables=("v_2delta_planar",))]
    assert len(res) == 1 and not res[0].passed and res[0].worst_slack < -1.0


def test_flipped_phi_safer_holds_is_refused(shipped, tmp_path):
    from synth.quad10d.checks import audit, consistency_checks

    t = shipped.tables["v_kdelta_vertical"]
    flipped = dataclasses.replace(
        t, sets={"phi_safer": dataclasses.replace(t.sets["phi_safer"], holds="le")}
    )
    bad = _rewrite(shipped, tmp_path, tables={**shipped.tables, "v_kdelta_vertical": flipped})
    assert "set directions" in _failed(consistency_checks(bad))
    (res,) = audit(bad, tables=("v_kdelta_vertical",))
    assert not res.passed and res.counterexamples > 0


def test_widened_input_set_is_refused(shipped, tmp_path):
    from synth.quad10d.checks import consistency_checks

    th = math.radians(30)
    wide = dict(
        shipped.input_set,
        lo=[-th, -th, shipped.input_set["lo"][2]],
        hi=[th, th, shipped.input_set["hi"][2]],
    )
    bad = _rewrite(shipped, tmp_path, input_set=wide)
    assert "input set from the parameters" in _failed(consistency_checks(bad))


@pytest.mark.parametrize(
    "key, value, refused_by",
    [
        (
            "ac_theta_max_deg",
            12.0,
            {"input set from the parameters", "TEB levels from the tracking tables"},
        ),
        ("d1", 6.0, {"input set from the parameters", "TEB levels from the tracking tables"}),
        ("ac_az_max", 2.5, {"input set from the parameters"}),
    ],
)
def test_ac_contract_changed_after_synthesis_is_refused(shipped, tmp_path, key, value, refused_by):
    from synth.quad10d.checks import consistency_checks

    bad = _rewrite(shipped, tmp_path, params={**shipped.params, key: value})
    assert refused_by <= _failed(consistency_checks(bad))


def test_shipped_artifact_passes_the_audit(shipped):
    from synth.quad10d.checks import audit, consistency_checks

    assert not _failed(consistency_checks(shipped))
    res = audit(shipped)
    assert len(res) == 6 and all(r.passed for r in res), [r.result().line() for r in res]
    assert all(r.tried > 100 for r in res)
