"""The jax Hamilton-Jacobi solver: schemes, dynamics interface, solves, optimal controls.

Layer: imports `hjreach.errors`, `hjreach.sets` and `hjreach.grid` (numpy) below it; nothing in
the runtime (`hjreach.rta`) or the artifact format imports it. Modules: `system` (Dynamics,
AffineDynamics), `grid_ops` (jax gradient/interpolation on the shared Grid), `boundary`, `upwind`,
`dissipation`, `time_integration` (the scheme's parts), `solvers` (solve, solve_to_convergence,
time_to_reach), `sharding` (`Sharding`: one grid split over several devices or hosts), `control`
(optimal-control tables from a value function).
"""

from __future__ import annotations

from hjreach.grid import Grid as Grid
from hjreach.solver.sharding import Sharding as Sharding
from hjreach.solver.solvers import Solution as Solution
from hjreach.solver.solvers import SolverSettings as SolverSettings
from hjreach.solver.solvers import enable_compilation_cache as enable_compilation_cache
from hjreach.solver.solvers import solve as solve
from hjreach.solver.solvers import solve_to_convergence as solve_to_convergence
from hjreach.solver.solvers import time_to_reach as time_to_reach
from hjreach.solver.system import AffineDynamics as AffineDynamics
from hjreach.solver.system import Dynamics as Dynamics

__all__ = [
    "AffineDynamics",
    "Dynamics",
    "Grid",
    "Sharding",
    "Solution",
    "SolverSettings",
    "enable_compilation_cache",
    "solve",
    "solve_to_convergence",
    "time_to_reach",
]
