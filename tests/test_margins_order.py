"""Margins from the observed convergence order: a minimum-time problem where the
order-1 assumption of the per-node bound leaves false-safe nodes, and the Richardson bound for the
order measured from three resolutions leaves none."""

from __future__ import annotations

import numpy as np
import pytest

from hjreach.errors import ConfigError
from synth.margins import node_error_bound, observed_order, richardson_factor

TAU0, HORIZON, CLIP = 0.5, 1.0, 0.1


def _min_time(X: np.ndarray) -> np.ndarray:
    from dynamics.analytic import double_integrator_min_time

    return double_integrator_min_time(X[..., 0], X[..., 1])


def _true_value(X: np.ndarray) -> np.ndarray:
    """Exact V_T for l = max(T_min - tau0, -clip), control steering to the target {T_min <= tau0}:
    along any path T_min falls at rate <= 1 (rate 1 on the optimal one), and max(., -clip) is
    monotone, so V_T = max(max(T_min - T, 0) - tau0, -clip)."""
    return np.maximum(np.maximum(_min_time(X) - HORIZON, 0.0) - TAU0, -CLIP)


@pytest.fixture(scope="module")
def three_solves():
    """The double integrator x' = v, v' = u, |u| <= 1, BRT of the target over T = 1 s at 61^2,
    121^2 and 241^2 nodes on [-2, 2]^2 (eno2 + rk2, as the quad pipeline solves)."""
    from dynamics.analytic import DoubleIntegrator
    from hjreach.grid import Grid
    from hjreach.solver import SolverSettings, solve

    out = {}
    for n in (61, 121, 241):
        g = Grid((-2.0, -2.0), (2.0, 2.0), (n, n))
        l = np.maximum(_min_time(g.states) - TAU0, -CLIP)
        s = solve(
            DoubleIntegrator(),
            g,
            l.astype(np.float32),
            [0.0, HORIZON],
            kind="brt",
            settings=SolverSettings(scheme="eno2", integrator="rk2"),
        )
        out[n] = (g, np.asarray(s.final, float))
    return out


def test_order_one_bound_leaves_false_safe_nodes_and_the_observed_order_bound_none(three_solves):
    (g, v), (_, vh), (_, vq) = three_solves[241], three_solves[121], three_solves[61]
    vt = _true_value(g.states)
    before = node_error_bound(g, v, coarse=vh)  # today's: the gap taken as the fine table's error
    false_before = int(np.sum((vt <= 0) & (v - before.total > 0)))
    assert false_before > 50, false_before  # measured 438

    order = observed_order(v, vh, vq, table="min-time")
    # the switching curve's kink: well below first order, above the refusal threshold
    assert 0.3 <= order.observed < 0.8, order
    assert order.factor == pytest.approx(richardson_factor(order.used)) and order.factor > 2.5
    after = node_error_bound(g, v, coarse=vh, order=order)
    assert np.all(after.parts["discretization"] >= before.parts["discretization"])
    false_after = int(np.sum((vt <= 0) & (v - after.total > 0)))
    assert false_after == 0
    # near the level the bound holds node by node: the shipped V - e is below the true value
    band = np.abs(vt) <= 0.3
    assert float(np.max((v - after.total - vt)[band])) <= 0.0
    assert float(np.max((v - before.total - vt)[band])) > 0.05
    assert "ESTIMATED order" in order.describe() and "not a proof" in order.describe()


def test_richardson_factor_is_one_at_first_order_and_grows_below():
    assert richardson_factor(1.0) == pytest.approx(1.0)
    assert richardson_factor(0.5) == pytest.approx(1 / (np.sqrt(2) - 1))
    assert richardson_factor(2.0) == pytest.approx(1 / 3)
    with pytest.raises(ConfigError, match="order"):
        richardson_factor(0.0)


def test_a_table_that_does_not_converge_is_refused_naming_it():
    rng = np.random.default_rng(0)
    fine = rng.normal(size=(9, 9))
    half = fine[::2, ::2] + 0.5 * rng.choice([-1, 1], size=(5, 5))  # gap 0.5
    quarter = half[::2, ::2] + 0.1  # gap 0.1: the gaps grow as the grid is refined
    with pytest.raises(ConfigError, match="v_kdelta_planar.*refused.*order"):
        observed_order(fine, half, quarter, level=0.0, band=10.0, table="v_kdelta_planar")


def test_a_smooth_problem_shows_its_order():
    """V = x^2 + y with errors C h^p planted at three nested resolutions: the estimate finds p."""
    for p in (0.5, 1.0, 1.5):
        vals = []
        for n in (33, 17, 9):
            x = np.linspace(-1, 1, n)
            X, Y = np.meshgrid(x, x, indexing="ij")
            h = 2 / (n - 1)
            vals.append(X**2 + Y + 0.3 * h**p * np.cos(3 * X))
        est = observed_order(*vals, level=0.0, band=0.5, boundary_layers=0, max_order=2.0)
        assert est.observed == pytest.approx(p, abs=0.05)
    capped = observed_order(*vals, level=0.0, band=0.5, boundary_layers=0)
    assert capped.used == 1.0 and capped.observed > 1.4


def test_nesting_is_required():
    with pytest.raises(ConfigError, match="divisible by 4"):
        observed_order(np.zeros((11, 11)), np.zeros((6, 6)), np.zeros((3, 3)), table="t")
