"""Property tests of Theorem 4.1 on the closed-form double integrator (see test_rta_di.py).

Well-formed modules (TTF2D = {T <= 2Δ}, PhiSafer = {T > kΔ}, k in {2, 3}) under random periods
δ(AC), δ(SC) <= Δ, random Δ, random same-instant orders and adversarial ACs (the worst case a = +A
toward the wall, plus bang-bang, NaN, out-of-contract and raising ACs) never leave φ_safe along the
integrated trajectory, and every switch to SC happens with T(s) > Δ (φ_Inv in AC mode).

Ill-formed modules that P1a/P1b cannot see (hand-written predicates): a TTF2D designed for Δ_d run
with Δ >= 3Δ_d, and a TTF2D with only 1Δ look-ahead while the SC lags the DM, are driven from a
state chosen so the breach must happen; the test asserts the breach is found at the closed-form
time. With an artifact recording Δ_d, the Δ mismatch is refused at construction instead.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import test_rta_di as di
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_rta_semantics import Accel, FakeArtifact, State, di_plant

from hjreach.errors import WellFormednessError
from hjreach.rta import AC, SC, RTASystem, node, rta, simulate

BEHAVIOURS = ["toward", "away", "bang", "nan", "oob", "raise"]


def _module(delta, ac_period, sc_period, ttf2d, phi_safer, law):
    @node(period=ac_period, subscribes=[State], publishes=[Accel], init=0, name="AC")
    def ac(n, inputs):
        return n + 1, {"Accel": [law(inputs["State"])]}

    @node(period=sc_period, subscribes=[State], publishes=[Accel], name="SC")
    def sc(_, inputs):
        return None, {"Accel": [di.sc_command(inputs["State"][1])]}

    return rta("M", ac, sc, delta, phi_safer, ttf2d, phi_safe=di.phi_safe)


def _law(behaviour, rng):
    def law(s):
        if behaviour == "toward":
            return di.A
        u = rng.random()
        if behaviour == "away":
            return -di.A
        if behaviour == "bang":
            return di.A if u < 0.7 else -di.A
        if behaviour == "nan" and u < 0.1:
            return float("nan")
        if behaviour == "oob" and u < 0.1:
            return 1.5 * di.A
        if behaviour == "raise" and u < 0.05:
            raise RuntimeError("adversarial AC crashed")
        return di.A

    return law


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    delta_ms=st.integers(20, 200),
    ac_frac=st.floats(0.05, 1.0),
    sc_frac=st.floats(0.05, 1.0),
    k=st.sampled_from([2.0, 3.0]),
    behaviour=st.sampled_from(BEHAVIOURS),
    seed=st.integers(0, 2**31 - 1),
    random_order=st.booleans(),
    v0=st.floats(-3.0, 3.0),
    g0=st.floats(0.0, 8.0),
)
@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_well_formed_module_never_leaves_phi_safe(
    delta_ms, ac_frac, sc_frac, k, behaviour, seed, random_order, v0, g0
):
    delta = delta_ms / 1000
    ac_p = max(5, math.floor(ac_frac * delta_ms)) / 1000
    sc_p = max(5, math.floor(sc_frac * delta_ms)) / 1000
    rng = np.random.default_rng(seed)
    m = _module(
        delta, ac_p, sc_p, di.make_ttf2d(delta), di.make_phi_safer(delta, k), _law(behaviour, rng)
    )
    x0 = [di.P - v0 * abs(v0) / (2 * di.A) - g0, v0]
    tr = simulate(
        RTASystem([m]),
        4.0,
        plant=di_plant(x0, substep=2e-3),
        record_topics=False,
        rng=np.random.default_rng(seed + 1) if random_order else None,
    )
    assert not tr.violations, tr.format(("switch", "violation", "contained_fault"))
    for e in tr.switches():
        if e.data["to"] == SC:  # φ_Inv: AC mode => Reach(s, *, Δ) ⊆ φ_safe
            assert di.ttf(e.state) > delta - 1e-9, e
        else:
            assert di.ttf(e.state) > k * delta
    if behaviour == "toward" and g0 > 1.0:
        assert tr.switches(), "the adversary must have been in control at some point"


@settings(max_examples=25, deadline=None)
@given(
    design_ms=st.integers(20, 100),
    m=st.sampled_from([3, 4]),
    j=st.integers(1, 3),
    eps_frac=st.floats(0.05, 0.9),
    v0=st.floats(0.0, 2.0),
)
def test_ttf2d_for_smaller_delta_breach_is_found(design_ms, m, j, eps_frac, v0):
    d_design = design_ms / 1000
    delta = m * d_design
    eps = eps_frac * d_design
    T0 = 2 * d_design + eps + j * delta
    x0 = di.state_at_ttf(T0, v0)
    ttf2d, safer = di.make_ttf2d(d_design), di.make_phi_safer(d_design, 3.0)
    # with an artifact that records Δ_d the checker refuses the module outright
    mod = _module(delta, d_design, d_design, ttf2d, safer, _law("toward", None))
    with pytest.raises(WellFormednessError, match="artifact Δ"):
        rta(
            "M",
            mod.ac,
            mod.sc,
            delta,
            ttf2d,
            safer,
            artifact=FakeArtifact(
                delta=d_design, ac_period=d_design, sc_period=d_design, input_set=Accel.declared_set
            ),
        )
    t_star = j * delta + 2 * d_design + eps  # T hits 0 before the DM's next step at (j+1)Δ
    tr = simulate(
        RTASystem([mod]), t_star + 2 * delta, plant=di_plant(x0, substep=1e-3), record_topics=False
    )
    assert tr.violations, "the ill-formed module must be caught breaching φ_safe"
    v = tr.violations[0]
    assert v.data["where"] == "trajectory" and t_star - 1e-9 <= v.time <= t_star + 2e-3
    assert [e.data["to"] for e in tr.switches()][:1] == [AC] and not tr.of("contained_fault")


@settings(max_examples=25, deadline=None)
@given(delta_ms=st.integers(40, 200), sc_frac=st.floats(0.5, 0.99), v0=st.floats(0.0, 2.0))
def test_one_delta_lookahead_breach_is_found_when_sc_lags(delta_ms, sc_frac, v0):
    delta_ns, sc_ns = delta_ms * 10**6, max(1, math.floor(sc_frac * delta_ms)) * 10**6
    lags = {jj: (-((jj + 1) * delta_ns) % sc_ns) for jj in range(2, 8)}  # SC lag behind the DM
    j = max(lags, key=lags.get)
    assume(lags[j] >= 2 * 10**6)
    delta, sc_p, lag = delta_ns / 1e9, sc_ns / 1e9, lags[j] / 1e9
    eps = lag / 2
    x0 = di.state_at_ttf((j + 1) * delta + eps, v0)
    bad_ttf = lambda s: di.ttf(s) <= delta
    t_star = (j + 1) * delta + eps
    mod = _module(delta, delta, sc_p, bad_ttf, di.make_phi_safer(delta, 3.0), _law("toward", None))
    tr = simulate(
        RTASystem([mod]), t_star + delta, plant=di_plant(x0, substep=1e-3), record_topics=False
    )
    assert tr.violations and t_star - 1e-9 <= tr.violations[0].time <= t_star + 2e-3
    sw = [e for e in tr.switches() if e.data["to"] == SC]
    assert sw and sw[0].time_ns == (j + 1) * delta_ns
    # the same timing with the 2Δ look-ahead is safe
    good = _module(
        delta,
        delta,
        sc_p,
        di.make_ttf2d(delta),
        di.make_phi_safer(delta, 3.0),
        _law("toward", None),
    )
    tr = simulate(
        RTASystem([good]), t_star + delta, plant=di_plant(x0, substep=1e-3), record_topics=False
    )
    assert not tr.violations
