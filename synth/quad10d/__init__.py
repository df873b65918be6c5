"""The quadrotor pipeline: tracking error bounds, phi_safe, and the DM's reach tables (SOTER §5.1).

`synthesize` runs, for one DM period Delta and one map:

1. **Tracking** (per axis, `dynamics.quad10d`). FaSTrack's max-cost game ``V <- max(V, x_r^2)``
   (tracker min, reference/planner + disturbance max) solved to convergence (the solver's interior
   test) for both reference models:

   - kinematic planner (|b| <= 0.5 m/s): FaSTrack's bound sqrt(min V) -> the planner's padding;
   - double-integrator reference (|a_ref| <= a_ref_max): the hand-over level
     c = max V(0, 0, theta, omega) over the hand-over set, the attitudes the AC's contract
     |u| <= ac_theta_max can produce from rest (`dynamics.attitude`, an outer polygon of the linear
     attitude loop's reachable set; forward invariant under the AC), z: c_z = V_z(0, 0);
     TEB = sqrt(c + hold) inflates phi_safe and sets the planar grid spacing.

   The tracking controller is stored as tables of optimal (bang-bang) controls
   (`hjreach.solver.control.optimal_control_table`).

   **Two command sets on one topic.** The SC (the tracking tables) may tilt ±u_max_deg = 20 deg;
   the AC is held to ±ac_theta_max_deg = 10 deg by its own contract (the artifact's input set;
   `hjreach.rta.rta(..., ac_assumes=...)`). With both at 10 deg the tracker is too weak (measured on
   the default tracking grid: sqrt(c) = 1.91 m, not converged at track_max_time); with both at 20 deg
   the AC's reachable attitudes give sqrt(c) = 1.44 m (box estimate) and PhiSafer is empty on the
   default city map. At 20/10 deg: sqrt(c) = 0.87 m over the hand-over set on the default grid
   (0.64 m over the old assumed box |theta| <= 10 deg, |omega| <= 1 rad/s, which the AC's attitude
   loop leaves: its steady state under 10 deg is omega = d1 theta = 1.40 rad/s). Because the SC may
   leave the hand-over set, PhiSafer also requires the attitude to be inside it (tables
   `attitude_gate_x/y`, FORMAT.md). The AC's acceleration is g tan(theta_max of the set).
2. **Workspace** (`dynamics.workspace`, `synth.workspace`). phi_safe in closed form (the SC brakes the
   reference at a_ref_max along a straight line; the TEB-inflated path misses every obstacle), then
   the BRT of "leave phi_safe" with the AC's input and the disturbance cooperating, on the planar
   grid (p_x, p_y, v_x, v_y) and the vertical grid (p_z, v_z): V at 2 Delta (TTF2D <=> V <= 0), at
   k Delta (PhiSafer <=> V > 0) and T(s) up to k Delta (for plots). Each set table is shipped as
   V - e(x), e the per-node sound error bound of `synth.margins.node_error_bound`: at every node
   the max over its cells of interpolation sum_i L_i dx_i/2 + command hold sum_i L_i |f_i|max T
   (slopes of the cell and its neighbours: the held state can cross a cell face) + the
   discretization gap to a half-resolution solve, all three added (FORMAT.md "Margins"); the
   table's scalar margin then only covers float32 rounding, and e is shipped as
   `<table>_error_bound` so that `check` can recompute it. (A single scalar epsilon is dominated
   by the steep high-speed cells, where the stop distance v^2/2a makes V steep in v, and empties
   PhiSafer.)
3. One artifact (`hjreach.artifact.write_artifact`).

`check` verifies P3 and the TEB level *without* the tables' set logic: worst-case bang-bang rollouts
from sampled PhiSafer states against the closed-form phi_safe, a per-cell reach bound, and tracker
rollouts from hand-over states against the value gradient's worst case; and the margins, recomputed
with `synth.margins` from the shipped bounds and the closed-form phi_safe.

Package layout: `config` (parameters, presets, `Config`), `tracking` (TEBs and tracking tables),
`reach` (workspace BRTs), `artifact` (assembly, `make_artifact`), `check` (independent checks,
summary), `rollouts` (numpy worst-case rollouts and cell bounds the checks use). Nothing here imports
jax at import time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from synth.pipeline import synthesize as _pipeline_synthesize
from synth.quad10d.artifact import estimate_memory as estimate_memory
from synth.quad10d.artifact import make_artifact as make_artifact
from synth.quad10d.artifact import to_artifact as to_artifact
from synth.quad10d.checks import check as check
from synth.quad10d.checks import summary as summary
from synth.quad10d.config import DEFAULT_PARAMS as DEFAULT_PARAMS
from synth.quad10d.config import MODEL as MODEL
from synth.quad10d.config import PRESETS as PRESETS
from synth.quad10d.config import SPEC as SPEC
from synth.quad10d.config import gate_set as gate_set
from synth.quad10d.config import handover_set as handover_set


def synthesize(*, out: str | Path, **kwargs: Any) -> Path:
    """`make_artifact` then write it to `out` (`synth.pipeline.synthesize`)."""
    return _pipeline_synthesize(MODEL, out=out, **kwargs)


__all__ = [
    "DEFAULT_PARAMS",
    "MODEL",
    "PRESETS",
    "SPEC",
    "check",
    "estimate_memory",
    "gate_set",
    "handover_set",
    "make_artifact",
    "summary",
    "synthesize",
    "to_artifact",
]
