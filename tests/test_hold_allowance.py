"""The command-hold allowance of the TEB covers the level set the tracker is held to.

TEB^2 = l + (f + 1) h, and h bounds V's rise over one held command from any state of
{V <= l + (f + 1) h}: the slopes behind h must be taken over that set (`tracking.least_hold`),
not over a set sized from a first estimate of h. Checked on the coarse preset's vertical table,
where the first-estimate rule left the TEB 0.585 m against the 0.94 m its own level set needs.
"""

from __future__ import annotations

import numpy as np
import pytest

from hjreach.errors import SolverError
from synth.quad10d import tracking as qt
from synth.quad10d.config import make_config, models, smooth_level, teb_from_level


@pytest.fixture(scope="module")
def vertical():
    """(model, grid, V, c_z, config) of the coarse preset's vertical tracking game."""
    cfg = make_config(delta=0.1, resolution="coarse", params=None, ac_period=0.01, sc_period=0.01)
    p = cfg.p
    ref_z = models(p)[1]
    g = qt.tracking_grid(p, cfg.preset["track_z"])
    sol = qt._max_cost(ref_z, g, p, cfg.preset["track_scheme"]["z"], False)
    assert sol.converged
    v = np.asarray(sol.final, float)
    c_z = max(float(g.interpolate(v, np.zeros((1, 2)))[0]), 0.0)
    return ref_z, g, v, c_z, cfg


def _level(cfg, c, h):
    f = cfg.p["teb_hold_factor"]
    return smooth_level(c, cfg.p["smooth_teb_z"], h, f) + (f + 1) * h


def test_shipped_hold_covers_its_own_level_set(vertical):
    """The allowance the synthesis ships bounds the rise over the whole set its TEB claims."""
    model, g, v, c, cfg = vertical
    f = cfg.p["teb_hold_factor"]
    l, h = qt._smooth_and_hold(model, g, v, c, cfg.p["smooth_teb_z"], f, cfg.sc_period)
    assert qt.hold_allowance(model, g, v, l + (f + 1) * h, cfg.sc_period) <= h
    # the set it covers is larger than a first estimate's: the first estimate alone is too small
    first = qt.hold_allowance(model, g, v, _level(cfg, c, 0.0), cfg.sc_period)
    assert first < h
    assert teb_from_level(l, h, f) > teb_from_level(smooth_level(c, 0.0, first, f), first, f)


def test_no_smaller_allowance_covers_its_level_set(vertical):
    """least_hold is the least post-fixed point: every smaller h is exceeded over its own set."""
    model, g, v, c, cfg = vertical
    f = cfg.p["teb_hold_factor"]
    _, h = qt._smooth_and_hold(model, g, v, c, cfg.p["smooth_teb_z"], f, cfg.sc_period)
    for frac in (0.0, 0.25, 0.5, 0.9, 0.999):
        hs = frac * h
        assert qt.hold_allowance(model, g, v, _level(cfg, c, hs), cfg.sc_period) > hs, frac


def test_allowance_grows_with_the_set_and_the_hold(vertical):
    model, g, v, _c, cfg = vertical
    levels = np.linspace(0.01, 1.0, 8)
    a = [qt.hold_allowance(model, g, v, lv, cfg.sc_period) for lv in levels]
    assert np.all(np.diff(a) >= 0) and a[-1] > a[0]
    assert qt.hold_allowance(model, g, v, 0.3, 2 * cfg.sc_period) == pytest.approx(
        2 * qt.hold_allowance(model, g, v, 0.3, cfg.sc_period)
    )


def test_a_hold_whose_level_set_reaches_the_table_top_is_refused(vertical):
    """A hold so long that the tracker's level set reaches the capped cost has no bound: an error
    naming the tracking ranges, not a TEB computed from the cap."""
    model, g, v, c, cfg = vertical
    f = cfg.p["teb_hold_factor"]
    with pytest.raises(SolverError, match="track_"):
        qt.least_hold(model, g, v, lambda h: c, f, 2.0)


# ------------------------------------------------------------- x/y: the attitudes the plant can have


def test_attitude_nodes_hold_every_cell_an_attitude_of_the_polygon_can_be_in():
    """Every attitude inside the tracked polygon lies in a (theta, omega) cell whose four corners
    are in the mask; the mask leaves out nodes whose cells all miss the polygon."""
    from synth.quad10d.config import DEFAULT_PARAMS, tracked_attitudes

    cfg = make_config(delta=0.1, resolution="coarse", params=None, ac_period=0.01, sc_period=0.01)
    p = cfg.p
    g = qt.tracking_grid(p, cfg.preset["track_xy"])
    aset = tracked_attitudes(dict(DEFAULT_PARAMS))
    mask = qt.attitude_nodes(g, aset)[0, 0]
    th, om = g.coordinates[2], g.coordinates[3]
    rng = np.random.default_rng(0)
    z = rng.uniform([-aset.theta_max, -aset.omega_max], [aset.theta_max, aset.omega_max], (4000, 2))
    z = z[aset.contains(z)]
    assert len(z) > 400
    i = np.clip(np.searchsorted(th, z[:, 0]) - 1, 0, len(th) - 2)
    j = np.clip(np.searchsorted(om, z[:, 1]) - 1, 0, len(om) - 2)
    for di in (0, 1):
        for dj in (0, 1):
            assert mask[i + di, j + dj].all()
    assert not mask.all()  # the grid's attitude corners are beyond what the plant can have
    assert not mask[0, 0] and not mask[-1, -1]


def test_attitude_polygon_wider_than_the_tracking_grid_is_refused():
    from hjreach.errors import ConfigError
    from synth.quad10d.config import DEFAULT_PARAMS, tracked_attitudes

    g = qt._track_grid((9, 9, 9, 11), (1.0, 1.0, 0.2, 3.5))  # |theta| <= 0.2 rad < 20 deg
    with pytest.raises(ConfigError, match="track_theta_range"):
        qt.attitude_nodes(g, tracked_attitudes(dict(DEFAULT_PARAMS)))


def test_a_tracking_grid_narrower_than_the_tracked_attitudes_is_refused_before_solving():
    from hjreach.errors import ConfigError

    with pytest.raises(ConfigError, match="track_theta_range"):
        make_config(
            delta=0.1,
            resolution="coarse",
            params={"track_theta_range": 0.3},  # above the AC's 10 deg, below the tracker's 20
            ac_period=0.01,
            sc_period=0.01,
        )
    with pytest.raises(ConfigError, match="track_omega_range"):
        make_config(
            delta=0.1,
            resolution="coarse",
            params={"track_omega_range": 2.0},
            ac_period=0.01,
            sc_period=0.01,
        )


# ---------------------------------------------------------- the slope bound of the hold allowance
@pytest.mark.parametrize("shape", [(9, 7), (7, 6, 5)])
def test_cell_slope_bound_covers_the_interpolants_slope_in_the_level_set(shape):
    """`_cell_slope_bound` is at least |dV/dx_i| of the multilinear interpolant at every sampled
    point of {V <= level} in the cells that meet it, and at most the largest secant over the
    grown set (the rule before it): it leaves out only what the level rules out."""
    from scipy.ndimage import binary_dilation

    from hjreach.grid import Grid

    rng = np.random.default_rng(len(shape))
    g = Grid((0.0,) * len(shape), tuple(float(n - 1) for n in shape), shape)
    v = rng.gamma(1.0, 1.0, size=shape) ** 2  # rough, with steep rings around low nodes
    level = float(np.quantile(v, 0.3))
    cells = tuple(n - 1 for n in shape)
    meets = np.minimum.reduce([qt._corner(v, c) for c in qt._offsets(v.ndim)]) <= level
    none = np.zeros(cells, bool)
    pts = rng.uniform(0.0, 1.0, size=(200_000, len(shape))) * (np.array(shape) - 1)
    vals = np.asarray(g.interpolate(v, pts), float)
    for axis in range(len(shape)):
        d = np.abs(np.diff(v, axis=axis))
        bound = qt._cell_slope_bound(v, d, axis, meets, none, level)
        # the interpolant is linear along the axis inside a cell: a central difference is exact
        frac = pts[:, axis] - np.floor(pts[:, axis])
        ok = (vals <= level) & (frac > 1e-3) & (frac < 1 - 1e-3)
        e = np.zeros(len(shape))
        e[axis] = 5e-4
        slope = np.abs(np.asarray(g.interpolate(v, pts[ok] + e) - g.interpolate(v, pts[ok] - e)))
        slope /= 2 * e[axis]
        assert slope.max() <= bound * (1 + 1e-9), (axis, slope.max(), bound)
        assert bound >= 0.9 * slope.max()  # and not loose on a dense sample
        grown = binary_dilation(v <= level, np.ones((3,) * v.ndim, bool))
        assert bound <= qt.edge_max(d, grown, axis)
