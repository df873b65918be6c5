"""The quadrotor case study (SOTER §5.1) on RotorPy: plant, model fit, AC, SC and the RTA scenario.

Modules: `plant` (RotorPy crazyflie with cmd_ctatt as a `ContinuousPlant`, wind, collision test against
the map's true boxes), `fit` (n0, d0, d1, kT and a disturbance bound fitted to RotorPy), `ac` (SE3 on
min-snap segments through g1..g4, saturated to the artifact's input set; injected faults), `sc` (the
double-integrator-reference tracking SC), `scenario` (the three stacks run by `hjreach.rta`).

Needs the ``rotorpy`` package (PyPI, >= 3.0, < 4; no torch): imported only by these modules.
"""
