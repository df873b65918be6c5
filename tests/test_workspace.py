"""The workspace map, the closed-form phi_safe, the per-cell reach bound and the workspace models."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hjreach.errors import ConfigError
from synth.quad10d import rollouts as ro
from synth.workspace import (
    SafeSetSpec,
    _segment_box_linf,
    braking_state_planar,
    default_map_path,
    load_map,
    map_from_dict,
    planar_margin,
    stop_offset_planar,
    vertical_margin,
)

SPEC = SafeSetSpec(teb_xy=0.8, teb_z=0.2, a_brake_xy=0.5, a_brake_z=2.0, v_max_xy=2.0, v_max_z=2.0)


def test_default_map_is_readable_and_round_trips():
    m = load_map()
    assert m.source == str(default_map_path())
    assert m.lo == (0.0, 0.0, 0.0) and m.hi == (20.0, 20.0, 6.0)
    assert len(m.obstacles) >= 4
    again = map_from_dict(json.loads(m.to_json()), source="round trip")
    assert again.obstacles == m.obstacles and again.lo == m.lo and again.hi == m.hi


@pytest.mark.parametrize(
    "text, field",
    [
        ("{not json", "not valid JSON"),
        ('{"obstacles": []}', "bounds"),
        ('{"bounds": {"min": [0, 0], "max": [1, 1, 1]}}', "bounds.min"),
        ('{"bounds": {"min": [0, 0, 0], "max": [10, 10, 0]}}', "must be < max"),
        (
            '{"bounds": {"min": [0, 0, 0], "max": [10, 10, 5]}, "obstacles": [{"min": [1, 1, 0], "max": [0, 2, 1]}]}',
            "obstacles[0]",
        ),
        (
            '{"bounds": {"min": [0, 0, 0], "max": [10, 10, 5]}, "obstacles": [{"min": [20, 20, 0], "max": [21, 21, 1]}]}',
            "outside the map",
        ),
        (
            '{"bounds": {"min": [0, 0, 0], "max": [10, 10, 5]}, "obstacles": [{"min": [1, 1, 0], "max": ["a", 2, 1]}]}',
            "expected numbers",
        ),
    ],
)
def test_bad_maps_are_refused_naming_the_file(tmp_path, text, field):
    path = tmp_path / "bad_map.json"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_map(path)
    assert str(path) in str(e.value) and field in str(e.value)


def test_missing_map_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_map(tmp_path / "nope.json")


def test_segment_box_distance_matches_dense_sampling():
    rng = np.random.default_rng(1)
    p = rng.uniform(-3, 3, (1000, 2))
    s = rng.uniform(-4, 4, (1000, 2))
    lo, hi = np.array([-0.5, -1.0]), np.array([1.0, 0.5])
    exact = _segment_box_linf(p, s, lo, hi)
    t = np.linspace(0, 1, 4001)[None, :, None]
    x = p[:, None] + t * s[:, None]
    dense = np.max(np.maximum(np.maximum(lo - x, x - hi), 0), axis=-1).min(axis=1)
    assert np.all(exact <= dense + 1e-12)  # the closed form is a true minimum
    assert np.max(dense - exact) < 2e-3  # and is attained (step <= 4 / 4000 per axis)


def test_margin_at_rest_is_clearance_minus_teb():
    m = load_map()
    # at rest west of house_se (x_lo = 13.5), level with its middle: L-inf clearance 13.5 - 11 = 2.5
    x = np.array([[11.0, 4.0, 0.0, 0.0]])
    assert planar_margin(x, m, SPEC)[0] == pytest.approx(2.5 - SPEC.teb_xy)
    # moving towards it at 1 m/s: the stop point is 1^2 / (2 a) = 1 m further east
    x = np.array([[11.0, 4.0, 1.0, 0.0]])
    assert planar_margin(x, m, SPEC)[0] == pytest.approx(1.5 - SPEC.teb_xy)
    # vertical: at rest 1 m above ground; falling at 1 m/s stops 0.25 m lower
    assert vertical_margin(np.array([1.0, 0.0]), m, SPEC) == pytest.approx(1.0 - SPEC.teb_z)
    assert vertical_margin(np.array([1.0, -1.0]), m, SPEC) == pytest.approx(0.75 - SPEC.teb_z)


def test_phi_safe_is_invariant_under_the_braking_sc():
    """The rest of a straight braking path is a braking path: the margin never decreases along it."""
    m = load_map()
    rng = np.random.default_rng(2)
    X = np.concatenate(
        [rng.uniform([0, 0], [20, 20], (40000, 2)), rng.uniform(-2, 2, (40000, 2))], axis=1
    )
    m0 = planar_margin(X, m, SPEC)
    X = X[m0 > 0][:3000]
    assert X.shape[0] > 500
    m_prev = planar_margin(X, m, SPEC)
    for t in np.linspace(0.05, 4.5, 90):
        p, v = braking_state_planar(X[:, :2], X[:, 2:], SPEC.a_brake_xy, t)
        mt = planar_margin(np.concatenate([p, v], axis=1), m, SPEC)
        assert np.all(mt >= m_prev - 1e-9)
        m_prev = mt
    _, v_end = braking_state_planar(X[:, :2], X[:, 2:], SPEC.a_brake_xy, 5.0)
    assert np.allclose(v_end, 0.0)
    # per-axis braking never exceeds a_brake
    vmax = np.max(np.abs(X[:, 2:]), axis=1, keepdims=True)
    assert np.all(
        np.abs(X[:, 2:] / np.where(vmax > 0, vmax, 1) * SPEC.a_brake_xy) <= SPEC.a_brake_xy + 1e-12
    )
    assert np.allclose(stop_offset_planar(np.array([[1.0, 0.5]]), 0.5), [[1.0, 0.5]])


def test_cell_bound_is_sound_against_sampled_bang_bang_inputs():
    m = load_map()
    rng = np.random.default_rng(3)
    inputs = ro.PlanarInputs(a_max=1.73, d_p_max=0.1, d_v_max=0.1)
    size = np.array([0.3, 0.3, 0.2, 0.2])
    lo = np.concatenate([rng.uniform(0, 19.7, (4000, 2)), rng.uniform(-2, 1.8, (4000, 2))], axis=1)
    ok = ro.planar_cell_bound(lo, lo + size, m, SPEC, inputs, horizon=0.2)
    assert 50 < ok.sum() < ok.size  # some cells certified, not all (the test can fail)
    cells = lo[ok][:200]
    x0 = cells + rng.uniform(0, 1, cells.shape) * size
    r = ro.planar_worst_case_rollouts(x0, m, SPEC, inputs, horizon=0.2, ac_period=0.02)
    assert np.all(r["min_margin"] > 0)


def test_vertical_cell_bound_is_sound():
    m = load_map()
    rng = np.random.default_rng(4)
    lo = np.stack([rng.uniform(0, 5.9, 3000), rng.uniform(-2, 1.9, 3000)], axis=1)
    size = np.array([0.1, 0.1])
    ok = ro.vertical_cell_bound(lo, lo + size, m, SPEC, (-2.0, 2.0), 0.1, 0.1, horizon=0.2)
    assert 10 < ok.sum() < ok.size
    x0 = lo[ok] + rng.uniform(0, 1, (int(ok.sum()), 2)) * size
    r = ro.vertical_worst_case_rollouts(
        x0, m, SPEC, (-2.0, 2.0), 0.1, 0.1, horizon=0.2, ac_period=0.01
    )
    assert np.all(r["min_margin"] > 0)


def test_workspace_models_are_well_formed():
    from dynamics.workspace import PlanarWorkspace, VerticalWorkspace

    for model, n in ((PlanarWorkspace(), 4), (VerticalWorkspace(), 2)):
        model.check(n)
        assert model.control_mode == "min" and model.disturbance_mode == "min"
    pw = PlanarWorkspace()
    assert pw.a_max == pytest.approx(9.81 * np.tan(np.pi / 9))
    import jax.numpy as jnp

    # cooperative players: H = p.v - a |p_v| - d |p| (every input pushes the value down)
    x = jnp.array([1.0, 2.0, 0.5, -1.0])
    p = jnp.array([0.3, -0.2, 1.0, 0.5])
    h = float(pw.hamiltonian(x, p))
    expect = 0.3 * 0.5 + (-0.2) * (-1.0) - pw.a_max * 1.5 - 0.1 * (0.3 + 0.2 + 1.0 + 0.5)
    assert h == pytest.approx(expect, rel=1e-5)
