"""Grid conventions and multilinear interpolation (the runtime relies on these exact rules)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hjreach.errors import ConfigError
from hjreach.grid import Grid
from hjreach.solver import grid_ops


def test_spacing_and_coordinates_follow_the_pinned_convention():
    g = Grid((-1.0, 0.0), (1.0, 2 * math.pi), (5, 8), (False, True))
    assert g.ndim == 2 and g.shape == (5, 8)
    assert g.spacing == pytest.approx((0.5, 2 * math.pi / 8))
    x, th = g.coordinates
    np.testing.assert_allclose(x, [-1, -0.5, 0, 0.5, 1])  # both ends are nodes
    np.testing.assert_allclose(th, np.arange(8) * 2 * math.pi / 8)  # endpoint excluded
    assert g.states.shape == (5, 8, 2)
    np.testing.assert_allclose(g.states[3, 2], [0.5, 2 * 2 * math.pi / 8])
    assert hash(g) == hash(Grid([-1, 0], [1, 2 * math.pi], [5, 8], [0, 1]))


def _bilinear(xs):
    x, y = xs[..., 0], xs[..., 1]
    return 0.3 + 2.0 * x - 1.5 * y + 0.7 * x * y


def test_interpolation_is_exact_for_multilinear_functions_including_the_upper_edge():
    g = Grid((-1.0, -2.0), (1.0, 2.0), (11, 9))
    values = _bilinear(g.states)
    pts = np.array(
        [[0.13, -0.77], [1.0, 2.0], [-1.0, -2.0], [1.0, 0.3], [0.99, 1.999], [-0.05, 2.0]]
    )
    np.testing.assert_allclose(np.asarray(g.interpolate(values, pts)), _bilinear(pts), atol=1e-5)


def test_outside_the_domain_and_nan_give_nan():
    g = Grid((-1.0, -2.0), (1.0, 2.0), (11, 9))
    values = _bilinear(g.states)
    pts = np.array([[1.0 + 1e-4, 0.0], [0.0, -2.01], [np.nan, 0.0], [0.2, 0.2]])
    out = np.asarray(g.interpolate(values, pts))
    assert np.all(np.isnan(out[:3])) and np.isfinite(out[3])


def test_periodic_axis_wraps():
    g = Grid((0.0,), (2 * math.pi,), (64,), (True,))
    values = np.sin(g.coordinates[0])
    a = np.asarray(
        g.interpolate(values, np.array([[0.3], [0.3 + 2 * math.pi], [0.3 - 4 * math.pi]]))
    )
    np.testing.assert_allclose(a, a[0], atol=1e-5)
    # between the last node and hi (== lo): interpolates between v[-1] and v[0]
    x = 2 * math.pi - 0.5 * g.spacing[0]
    mid = float(np.asarray(g.interpolate(values, np.array([[x]])))[0])
    assert mid == pytest.approx(0.5 * (values[-1] + values[0]), abs=1e-6)


def test_gradient_interpolation_exact_for_linear_and_periodic():
    g = Grid((-1.0, 0.0), (1.0, 2 * math.pi), (21, 128), (False, True))
    lin = 2.0 * g.states[..., 0] + np.sin(g.states[..., 1])
    pts = np.array([[0.31, 1.0], [-1.0, 0.0], [1.0, 6.2]])
    grad = np.asarray(grid_ops.interpolate_gradient(g, lin, pts))
    np.testing.assert_allclose(grad[:, 0], 2.0, atol=1e-4)
    # central difference of sin on the periodic axis: error ~ dx^2/6
    np.testing.assert_allclose(grad[:, 1], np.cos(pts[:, 1]), atol=g.spacing[1] ** 2)


def test_table_values_with_extra_axes():
    g = Grid((0.0, 0.0), (1.0, 1.0), (3, 3))
    table = np.stack([_bilinear(g.states), 2 * _bilinear(g.states)], axis=-1)
    out = np.asarray(g.interpolate(table, np.array([[0.25, 0.75]])))
    assert out.shape == (1, 2)
    np.testing.assert_allclose(
        out[0], np.array([1, 2]) * _bilinear(np.array([0.25, 0.75])), atol=1e-5
    )


@pytest.mark.parametrize(
    "kw",
    [
        {"lo": (0,), "hi": (0,), "shape": (5,)},  # empty axis
        {"lo": (0, 0), "hi": (1,), "shape": (5,)},  # mismatched lengths
        {"lo": (0,), "hi": (1,), "shape": (1,)},  # too few points
        {"lo": (0,), "hi": (np.inf,), "shape": (5,)},  # unbounded
    ],
)
def test_bad_grids_are_refused(kw):
    with pytest.raises(ConfigError):
        Grid(**kw)


def test_interpolate_refuses_wrong_shapes():
    g = Grid((0.0, 0.0), (1.0, 1.0), (3, 3))
    with pytest.raises(ConfigError, match="expected shape"):
        g.interpolate(np.zeros((3, 4)), np.zeros((1, 2)))
    with pytest.raises(ConfigError, match="states of shape"):
        g.interpolate(np.zeros((3, 3)), np.zeros((1, 3)))


def test_gradient_out_of_domain_policy_at_the_exact_bounds_and_periodic_wrap():
    # Same policy as `interpolate`: the closed box [lo, hi] is inside on a non-periodic axis
    # (hi itself included), a hair beyond is NaN in every component, and periodic coordinates
    # wrap (theta = hi = 2 pi is theta = lo; theta - 2 pi k is theta).
    g = Grid((-1.0, 0.0), (1.0, 2 * math.pi), (21, 128), (False, True))
    V = 2.0 * g.states[..., 0] + np.sin(g.states[..., 1])
    tol = g.spacing[1] ** 2
    edge = np.array(
        [[1.0, 2 * math.pi], [1.0, 0.0], [-1.0, 2 * math.pi + 0.4], [-1.0, 0.4 - 4 * math.pi]]
    )
    grad = np.asarray(grid_ops.interpolate_gradient(g, V, edge))
    np.testing.assert_allclose(grad[:, 0], 2.0, atol=1e-4)
    np.testing.assert_allclose(grad[:, 1], [1.0, 1.0, math.cos(0.4), math.cos(0.4)], atol=tol)
    np.testing.assert_allclose(grad[0], grad[1], atol=1e-6)
    out = np.array([[1.0 + 1e-4, 0.0], [-1.0 - 1e-4, 1.0], [0.0, np.nan], [0.0, np.inf]])
    assert np.all(np.isnan(np.asarray(grid_ops.interpolate_gradient(g, V, out))))
    assert np.all(np.isnan(np.asarray(g.interpolate(V, out))))


@pytest.mark.parametrize("periodic", [(False, False), (False, True)])
def test_jitted_and_numpy_interpolation_and_gradient_agree(periodic):
    """One algorithm, two implementations: the solver's jnp interpolation and gradient against the
    shared float64 numpy ones (`hjreach.interp`, `Grid.gradient`), inside, on the faces and outside."""
    g = Grid((-1.0, 0.0), (1.0, 2 * math.pi), (17, 24), periodic)
    rng = np.random.default_rng(3)
    V = np.sin(3 * g.states[..., 0]) * np.cos(g.states[..., 1]) + 0.1 * rng.standard_normal(g.shape)
    pts = np.concatenate(
        [
            rng.uniform((-1.0, -7.0), (1.0, 13.0), (400, 2)),
            [[1.0, 2 * math.pi], [-1.0, 0.0], [1.0 + 1e-3, 0.0], [np.nan, 1.0]],
        ]
    )
    with jax.enable_x64(True):
        a = np.asarray(grid_ops.interpolate(g, jnp.asarray(V, jnp.float64), pts))
        ga = np.asarray(grid_ops.gradient(g, jnp.asarray(V, jnp.float64)))
    b = g.interpolate(V, pts)
    if not periodic[1]:
        b[~g.inside(pts)] = np.nan
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, equal_nan=True)
    np.testing.assert_allclose(ga, g.gradient(V), rtol=0, atol=1e-12)
