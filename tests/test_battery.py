"""Battery (SOTER §5.2): the discharge model, cost*, the landing OCP against closed forms, P3."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dynamics.battery import BatteryQuad
from hjreach.errors import ConfigError
from synth import battery as bat

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "artifacts" / "battery_default.h5"
DELTA = 0.1


@pytest.fixture(scope="module")
def sol() -> bat.BatterySolution:
    return bat.solve(delta=DELTA, resolution="coarse", params={"solve_hj": 0})


def _artifact(sol, **overrides):
    params = bat.resolve_params({"solve_hj": 0, **overrides})
    return bat.to_artifact(
        sol, params, resolution="coarse", ac_period=0.01, sc_period=0.01, command="test"
    )


# ------------------------------------------------------------------------------- the model


def test_hover_power_is_momentum_theory():
    q = BatteryQuad()
    A = 4 * math.pi * 0.127**2
    ideal = (1.0 * 9.81) ** 1.5 / math.sqrt(2 * 1.225 * A)
    assert q.disk_area == pytest.approx(A)
    assert float(q.power(q.weight)) == pytest.approx(ideal / 0.5 + 5.0, rel=1e-12)
    # power grows like thrust^1.5 (minus the constant avionics draw)
    p1, p2 = float(q.power(4.0)) - 5.0, float(q.power(16.0)) - 5.0
    assert p2 / p1 == pytest.approx(8.0, rel=1e-12)
    # hover endurance of this class of vehicle: ~22 min on 33.3 Wh
    assert q.energy / float(q.power(q.weight)) / 60 == pytest.approx(21.67, abs=0.05)
    # descent uses the hover expression (conservative), climb costs more
    assert float(q.power(q.weight, -1.0)) == float(q.power(q.weight))
    assert float(q.power(q.weight, 2.0)) > float(q.power(q.weight))


def test_cost_star_matches_closed_form():
    q = BatteryQuad()
    T, V = 2 * 9.81, 3.0
    vh2 = T / (2 * 1.225 * q.disk_area)
    p_max = T * (V / 2 + math.sqrt(V * V / 4 + vh2)) / 0.5 + 5.0
    assert bat.cost_star(q, DELTA) == pytest.approx(p_max * 2 * DELTA / (33.3 * 3600), rel=1e-12)
    # and it is the maximum of cost(u, 2Δ) over the AC's inputs (a dense grid of thrust x climb rate)
    Ts, Vs = np.meshgrid(np.linspace(0, q.max_thrust, 201), np.linspace(-2, q.max_climb_rate, 101))
    assert np.max(q.cost(Ts, 2 * DELTA, Vs)) == pytest.approx(bat.cost_star(q, DELTA), rel=1e-12)


@pytest.mark.parametrize("h", [0.08, 1.0, 6.0])
def test_landing_ocp_matches_constant_rate_descent(h):
    """The OCP's worst landing is the slowest admissible one flown at constant rate (closed form:
    ramp at thrust m(g-a) to the minimum descent rate, then hover thrust for h/V - V/(2a) s)."""
    q = BatteryQuad()
    V, a = q.min_descent_rate, q.landing_accel
    if h >= V * V / (2 * a):
        t_ramp, t_total = V / a, h / V + V / (2 * a)
    else:
        t_ramp = t_total = math.sqrt(2 * h / a)
    closed = (
        float(q.power(q.mass * (q.g - a))) * t_ramp + float(q.power(q.weight)) * (t_total - t_ramp)
    ) / q.energy
    assert float(q.constant_rate_landing_charge(h)) == pytest.approx(closed, rel=1e-12)
    res = bat.landing_ocp(q, h, 120)
    assert res.charge == pytest.approx(closed, rel=2e-3)
    assert res.duration == pytest.approx(t_total, rel=5e-3)
    assert res.charge <= float(q.landing_charge_upper_bound(h))
    # the independent time-stepping simulation of that landing agrees too
    assert bat._nominal_landing_charge(q, h) == pytest.approx(closed, rel=1e-3)


def test_slower_minimum_descent_costs_more():
    fast = BatteryQuad(min_descent_rate=1.0, touchdown_speed=1.0)
    slow = BatteryQuad(min_descent_rate=0.5)
    e_fast, e_slow = bat.landing_ocp(fast, 6.0, 80).charge, bat.landing_ocp(slow, 6.0, 80).charge
    # ≈ proportional to the landing time h/V + V/(2a)
    assert e_slow / e_fast == pytest.approx((12 + 0.25) / (6 + 0.5), rel=0.03)


def test_upper_bound_is_the_chord_and_brackets_t_max(sol):
    q = sol.model
    lo, hi = 0.7 * q.weight, 1.3 * q.weight
    chord = 0.5 * (float(q.power(lo)) + float(q.power(hi)))
    assert float(q.landing_charge_upper_bound(6.0)) == pytest.approx(
        chord * 12.25 / q.energy, rel=1e-12
    )
    hs = np.maximum(sol.altitudes, 0)
    assert np.all(sol.t_max >= q.constant_rate_landing_charge(hs) - 1e-15)
    assert np.all(sol.t_max <= q.landing_charge_upper_bound(hs) + 1e-15)
    assert np.all(np.diff(sol.t_max[1:]) > 0)  # more altitude, more charge


# ------------------------------------------------------------------------------- the artifact


def test_runtime_sets_follow_the_rule(sol):
    from hjreach.rta.lookup import LoadedArtifact

    la = LoadedArtifact(_artifact(sol))
    cs, tmax = sol.cost_star, sol.t_max_top
    eps = la.tables["phi_safe"].margin
    # TTF2D ⇔ b - cost* < T_max(h_max), at any altitude
    for h in (0.0, 3.0, 6.0):
        assert la.ttf2d([cs + tmax - 1e-5, h]) and not la.ttf2d([cs + tmax + 1e-5, h])
    assert la.phi_safer([0.86, 2.0]) and not la.phi_safer([0.84, 2.0])
    # φ_safe = {b ≥ T_max(h)} (up to the margin)
    for h, t in zip(sol.altitudes[1:], sol.t_max[1:]):
        assert la.phi_safe([t + eps + 1e-6, h]) and not la.phi_safe([t - 1e-6, h])
    # above h_max and off the charge axis nothing is claimed safe
    assert (
        not la.phi_safe([0.5, 6.5])
        and not la.phi_safe([1.2, 1.0])
        and la.ttf2d([float("nan"), 1.0])
    )
    # altitude-dependent TTF2D (beyond the paper) is smaller than the paper's rule near the ground
    assert la.holds("ttf2d_altitude", [cs + tmax - 1e-4, 6.0]) and not la.holds(
        "ttf2d_altitude", [cs + tmax - 1e-4, 0.5]
    )


def test_check_passes_and_p3_fails_on_a_violating_parameter_set(sol):
    results = {r.name: r for r in bat.check(_artifact(sol), ac_period=0.01, sc_period=0.01)}
    assert all(r.passed for r in results.values()), [
        r.line() for r in results.values() if not r.passed
    ]
    # φ_safer at 0.5% charge: 0.005 - cost* < T_max(6 m) ≈ 0.0094, so P3 (and nestedness) fail
    bad = {r.name: r for r in bat.check(_artifact(sol, safer_level=0.005))}
    assert not bad["P3: safer_level - cost* > T_max(h_max)"].passed
    assert not bad["nested φ_safer ⊂ ¬TTF2D ⊂ φ_safe"].passed
    # a T_max that undercuts the simulated slowest landing is caught
    import dataclasses

    low = dataclasses.replace(
        _artifact(sol), scalars={**_artifact(sol).scalars, "T_max": 0.5 * sol.t_max_top}
    )
    assert not {r.name: r for r in bat.check(low)}[
        "T_max(h_max) ≥ simulated slowest landing, ≤ closed-form bound"
    ].passed


def test_p3_fails_for_a_vehicle_that_cannot_land_from_h_max():
    """A tiny battery (2 Wh) and a 300 m ceiling: landing needs more than 85% of the pack."""
    q = bat.model_of(bat.resolve_params({"capacity_wh": 2.0}))
    need = float(q.constant_rate_landing_charge(300.0))
    assert need > 0.85
    assert 0.85 - bat.cost_star(q, DELTA) - need < 0


def test_hj_reserve_converges_to_the_quasi_steady_closed_form():
    """The HJ reserve (hjreach.solver.solvers, reach-avoid on (b, h)) against P(mg)·h/(E·V_min): the
    slowest descent is the adversary's choice; the error shrinks with the altitude spacing."""
    q = BatteryQuad()
    drain = float(q.power(q.weight)) / q.energy
    errors = []
    for nh in (13, 25):
        bs, hs, V, info = bat.hj_reserve(q, 6.0, 161, nh)
        assert info["status"] == "ok"
        res = bat.reserve_from_value(bs, V)
        inside = (hs >= 0.5) & (hs <= 5.0)
        errors.append(float(np.max(np.abs(res[inside] - drain * hs[inside] / q.min_descent_rate))))
    assert errors[1] < 0.7 * errors[0]
    assert errors[1] < 0.02 * drain * 6.0 / q.min_descent_rate  # within 2% of the reserve at 6 m


def test_shipped_artifact_is_well_formed():
    from hjreach.artifact import read_artifact

    art = read_artifact(SHIPPED)
    assert art.model == "battery" and art.delta == DELTA
    assert all(r.passed for r in bat.check(art, ac_period=0.01, sc_period=0.01))
    assert {k: art.params[k] for k in bat.DEFAULT_PARAMS} == {**bat.DEFAULT_PARAMS}
    assert art.scalars["cost_star"] == pytest.approx(bat.cost_star(BatteryQuad(), DELTA), rel=1e-12)
    assert SHIPPED.stat().st_size < 2 * 2**20
    assert "reserve by altitude" in bat.summary(art)


def test_artifact_reads_back_identically(sol, tmp_path):
    from hjreach.artifact import read_artifact, write_artifact

    art = _artifact(sol)
    back = read_artifact(write_artifact(tmp_path / "b.h5", art))
    assert back.same_content(art)
    for name, t in art.tables.items():
        assert (
            np.array_equal(back.tables[name].values, t.values)
            and back.tables[name].checksum == t.checksum
        )


def test_resynthesis_matches_the_shipped_artifact(sol):
    """The shipped coarse artifact's DM tables and scalars are what the pipeline makes (the HJ
    comparison table is skipped here: it is not read by the DM, and the fixture does not solve it)."""
    from hjreach.artifact import read_artifact

    ship = read_artifact(SHIPPED)
    fresh = _artifact(sol)
    for name, t in fresh.tables.items():
        s = ship.tables[name]
        assert (
            s.grid == t.grid and s.sets == t.sets and s.margin == pytest.approx(t.margin, rel=1e-9)
        ), name
        np.testing.assert_allclose(s.values, t.values, rtol=0, atol=1e-7, err_msg=name)
    for k, v in fresh.scalars.items():
        assert ship.scalars[k] == pytest.approx(v, rel=1e-9), k
    assert {k: v for k, v in ship.params.items() if k != "solve_hj"} == {
        k: v for k, v in fresh.params.items() if k != "solve_hj"
    }


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="valid parameters: .*capacity_wh"):
        bat.synthesize(delta=0.1, out=tmp_path / "b.h5", params={"capacity": 3.0}, progress=False)
    with pytest.raises(ConfigError, match="delta"):
        bat.synthesize(delta=0.0, out=tmp_path / "b.h5", progress=False)
    with pytest.raises(ConfigError, match="ac-period"):
        bat.synthesize(delta=0.1, out=tmp_path / "b.h5", ac_period=0.2, progress=False)
    with pytest.raises(ConfigError, match="safer_level"):
        bat.resolve_params({"safer_level": 1.5})
    with pytest.raises(ConfigError, match="min_descent_rate"):
        bat.resolve_params({"min_descent_rate": 3.0})
