"""The hand-over attitude set (dynamics/attitude.py) and the tracking level taken over it.

The attitude loop per axis is linear (theta' = -d1 theta + omega, omega' = -d0 theta + n0 u); its
reachable set under |u| <= u_bar has a closed-form support function up to one integral. Checked here:
the closed-form DC gain, containment of every simulated contract-abiding trajectory, tightness against
the worst bang-bang sequence, and that the shipped hand-over level covers the worst sequence while the
old level (a box |theta| <= 10 deg, |omega| <= 1 rad/s) does not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynamics.attitude import _impulse_response, reachable_attitudes, support, worst_command, zoh

PARAMS = {"paper": (10.0, 10.0, 8.0), "rotorpy fit": (253.85, 255.69, 43.38)}
U = math.radians(10.0)


def simulate(n0, d0, d1, us, dt):
    """Exact zero-order-hold response of the attitude loop from rest: (theta, omega) after each step."""
    Ad, Bd = zoh(n0, d0, d1, dt)
    z, out = np.zeros(2), []
    for u in us:
        z = Ad @ z + Bd * u
        out.append(z.copy())
    return np.asarray(out)


@pytest.mark.parametrize("name", PARAMS)
def test_theta_bound_is_the_dc_gain_when_the_loop_is_overdamped(name):
    n0, d0, d1 = PARAMS[name]
    assert d1**2 > 4 * d0  # both fits are overdamped: the theta impulse response keeps its sign
    aset = reachable_attitudes(n0, d0, d1, U)
    assert aset.theta_max == pytest.approx(U * n0 / d0, rel=2e-3)
    assert aset.theta_max >= U * n0 / d0  # an outer bound


@pytest.mark.slow  # simulation loops: kept out of the fast subset
@pytest.mark.parametrize("name", PARAMS)
def test_every_contract_abiding_trajectory_stays_inside(name):
    n0, d0, d1 = PARAMS[name]
    aset = reachable_attitudes(n0, d0, d1, U)
    rng = np.random.default_rng(0)
    dt = 0.002
    for _ in range(20):
        # random bang-bang / uniform commands with random switching times, 3 s
        k = rng.integers(1, 60)
        us = np.repeat(rng.choice([-U, U], size=1500 // k + 1), k)[:1500]
        if rng.random() < 0.5:
            us = rng.uniform(-U, U, size=1500)
        z = simulate(n0, d0, d1, us, dt)
        assert aset.contains(z, tol=1e-12).all()


@pytest.mark.slow  # simulation loops: kept out of the fast subset
@pytest.mark.parametrize("name", PARAMS)
def test_the_polygon_is_tight_against_the_worst_sequence(name):
    n0, d0, d1 = PARAMS[name]
    aset = reachable_attitudes(n0, d0, d1, U)
    dt = 0.001
    for ang in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        ell = np.array([math.cos(ang), math.sin(ang) * aset.omega_max / aset.theta_max])
        ell /= np.linalg.norm(ell)
        us = worst_command(n0, d0, d1, U, ell, dt, horizon=8.0 / min(d0 / d1, d1))
        z = simulate(n0, d0, d1, us, dt)[-1]
        h = float(support(n0, d0, d1, U, ell[None, :])[0])
        assert ell @ z <= h
        assert ell @ z >= 0.98 * h  # the worst held sequence gets within 2 % of the bound


def test_support_quadrature_has_converged():
    n0, d0, d1 = PARAMS["rotorpy fit"]
    ts1, g1 = _impulse_response(n0, d0, d1, steps=40_000)
    ts2, g2 = _impulse_response(n0, d0, d1, steps=80_000)
    for ell in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.6, -0.8])):
        a = np.trapezoid(np.abs(ell @ g1.T), ts1)
        b = np.trapezoid(np.abs(ell @ g2.T), ts2)
        assert abs(a - b) / b < 1e-6


def test_unstable_loop_is_refused():
    from hjreach.errors import ConfigError

    with pytest.raises(ConfigError, match="not stable"):
        reachable_attitudes(10.0, -1.0, 8.0, U)


@pytest.mark.slow  # simulation loops: kept out of the fast subset
def test_shipped_handover_level_covers_the_worst_sequence_and_the_old_box_does_not():
    from hjreach.resources import data_file
    from hjreach.rta import load_artifact
    from synth.quad10d.config import handover_set
    from synth.quad10d.tracking import handover_level

    art = load_artifact(data_file("quad10d_default.h5"))
    p = art.params
    t = art.tables["tracking_value_xy"]
    values = np.asarray(t.values, float)
    c = float(art.scalars["handover_level_xy"])
    assert c == pytest.approx(handover_level(t.grid, values, handover_set(p))[0], rel=1e-9)
    # the worst contract-abiding sequence per direction, simulated on the model from rest
    n0, d0, d1 = p["n0"], p["d0"], p["d1"]
    u = math.radians(p["ac_theta_max_deg"])
    aset = handover_set(p)
    worst = 0.0
    for ang in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        ell = np.array([math.cos(ang), math.sin(ang) * aset.omega_max / aset.theta_max])
        ell /= np.linalg.norm(ell)
        us = worst_command(n0, d0, d1, u, ell, 0.01, horizon=6.0)
        z = simulate(n0, d0, d1, us, 0.01)
        v = t.grid.interpolate(values, np.c_[np.zeros((len(z), 2)), z])
        worst = max(worst, float(np.max(v)))
    assert worst <= c
    # the old level: the box |theta| <= ac_theta_max, |omega| <= 1 rad/s (dense sample of it)
    th = np.linspace(-u, u, 81)
    om = np.linspace(-1.0, 1.0, 81)
    TH, OM = np.meshgrid(th, om, indexing="ij")
    box = t.grid.interpolate(values, np.c_[np.zeros((TH.size, 2)), TH.ravel(), OM.ravel()])
    assert worst > float(np.max(box))


def test_handover_level_is_the_interpolants_max_over_the_polygon():
    """On random tables: c is at least every sampled value inside the polygon (an upper bound) and
    within the sampling resolution of the densest sample (exact, not a cell-corner bound)."""
    from hjreach.grid import Grid
    from synth.quad10d.tracking import handover_level

    aset = reachable_attitudes(*PARAMS["paper"], U)
    g = Grid((-1.0, -1.0, -0.45, -3.5), (1.0, 1.0, 0.45, 3.5), (5, 5, 13, 17))
    TH, OM = np.meshgrid(
        np.linspace(-aset.theta_max, aset.theta_max, 301),
        np.linspace(-aset.omega_max, aset.omega_max, 301),
        indexing="ij",
    )
    Z = np.stack([TH.ravel(), OM.ravel()], axis=1)
    Z = np.concatenate([Z[aset.contains(Z)], aset.vertices])
    pts = np.c_[np.zeros((len(Z), 2)), Z]
    rng = np.random.default_rng(3)
    for _ in range(5):
        values = rng.normal(size=g.shape)
        c, (th, om) = handover_level(g, values, aset)
        dense = float(np.max(g.interpolate(values, pts)))
        assert c >= dense - 1e-12
        assert c <= dense + 0.05  # the sample's spacing; a corner bound overshoots by far more
        assert aset.contains(np.array([th, om]), tol=1e-9)
        at = float(g.interpolate(values, np.array([[0.0, 0.0, th, om]]))[0])
        assert at == pytest.approx(c, abs=1e-9)


def test_model_error_box_grows_the_polygon_by_exactly_that_box():
    n0, d0, d1 = PARAMS["rotorpy fit"]
    e = (math.radians(1.5), d1 * math.radians(1.5))
    bare, grown = reachable_attitudes(n0, d0, d1, U), reachable_attitudes(n0, d0, d1, U, error=e)
    assert grown.theta_max == pytest.approx(bare.theta_max + e[0], rel=1e-6)
    corners = np.array([[s0 * e[0], s1 * e[1]] for s0 in (-1, 1) for s1 in (-1, 1)])
    shifted = (bare.vertices[:, None, :] + corners[None]).reshape(-1, 2)
    assert grown.contains(shifted, tol=1e-9).all()  # the Minkowski sum is inside
    # and nothing more: each grown face is touched by a shifted vertex (the support is exact)
    gap = grown.offsets - np.max(shifted @ grown.normals.T, axis=0)
    assert np.max(gap) <= 1e-3 * np.max(grown.offsets)
    with pytest.raises(Exception, match="error"):
        reachable_attitudes(n0, d0, d1, U, error=(-0.1, 0.0))
