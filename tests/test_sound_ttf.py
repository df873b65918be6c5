"""Time-to-failure tables on the safe side (issue 10): the raw first crossing of V can be later than
the true time; `synth.margins.sound_time_to_failure` never is, at any node whose optimal path stays
on the grid (the quad tables' grid faces lie in the failure set).

Closed form: the double integrator x' = v, v' = u, |u| <= 1, driven as fast as possible into
{|x| <= 1/2}; from outside, accelerating toward it is optimal, so T = v sgn(x) + sqrt(v^2 + 2 (|x| - 1/2)).
"""

from __future__ import annotations

import numpy as np
import pytest

from hjreach.errors import ConfigError
from synth.margins import observed_order, sound_time_to_failure

HORIZON = 1.5
TIMES = np.linspace(0.0, HORIZON, 17)


def _exact(X: np.ndarray) -> np.ndarray:
    x, v = X[..., 0], X[..., 1]
    d = np.maximum(np.abs(x) - 0.5, 0.0)
    return np.where(np.abs(x) <= 0.5, 0.0, v * np.sign(x) + np.sqrt(v**2 + 2 * d))


def _on_grid(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Nodes whose optimal path (acceleration toward the target for T) keeps |v| <= 2, the grid's
    edge, and that fail clearly before the horizon."""
    x, v = X[..., 0], X[..., 1]
    return (np.abs(v - np.sign(x) * T) <= 2.0) & (T < HORIZON - 0.1)


@pytest.fixture(scope="module")
def solves():
    """41^2, 21^2, 11^2 on [-2, 2]^2, ENO2 + RK2 in float32 with extrapolated ghosts, as the quad
    reach tables are solved; the values at 17 output times and the raw T of the fine grid."""
    from dynamics.analytic import DoubleIntegrator
    from hjreach.grid import Grid
    from hjreach.solver import SolverSettings, solve

    model = DoubleIntegrator(u_max=1.0, control_mode="min")
    settings = SolverSettings(
        scheme="eno2", integrator="rk2", boundary="extrapolate_away", dtype="float32"
    )
    out = {}
    for n in (41, 21, 11):
        g = Grid((-2.0, -2.0), (2.0, 2.0), (n, n))
        l = (np.abs(g.states[..., 0]) - 0.5).astype(np.float32)
        sol = solve(model, g, l, TIMES, kind="brt", settings=settings, with_time_to_reach=True)
        out[n] = (g, np.asarray(sol.values, float), sol.time_to_reach)
    return out


def test_raw_crossing_is_late_and_the_sound_table_is_not(solves):
    g, V, raw = solves[41]
    exact = _exact(g.states)
    keep = _on_grid(g.states, exact)
    late = np.where(keep & np.isfinite(raw), raw - exact, -np.inf)
    assert late.max() > 1e-3  # the raw front lags at some node (measured: 2 ms at 48 nodes)
    order = observed_order(V[-1], solves[21][1][-1], solves[11][1][-1], level=0.0)
    T, e_max = sound_time_to_failure(
        g, V, solves[21][1], TIMES, f_bound=[2.0, 1.0], period=0.01, order=order
    )
    assert e_max > 0
    assert np.all(T[keep] <= exact[keep] + 1e-12)  # never late where the grid holds the path
    assert np.all(np.isin(T[np.isfinite(T)], TIMES))
    assert not np.any(np.isinf(T) & (exact < HORIZON))  # "never within the horizon" only if so
    # and useful: mostly within one output step and a bit of the true time
    mid = keep & (exact > 0.2)
    assert np.median(exact[mid] - T[mid]) < 2 * (TIMES[1] - TIMES[0])


def test_inputs_are_checked(solves):
    g, V, _ = solves[41]
    with pytest.raises(ConfigError, match="values"):
        sound_time_to_failure(g, V[1:], solves[21][1], TIMES)
    with pytest.raises(ConfigError, match="times"):
        sound_time_to_failure(g, V, solves[21][1], TIMES[::-1])
