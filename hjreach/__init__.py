"""hjreach: Hamilton-Jacobi reachability synthesis (JAX) and SOTER-style runtime assurance (numpy).

Importing this package does not import jax: solver names are re-exported lazily, so an onboard
process can `import hjreach.rta` with numpy and h5py only.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hjreach")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+local"

# name -> module that defines it (imported on first access)
_LAZY = {
    "Grid": "hjreach.grid",
    "Dynamics": "hjreach.solver",
    "AffineDynamics": "hjreach.solver",
    "SolverSettings": "hjreach.solver",
    "Solution": "hjreach.solver",
    "Sharding": "hjreach.solver",
    "solve": "hjreach.solver",
    "solve_to_convergence": "hjreach.solver",
    "time_to_reach": "hjreach.solver",
    "Box": "hjreach.sets",
    "Ball": "hjreach.sets",
}

__all__ = [
    "AffineDynamics",
    "Ball",
    "Box",
    "Dynamics",
    "Grid",
    "Sharding",
    "Solution",
    "SolverSettings",
    "__version__",
    "solve",
    "solve_to_convergence",
    "time_to_reach",
]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hjreach' has no attribute {name!r}")
