"""Analytic models and the quadrotor tracking models: shapes, roles, and the Hamiltonian against brute force."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from dynamics.analytic import Air3D, DoubleIntegrator, DubinsCar, double_integrator_min_time
from dynamics.quad10d import (
    PlannerTrackingX,
    PlannerTrackingZ,
    ReferenceTrackingX,
    ReferenceTrackingZ,
)
from dynamics.workspace import PlanarWorkspace, VerticalWorkspace

MODELS = [
    DoubleIntegrator(u_max=2.0, d_max=0.3),
    DubinsCar(speed=1.5, turn_rate=0.8, d_max=0.1),
    Air3D(),
    PlannerTrackingX(),
    PlannerTrackingZ(),
    ReferenceTrackingX(),
    ReferenceTrackingZ(),
    PlanarWorkspace(),
    VerticalWorkspace(),
]


def _corners(box):
    return [np.array(c) for c in itertools.product(*zip(box.lo, box.hi))]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_hamiltonian_matches_brute_force_over_input_vertices(model):
    n = len(model.axes)
    model.check(n)
    rng = np.random.default_rng(0)
    opt = {"min": min, "max": max}
    for _ in range(20):
        x = rng.uniform(-1, 1, n).astype(np.float32)
        if isinstance(model, (ReferenceTrackingX, PlannerTrackingX)):
            x[2] *= 0.3  # pitch within the model's range
        p = rng.normal(size=n).astype(np.float32)
        f = np.asarray(model.drift(jnp.asarray(x)))
        G = np.asarray(model.control_matrix(jnp.asarray(x)))
        D = np.asarray(model.disturbance_matrix(jnp.asarray(x)))
        best_u = opt[model.control_mode](p @ G @ u for u in _corners(model.control_set))
        best_d = opt[model.disturbance_mode](p @ D @ d for d in _corners(model.disturbance_set))
        expect = p @ f + best_u + best_d
        assert float(model.hamiltonian(jnp.asarray(x), jnp.asarray(p))) == pytest.approx(
            expect, rel=1e-4, abs=1e-4
        )
        u = np.asarray(model.optimal_control(jnp.asarray(x), jnp.asarray(p)))
        assert float(p @ G @ u) == pytest.approx(best_u, rel=1e-4, abs=1e-5)


def test_models_are_hashable_and_overridable():
    a, b = ReferenceTrackingX(a_ref_max=0.25), ReferenceTrackingX(a_ref_max=0.25)
    assert a == b and hash(a) == hash(b) and a != ReferenceTrackingX()
    assert a.disturbance_set.hi[0] == 0.25
    assert Air3D().control_mode == "max" and Air3D().disturbance_mode == "min"


def test_double_integrator_min_time_closed_form_matches_bang_bang_simulation():
    rng = np.random.default_rng(1)
    for _ in range(30):
        x0, v0 = rng.uniform(-2, 2, 2)
        T = float(double_integrator_min_time(x0, v0, 1.0))
        # bang-bang with one switch on the curve x = -v|v|/2: simulate and land at the origin at T
        s = 1.0 if x0 + v0 * abs(v0) / 2 > 0 else -1.0
        x, v, dt = x0, v0, 1e-4
        t = 0.0
        while t < T - 1e-9:
            on_curve = s * (x + v * abs(v) / 2) <= 0
            u = s if on_curve else -s
            v += u * dt
            x += v * dt
            t += dt
        assert abs(x) < 5e-3 and abs(v) < 5e-3


def test_tracking_models_dynamics():
    m = ReferenceTrackingX()
    x = jnp.array([0.0, 0.0, 0.1, 0.2])
    xdot = np.asarray(m.dynamics(x, jnp.array([0.05]), jnp.array([0.5, 0.1, -0.1])))
    assert xdot == pytest.approx(
        [0.1, 9.81 * np.tan(0.1) - 0.5 - 0.1, -0.8 + 0.2, -1.0 + 0.5], rel=1e-5
    )
    z = ReferenceTrackingZ()
    zdot = np.asarray(
        z.dynamics(jnp.array([0.0, 0.0]), jnp.array([9.81 / 0.91]), jnp.array([0.0, 0.0, 0.0]))
    )
    assert zdot == pytest.approx([0.0, 0.0], abs=1e-5)  # hover thrust
