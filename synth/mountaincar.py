"""Mountain car pipeline: φ_safe, the safe controller, TTF2D and PhiSafer by exact cell DP.

    hjreach synth mountaincar --delta 1 [--resolution coarse|default|fine] [--set cliff=-1.0 ...]

Everything here is dynamic programming on gymnasium's discrete, clipped step map itself
(`dynamics.mountaincar.MountainCar`), not on a continuous-time surrogate, and it is *sound* for that
map (plus float32 rounding):

**Cells.** The (x, v) grid's nodes are the table nodes; cell c is the node's Voronoi box
[x_i ± dx/2] × [v_j ± dv/2] cut to the grid's bounds. The runtime reads every table of this artifact
with `interpolation = "nearest"`, so the value it returns at a state is exactly its cell's value
and the sets the runtime sees are exactly the unions of cells computed here (margin 0, nothing
interpolated). Ties on a cell boundary are covered because certificates hold on closed cells.

**Images.** `MountainCar.image_box` bounds the image of a closed cell under an action interval
(exact per coordinate: the map is monotone in v, a and, for x', in x; cos(3x) is bounded exactly),
widened by `rounding_slack` (gymnasium stores its state in float32; measured deviation from the
float64 map < 1e-7 per step, slack 1e-6).

**φ_safe (reach-avoid, least fixed point).** N(c) = 0 on cells inside the goal {x ≥ 0.45, v ≥ 0}
(with a margin: `goal_cells`, so that every state the lookup sends to such a cell is a goal state);
N(c) = k for the first k at which some action a in `action_levels` (bang-bang plus coast) maps the
whole cell into goal ∪ {cells with N ≤ k - 1} without any point going left of the cliff. So from
every point of a cell with finite N the tabulated action reaches the goal within N steps without
falling, and φ_safe = {N < ∞} is invariant under the table SC until the (absorbing) goal (P2a, P2b).
Cells whose image overlaps themselves cannot be certified (no self-loops: the proof needs N to
drop), which is what makes coarse grids conservative; see PRESETS for measured set sizes.

**T, TTF2D, PhiSafer (worst case over |a| ≤ 1).** T(c) = 0 off φ_safe; T(c) = j for the first j at
which the image of c under the whole action interval [-1, 1] (one box: the map is monotone in a)
reaches a point left of the cliff or a cell with T ≤ j - 1 (goal parts of the image excluded: the
goal is absorbing). Then T(s) ≥ T(c) for every s in c and every admissible input sequence, i.e.
TTF2D = {T ≤ 2Δ} contains every state that can leave φ_safe within 2Δ steps, and
PhiSafer = {T > kΔ} ⊂ {T > 2Δ} ⊂ φ_safe (nested by construction; P3 because T drops by at most one
per step). Stored as the value tables V_2Δ = T - 2Δ - 1/2 (`ttf2d`: ≤ 0) and V_kΔ = T - kΔ - 1/2
(`phi_safer`: > 0), T capped at `ttf_horizon` + 1.

Δ and the controller periods are counted in plant steps. The SC period must be 1 step (the table
SC acts every step); the AC period may be any whole number of steps ≤ Δ (the analysis is over
every input sequence, so the AC's hold time needs no margin). Periods below one step (e.g. the
pinned default 0.01) mean "every step" and are recorded as 1.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.mountaincar import MountainCar
from hjreach.errors import ConfigError
from hjreach.grid import Grid
from synth._params import merge_params
from synth.checks import CheckResult
from synth.pipeline import Param, PipelineSpec, validate_run
from synth.pipeline import synthesize as pipeline_synthesize

MODEL = "mountaincar"

#: Grid presets: nodes along x (cliff .. 0.6) and v (-0.07 .. 0.07); even nv keeps v = 0 on a cell
#: boundary. Measured with the defaults (cliff -0.95, Δ = 1) by
#: `hjreach synth mountaincar --delta 1 --resolution R` on the shared 2-core machine (load ~5):
#:   coarse  301 x 300:   φ_safe 76.4% of the box, TTF2D band 4.3%, PhiSafer 70.1%, ≤ 110 steps to goal,
#:                        DP 3.1 s, 5.8 s wall, 87 KB file
#:   default 601 x 600:   φ_safe 79.6%, PhiSafer 73.3%, ≤ 96 steps, DP 15.6 s, 17.5 s wall, 176 KB
#:   fine   1201 x 1200:  φ_safe 81.0%, PhiSafer 74.7%, ≤ 89 steps, DP 88 s, 89 s wall, 512 KB
#: φ_safe grows with resolution (the cell DP is conservative by about one cell per step along
#: trajectories that graze the cliff); every preset's set is sound.
PRESETS: dict[str, dict[str, int]] = {
    "coarse": {"nx": 301, "nv": 300},
    "default": {"nx": 601, "nv": 600},
    "fine": {"nx": 1201, "nv": 1200},
}

#: Every parameter `--set` may override (types matter: the CLI parses by the default's type).
DEFAULT_PARAMS: dict[str, Any] = {
    "cliff": -0.95,  # cliff edge; x < cliff has fallen (dynamics/mountaincar.py)
    "k": 3,  # PhiSafer = {T > k·Δ}, k >= 2
    "action_levels": 3,  # SC action set: linspace(-1, 1, action_levels) (3 = {-1, 0, +1})
    "rounding_slack": 1e-6,  # widening of every image box (float32 state in gymnasium)
    "ttf_horizon": 40,  # steps the T table is computed to (+inf beyond, for plots)
    "max_iterations": 2000,  # cap on reach-avoid DP sweeps (the fixed point comes far earlier)
}

_UNITS: dict[str, tuple[str, str]] = {
    "cliff": ("position", "cliff edge; x < cliff has fallen"),
    "k": ("1", "PhiSafer = {T > k delta}, k >= 2"),
    "action_levels": ("1", "SC action set linspace(-1, 1, action_levels)"),
    "rounding_slack": ("position", "widening of every image box (float32 state in gymnasium)"),
    "ttf_horizon": ("step", "horizon of the T table (+inf beyond; plots only)"),
    "max_iterations": ("1", "cap on reach-avoid DP sweeps"),
}

#: Δ is counted in plant steps; the leave-time DP costs one sweep per step of its horizon (k Δ + 1)
#: and the check's rollouts grow linearly with Δ (`ENUMERATE_STEPS`).
SPEC = PipelineSpec(
    name=MODEL,
    title="mountain car with a cliff (SOTER appendix B)",
    time_unit="step",
    delta_range=(1, 20),
    delta_reason="a swing of the car up the hill takes about 100 plant steps; past 20 steps the "
    "k*delta hand-back horizon (60 steps at k = 3) exceeds half a swing and PhiSafer shrinks to "
    "the states near the goal",
    default_period=1,
    params={k: Param(v, *_UNITS[k]) for k, v in DEFAULT_PARAMS.items()},
    presets={
        "coarse": "301 x 300 cells, tests (< 10 s)",
        "default": "601 x 600 cells (about 20 s)",
        "fine": "1201 x 1200 cells (about 90 s)",
    },
    integer_time=True,
    # measured on the coarse default artifact (delta 1): phi_safe 76 %, PhiSafer 92 % of phi_safe
    min_phi_safe_share=0.2,
    min_phi_safer_share=0.05,
    levers={
        "phi_safe": "the cliff (--set cliff) and the SC's action set (--set action_levels)",
        "phi_safer": "the k*delta look-ahead (--delta, --set k)",
    },
)

#: Grid padding beyond the physical bounds (|v| ≤ 0.07, x ≤ 0.6): float32(0.07) and float32(0.6)
#: exceed the float64 bounds by ~3e-9 and 2.4e-8, and the runtime calls out-of-grid unsafe.
GRID_PAD = 1e-5
#: Run-time seconds of one plant step: the study steps gymnasium's env as a node of period 1 s.
PLANT_STEP = 1.0
NEVER = 1.0e6  # value of N on uncertified cells (the tables must be finite)


# ---------------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------------


def resolve_params(params: Mapping[str, Any] | None) -> dict[str, Any]:
    """DEFAULT_PARAMS overridden by `params`; unknown names and bad values raise ConfigError."""
    out = merge_params(MODEL, DEFAULT_PARAMS, params)
    if out["k"] < 2:
        raise ConfigError(
            "mountaincar parameter 'k'",
            f"must be >= 2 (P3 needs PhiSafer ⊂ {{T > 2Δ}}), got {out['k']}",
        )
    if out["action_levels"] < 2:
        raise ConfigError(
            "mountaincar parameter 'action_levels'", f"must be >= 2, got {out['action_levels']}"
        )
    if out["rounding_slack"] < 0:
        raise ConfigError(
            "mountaincar parameter 'rounding_slack'", f"must be >= 0, got {out['rounding_slack']}"
        )
    if out["ttf_horizon"] < 1 or out["max_iterations"] < 1:
        raise ConfigError("mountaincar parameters", "ttf_horizon and max_iterations must be >= 1")
    MountainCar(cliff=out["cliff"])  # validates the cliff
    return out


def _steps(name: str, value: float, *, allow_below_one: bool = True) -> int:
    """A period or Δ in plant steps: a whole number >= 1 (values in (0, 1] mean one step)."""
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ConfigError(name, f"must be a finite number of plant steps > 0, got {value!r}")
    if allow_below_one and v <= 1:
        return 1
    if abs(v - round(v)) > 1e-9:
        raise ConfigError(name, f"mountain car counts time in whole plant steps, got {value!r}")
    return round(v)


# ---------------------------------------------------------------------------------------------
# cells and the DP
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CellGrid:
    """The shared `Grid` over (x, v) seen as cells: each node's closed Voronoi cell
    [x - dx/2, x + dx/2] × [v - dv/2, v + dv/2] (cut to the grid's bounds), what the DP certifies."""

    grid: Grid

    @classmethod
    def make(cls, model: MountainCar, nx: int, nv: int) -> CellGrid:
        if nx < 3 or nv < 4:
            raise ConfigError("mountaincar grid", f"needs nx >= 3 and nv >= 4, got {nx} x {nv}")
        return cls(
            Grid.named(
                ("x", "v"),
                ("position", "position/step"),
                (model.cliff, -model.max_speed - GRID_PAD),
                (model.max_position + GRID_PAD, model.max_speed + GRID_PAD),
                (nx, nv),
            )
        )

    @property
    def xs(self) -> np.ndarray:
        return self.grid.coordinates[0]

    @property
    def vs(self) -> np.ndarray:
        return self.grid.coordinates[1]

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape

    @property
    def dx(self) -> float:
        return self.grid.spacing[0]

    @property
    def dv(self) -> float:
        return self.grid.spacing[1]

    def cells(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        X, V = np.meshgrid(self.xs, self.vs, indexing="ij")
        return (
            np.maximum(X - self.dx / 2, self.xs[0]),
            np.minimum(X + self.dx / 2, self.xs[-1]),
            np.maximum(V - self.dv / 2, self.vs[0]),
            np.minimum(V + self.dv / 2, self.vs[-1]),
        )

    def index_range(
        self, lo: np.ndarray, hi: np.ndarray, axis: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices [i0, i1] of the cells that a closed interval [lo, hi] touches (clipped to the grid)."""
        c = self.xs if axis == 0 else self.vs
        d = self.dx if axis == 0 else self.dv
        i0 = np.clip(np.ceil((lo - c[0]) / d - 0.5), 0, c.size - 1).astype(np.int64)
        i1 = np.clip(np.floor((hi - c[0]) / d + 0.5), 0, c.size - 1).astype(np.int64)
        return i0, i1


@dataclass(frozen=True)
class _Image:
    """Where a cell's image box can land: falls (some point left of the cliff) and the index
    rectangles of its non-goal parts, P1 = B ∩ {x ≤ x_goal} and P2 = B ∩ {x ≥ x_goal, v ≤ 0}."""

    falls: np.ndarray
    parts: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], ...]


def _image(model: MountainCar, grid: CellGrid, a_lo: float, a_hi: float, slack: float) -> _Image:
    x0, x1, v0, v1 = grid.cells()
    xlo, xhi, vlo, vhi = model.image_box(x0, x1, v0, v1, a_lo, a_hi, slack)
    xg, vg = model.goal_position, model.goal_velocity
    falls = xlo < model.cliff
    p1 = xlo < xg
    i0, i1 = grid.index_range(xlo, np.minimum(xhi, xg), 0)
    j0, j1 = grid.index_range(vlo, vhi, 1)
    p2 = (vlo < vg) & (xhi >= xg)
    k0, k1 = grid.index_range(np.maximum(xlo, xg), xhi, 0)
    l0, l1 = grid.index_range(vlo, np.minimum(vhi, vg), 1)
    return _Image(falls, ((p1, i0, i1, j0, j1), (p2, k0, k1, l0, l1)))


def _summed_area(table: np.ndarray) -> np.ndarray:
    s = np.zeros((table.shape[0] + 1, table.shape[1] + 1), dtype=np.int64)
    s[1:, 1:] = np.cumsum(np.cumsum(table, axis=0, dtype=np.int64), axis=1)
    return s


def _lands_outside(img: _Image, sat: np.ndarray) -> np.ndarray:
    """Per cell: the image box can fall or touch a cell counted by the summed-area table `sat`
    (of the `bad` cells) outside the goal."""
    out = img.falls.copy()
    for active, i0, i1, j0, j1 in img.parts:
        n = sat[i1 + 1, j1 + 1] - sat[i0, j1 + 1] - sat[i1 + 1, j0] + sat[i0, j0]
        out |= active & (n > 0)
    return out


#: A goal cell must lie inside the goal by this fraction of a cell on each axis. The runtime's
#: nearest-node lookup puts the boundary between two cells within ~1e-16 of a cell of the box
#: edge computed here, so a cell whose box starts exactly on the goal's edge (v = 0 is a cell
#: boundary for even nv) also receives states just outside the goal: at the coarse preset every
#: v in [-6.9e-18, 0) with x >= 0.45 (float32-representable, and a non-goal state that a = -1 takes
#: out of φ_safe in 15 steps) was looked up in a goal cell, i.e. in PhiSafer with T = +inf.
GOAL_CELL_MARGIN = 1e-9


def goal_cells(model: MountainCar, grid: CellGrid) -> np.ndarray:
    """Cells whose lookup region lies inside the goal {x ≥ 0.45, v ≥ 0}: the closed box starts at
    least GOAL_CELL_MARGIN of a cell inside it (so the cells on the goal's edge are not goal cells;
    the DP certifies them like any other cell, with N = 1 and a finite T)."""
    x0, _, v0, _ = grid.cells()
    return (x0 >= model.goal_position + GOAL_CELL_MARGIN * grid.dx) & (
        v0 >= model.goal_velocity + GOAL_CELL_MARGIN * grid.dv
    )


def reach_avoid(
    model: MountainCar,
    grid: CellGrid,
    actions: np.ndarray,
    slack: float,
    max_iterations: int = 2000,
    progress: bool = False,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Steps-to-goal N per cell (NEVER where no certificate) and the certifying action per cell.

    Returns (N float64, action float64, sweeps). Goal cells get N = 0 and action +1 (which keeps
    them in the goal: v' - v = 0.0015 - 0.0025 cos 3x > 0 for x ≥ 0.45).
    """
    images = [_image(model, grid, float(a), float(a), slack) for a in actions]
    goal = goal_cells(model, grid)
    certified = goal.copy()
    steps = np.where(goal, 0.0, NEVER)
    action = np.ones(goal.shape)
    bar = _bar(progress, "phi_safe (reach-avoid DP)")
    k = 0
    for k in range(1, max_iterations + 1):
        bad = ~certified
        sat = _summed_area(bad)
        new = np.zeros_like(certified)
        for a, img in zip(actions, images):
            ok = bad & ~new & ~_lands_outside(img, sat)
            action[ok] = a
            new |= ok
        if not new.any():
            break
        certified |= new
        steps[new] = k
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return steps, action, k


def leave_times(
    model: MountainCar, grid: CellGrid, safe: np.ndarray, horizon: int, slack: float
) -> np.ndarray:
    """T per cell (steps until some input sequence with |a| ≤ 1 can leave φ_safe), +inf if > horizon."""
    img = _image(model, grid, -1.0, 1.0, slack)
    goal = goal_cells(model, grid)
    T = np.where(safe, np.inf, 0.0)
    reached = ~safe
    for j in range(1, horizon + 1):
        new = ~reached & ~goal & _lands_outside(img, _summed_area(reached))
        if not new.any():
            break
        T[new] = j
        reached |= new
    return T


def _bar(progress: bool, desc: str):
    if not progress:
        return None
    from hjreach.progress import Bar

    return Bar(None, desc, unit="sweep")


# ---------------------------------------------------------------------------------------------
# the pipeline
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MountainCarSolution:
    """Everything the DP computed (also used by tests)."""

    model: MountainCar
    grid: CellGrid
    steps: np.ndarray  # N per cell, NEVER off φ_safe
    action: np.ndarray  # SC action per cell
    T: np.ndarray  # leave time per cell (steps; inf = not within ttf_horizon)
    delta: int
    k: int
    horizon: int  # steps T was computed to
    sweeps: int
    seconds: float

    @property
    def safe(self) -> np.ndarray:
        return self.steps < NEVER

    def v_table(self, horizon: int) -> np.ndarray:
        """V_h = T - h - 1/2 with T capped at horizon + 1: ≤ 0 ⇔ can leave φ_safe within h steps."""
        return np.minimum(self.T, self.horizon + 1.0) - horizon - 0.5


def estimate_memory(
    *,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    map_file: str | None = None,
) -> int:
    """Rough peak bytes: 300 MiB of runtime plus ~1 KB per cell (the interval images of every action,
    their index rectangles and the summed-area tables are int64/float64 arrays of the grid shape)."""
    if resolution not in PRESETS:
        raise ConfigError(
            "resolution", f"unknown preset {resolution!r}; choose one of {', '.join(PRESETS)}"
        )
    pre = PRESETS[resolution]
    return int(300 * 2**20 + 1024 * pre["nx"] * pre["nv"])


def solve(
    *,
    delta: int = 1,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    nx: int | None = None,
    nv: int | None = None,
    progress: bool = False,
) -> MountainCarSolution:
    """Run both DPs. `nx`/`nv` override the preset (tests)."""
    if resolution not in PRESETS:
        raise ConfigError(
            "resolution", f"unknown preset {resolution!r}; choose one of {', '.join(PRESETS)}"
        )
    p = resolve_params(params)
    delta = _steps("delta", delta, allow_below_one=False)
    model = MountainCar(cliff=p["cliff"])
    grid = CellGrid.make(model, nx or PRESETS[resolution]["nx"], nv or PRESETS[resolution]["nv"])
    t0 = time.perf_counter()
    levels = np.linspace(-1.0, 1.0, p["action_levels"])
    # tie-break among actions certifying a cell in the same sweep: bang-bang first (+1, -1, ...)
    actions = np.array(sorted(levels, key=lambda a: (-abs(a), -a)))
    steps, action, sweeps = reach_avoid(
        model, grid, actions, p["rounding_slack"], p["max_iterations"], progress
    )
    horizon = max(p["ttf_horizon"], p["k"] * delta + 1)
    T = leave_times(model, grid, steps < NEVER, horizon, p["rounding_slack"])
    return MountainCarSolution(
        model, grid, steps, action, T, delta, p["k"], horizon, sweeps, time.perf_counter() - t0
    )


def make_artifact(
    *,
    delta: float,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    ac_period: float = 1,
    sc_period: float = 1,
    map_file: str | None = None,
    progress: bool = False,
    command: str = "",
):
    """Solve and assemble the mountain car artifact (tables below); no file I/O.

    Tables (all `interpolation = "nearest"`, margin 0, axes (x, v)):
      phi_safe   value: N, steps the table SC needs to the goal (NEVER = 1e6 off φ_safe); set
                 phi_safe = {N ≤ NEVER/2}
      v_2delta   value: T - 2Δ - 1/2; set ttf2d = {≤ 0}
      v_kdelta   value: T - kΔ - 1/2; set phi_safer = {> 0}
      ttf        time_to_failure: T in steps (+inf beyond ttf_horizon), for plots
      control    control: the SC's action (channel "a")
    """
    run = validate_run(
        SPEC,
        delta=delta,
        ac_period=ac_period,
        sc_period=sc_period,
        resolution=resolution,
        map_file=map_file,
    )
    d, ac, sc = int(run.delta), int(run.ac_period), int(run.sc_period)
    if sc != 1:
        raise ConfigError(
            "--sc-period",
            f"the table safe controller acts every plant step; got {sc_period!r} steps",
        )
    p = resolve_params(params)
    sol = solve(delta=d, resolution=resolution, params=p, progress=progress)
    return to_artifact(sol, p, resolution=resolution, ac_period=ac, sc_period=sc, command=command)


def synthesize(*, out: str | Path, **kwargs: Any) -> Path:
    """`make_artifact` then write it to `out` (`synth.pipeline.synthesize`)."""
    return pipeline_synthesize(MODEL, out=out, **kwargs)


def to_artifact(
    sol: MountainCarSolution,
    params: Mapping[str, Any],
    *,
    resolution: str,
    ac_period: int,
    sc_period: int,
    command: str,
):
    """The Artifact record for a solution (no file I/O)."""
    from hjreach.artifact import Artifact, SetSpec, Table
    from hjreach.sets import Box

    g = sol.grid
    spec = g.grid
    exact = (
        "none needed (exact for nearest-node lookup): every cell is the closed Voronoi box of its node and its "
        f"value is certified for all of it (interval images of gymnasium's step map, widened by "
        f"{params['rounding_slack']:g} for float32 rounding)"
    )
    k, d = sol.k, sol.delta
    common = {"interpolation": "nearest", "margin": 0.0, "margin_source": exact}
    tables = {
        "phi_safe": Table(
            "phi_safe",
            spec,
            sol.steps,
            kind="value",
            sets={
                "phi_safe": SetSpec(
                    NEVER / 2,
                    "le",
                    "φ_safe: the table SC reaches the goal "
                    "without falling (value = steps to the goal; 1e6 = no certificate)",
                )
            },
            attrs={"value_units": "steps", "never": NEVER},
            **common,
        ),
        "v_2delta": Table(
            "v_2delta",
            spec,
            sol.v_table(2 * d),
            kind="value",
            sets={
                "ttf2d": SetSpec(
                    0.0, "le", f"TTF2D: some |a| ≤ 1 input leaves φ_safe within 2Δ = {2 * d} steps"
                )
            },
            attrs={"value_units": "steps", "horizon_steps": 2 * d, "definition": "T - 2Δ - 1/2"},
            **common,
        ),
        "v_kdelta": Table(
            "v_kdelta",
            spec,
            sol.v_table(k * d),
            kind="value",
            sets={
                "phi_safer": SetSpec(
                    0.0, "gt", f"PhiSafer: no |a| ≤ 1 input leaves φ_safe within kΔ = {k * d} steps"
                )
            },
            attrs={
                "value_units": "steps",
                "horizon_steps": k * d,
                "k": k,
                "definition": "T - kΔ - 1/2",
            },
            **common,
        ),
        "ttf": Table(
            "ttf",
            spec,
            sol.T,
            kind="time_to_failure",
            attrs={"value_units": "steps", "horizon_steps": sol.horizon},
            **common,
        ),
        "control": Table(
            "control",
            spec,
            sol.action[..., None],
            kind="control",
            channels=("a",),
            attrs={
                "control_set": Box([-1.0], [1.0]).to_dict(),
                "note": "certified on φ_safe only; +1 elsewhere (no guarantee)",
            },
            interpolation="nearest",
            margin=0.0,
            margin_source="control table (no margin)",
        ),
    }
    inside = sol.safe
    scalars = {
        "phi_safe_fraction": float(inside.mean()),
        "ttf2d_fraction": float(((sol.T <= 2 * d) & inside).mean()),
        "phi_safer_fraction": float((sol.T > k * d).mean()),
        "max_steps_to_goal": float(sol.steps[inside].max()),
        "cliff": float(sol.model.cliff),
        "k": float(k),
    }
    full_params = {**params, "resolution": resolution, "nx": g.shape[0], "nv": g.shape[1]}
    meta = {
        "dp_sweeps": sol.sweeps,
        "dp_seconds": round(sol.seconds, 3),
        "method": "cell DP on gymnasium's step map (synth/mountaincar.py docstring)",
        "time_unit": "plant step",
    }
    return Artifact(
        model=MODEL,
        delta=float(d),
        params=full_params,
        command=command,
        input_set={**Box([-1.0], [1.0]).to_dict(), "topic": "action"},
        ac_period=float(ac_period),
        sc_period=float(sc_period),
        tables=tables,
        scalars=scalars,
        meta=meta,
        state_axes=("x", "v"),
        time_unit="step",
        plant_step=PLANT_STEP,
    )


# ---------------------------------------------------------------------------------------------
# independent checks
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tables:
    """The artifact's tables as cell arrays with a nearest-node lookup (numpy, no hjreach.rta)."""

    grid: CellGrid
    model: MountainCar
    steps: np.ndarray
    v2: np.ndarray
    vk: np.ndarray
    action: np.ndarray

    @classmethod
    def from_artifact(cls, art) -> Tables:
        t = art.tables
        model = MountainCar(cliff=float(art.params["cliff"]))
        return cls(
            CellGrid(t["phi_safe"].grid),
            model,
            np.asarray(t["phi_safe"].values, np.float64),
            np.asarray(t["v_2delta"].values, np.float64),
            np.asarray(t["v_kdelta"].values, np.float64),
            np.asarray(t["control"].values[..., 0], np.float64),
        )

    def lookup(self, table: np.ndarray, x, v, outside: float) -> np.ndarray:
        x, v = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(v, np.float64))
        out = self.grid.grid.interpolate(table, np.stack([x, v], axis=-1), nearest=True)
        return np.where(np.isnan(out), outside, out)

    def phi_safe(self, x, v) -> np.ndarray:
        return self.lookup(self.steps, x, v, NEVER) <= NEVER / 2

    def ttf2d(self, x, v) -> np.ndarray:
        return self.lookup(self.v2, x, v, -1.0) <= 0

    def phi_safer(self, x, v) -> np.ndarray:
        return self.lookup(self.vk, x, v, 0.0) > 0

    def sc(self, x, v) -> np.ndarray:
        return self.lookup(self.action, x, v, 1.0)


def _sample_in_cells(
    grid: CellGrid, mask: np.ndarray, per_cell: int, rng: np.random.Generator, max_cells: int
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform points in (a random subset of) the cells where mask holds, plus each such cell's corners."""
    idx = np.argwhere(mask)
    if idx.shape[0] > max_cells:
        idx = idx[rng.choice(idx.shape[0], max_cells, replace=False)]
    x0, x1, v0, v1 = (c[idx[:, 0], idx[:, 1]] for c in grid.cells())
    u = rng.random((per_cell, idx.shape[0]))
    w = rng.random((per_cell, idx.shape[0]))
    xs = np.concatenate([(x0 + u * (x1 - x0)).ravel(), x0, x0, x1, x1])
    vs = np.concatenate([(v0 + w * (v1 - v0)).ravel(), v0, v1, v0, v1])
    return xs, vs


#: Above this many steps (2Δ) the rollout check stops enumerating {-1, 0, 1}^{2Δ} (3^8 = 6561
#: sequences) and takes every sequence with at most one switch (any two levels, any switch time)
#: plus random ones instead: a number that grows like 2Δ, not 3^{2Δ}. The per-cell forward bound
#: covers every input sequence anyway; the rollouts are its independent witness.
ENUMERATE_STEPS = 8


def _action_sequences(n: int, rng: np.random.Generator, n_random: int = 200) -> np.ndarray:
    """Action sequences of length n in {-1, 0, 1}: all of them when n <= ENUMERATE_STEPS, else the
    piecewise-constant ones with at most one switch (any levels) and `n_random` random ones."""
    levels = np.array([-1.0, 0.0, 1.0])
    if n <= ENUMERATE_STEPS:
        return np.array(np.meshgrid(*([levels] * n), indexing="ij")).reshape(n, -1).T
    out = set()
    for a in levels:
        for b in levels:
            for i in range(n + 1):
                out.add((a,) * i + (b,) * (n - i))
    seqs = np.array(sorted(out))
    return np.concatenate([seqs, rng.choice(levels, size=(n_random, n))])


def _paint(
    mask: np.ndarray, i0: np.ndarray, i1: np.ndarray, j0: np.ndarray, j1: np.ndarray
) -> np.ndarray:
    """Union of the index rectangles [i0, i1] × [j0, j1] (inclusive) of the cells where `mask` holds.

    A 2-D difference array (+1/-1 at the corners, then cumulative sums): the same cells as painting
    each rectangle, in O(cells) instead of a Python loop over the masked cells.
    """
    a, b, c, e = (x[mask] for x in (i0, i1 + 1, j0, j1 + 1))
    diff = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), np.int64)
    np.add.at(diff, (a, c), 1)
    np.add.at(diff, (a, e), -1)
    np.add.at(diff, (b, c), -1)
    np.add.at(diff, (b, e), 1)
    return np.cumsum(np.cumsum(diff, axis=0), axis=1)[:-1, :-1] > 0


def p3_rollouts(tab: Tables, xs: np.ndarray, vs: np.ndarray, seqs: np.ndarray) -> np.ndarray:
    """Per sequence: how many of the start states (xs, vs) leave φ_safe (or fall) before the goal.

    The goal {x ≥ 0.45, v ≥ 0} is absorbing, as in the plant (gymnasium's `terminated` ends the
    episode) and in the leave-time DP: a start already in the goal, or a state once it reaches the
    goal, is done and never counted. (Rolling on from a goal start, as the check did before, counts
    trajectories that do not exist: from the goal state x = 0.4611, v = 0.0015, a = -1 leaves
    φ_safe after 14 steps, which failed Δ ≥ 10 artifacts whose DP was right.)
    """
    m = tab.model
    counts = np.zeros(len(seqs), np.int64)
    for k, seq in enumerate(seqs):
        x, v = np.array(xs, np.float64), np.array(vs, np.float64)
        done = m.at_goal(x, v)
        for a in seq:
            x, v = m.step(x, v, np.where(done, 1.0, a))
            at_goal = m.at_goal(x, v)
            out = ~done & ~(tab.phi_safe(x, v) | at_goal)
            counts[k] += int(out.sum())
            done |= at_goal | out
    return counts


def check(
    artifact,
    *,
    ac_period: float | None = None,
    sc_period: float | None = None,
    samples: int = 4000,
    seed: int = 0,
) -> list[CheckResult]:
    """Well-formedness of a mountain car artifact, checked against the step map, not the DP.

    - nested: PhiSafer ⊂ ¬TTF2D ⊂ φ_safe on every node.
    - goal cells: no state just outside the goal is looked up in a cell with N = 0 (such cells are
      absorbing in the DPs, T = +inf; `goal_cells`).
    - P3 (rollouts, `p3_rollouts`): from points sampled in non-goal PhiSafer cells (and their
      corners), every action sequence in `_action_sequences(2Δ)` (all of {-1, 0, +1}^{2Δ} up to
      ENUMERATE_STEPS) stays in φ_safe for 2Δ steps or until it reaches the (absorbing) goal.
    - P3 (per-cell bound): forward cell reachability over 2Δ steps under [-1, 1] from every PhiSafer
      cell stays in φ_safe ∪ goal (a forward propagation, independent of the backward DP).
    - P2a/P2b (SC rollouts): from points sampled in φ_safe cells, the table SC (nearest node, one
      action per step) reaches the goal without falling or leaving φ_safe within N + 1 steps.
    - periods: the SC acts every step; the AC period is at most Δ.
    """
    tab = Tables.from_artifact(artifact)
    m, g = tab.model, tab.grid
    d = round(artifact.delta)
    rng = np.random.default_rng(seed)
    results: list[CheckResult] = []

    safe = tab.steps <= NEVER / 2
    not_ttf = tab.v2 > 0
    safer = tab.vk > 0
    bad_nest = int((safer & ~not_ttf).sum() + (not_ttf & ~safe).sum())
    results.append(
        CheckResult(
            "nested PhiSafer ⊂ ¬TTF2D ⊂ φ_safe",
            bad_nest == 0,
            f"{int(safer.sum())} ⊂ {int(not_ttf.sum())} ⊂ {int(safe.sum())} cells; "
            f"{bad_nest} violations",
        )
    )

    # goal cells (N = 0, absorbing in both DPs) must receive goal states only: probe the lookup
    # just outside the goal's two edges, once per row and once per column
    xe, ve = np.nextafter(m.goal_position, -np.inf), np.nextafter(m.goal_velocity, -np.inf)
    px = np.concatenate([np.full(g.vs.size, xe), g.xs])
    pv = np.concatenate([g.vs, np.full(g.xs.size, ve)])
    leaks = (tab.lookup(tab.steps, px, pv, NEVER) == 0) & ~m.at_goal(px, pv)
    results.append(
        CheckResult(
            "goal cells hold goal states only (lookup at the goal's edges)",
            not leaks.any(),
            f"{int(leaks.sum())} of {px.size} states just outside the goal (x = {float(xe)!r} or "
            f"v = {float(ve)!r}) are looked up in a goal cell (N = 0, T = +inf)",
        )
    )

    # P3 by rollouts with extreme and zero actions. The goal is absorbing (the episode ends there),
    # so goal cells (T = +inf, hence in PhiSafer) have nothing to roll out: sample the others.
    goal = goal_cells(m, g)
    xs, vs = _sample_in_cells(g, safer & ~goal, 1, rng, samples)
    seqs = _action_sequences(2 * d, rng)
    worst = int(p3_rollouts(tab, xs, vs, seqs).sum())
    kind = "every sequence" if len(seqs) == 3 ** (2 * d) else "sequences with <= 1 switch + random"
    results.append(
        CheckResult(
            "P3 rollouts: Reach(PhiSafer, *, 2Δ) ⊂ φ_safe",
            worst == 0,
            f"{worst} left φ_safe: {xs.size} states × {len(seqs)} input sequences in "
            f"{{-1,0,1}}^{2 * d} ({kind}); goal cells not rolled out (absorbing)",
        )
    )

    # P3 per-cell bound: forward cell sets
    img = _image(
        m,
        g,
        -1.0,
        1.0,
        float(artifact.params.get("rounding_slack", DEFAULT_PARAMS["rounding_slack"])),
    )
    front = safer & ~goal
    escaped = 0
    for _ in range(2 * d):
        escaped += int((front & img.falls).sum())
        nxt = np.zeros_like(front)
        for active, i0, i1, j0, j1 in img.parts:
            nxt |= _paint(front & active, i0, i1, j0, j1)
        escaped += int((nxt & ~safe).sum())
        front = nxt & safe & ~goal
    results.append(
        CheckResult(
            "P3 per-cell bound (forward interval reach, 2Δ steps)",
            escaped == 0,
            f"{escaped} cells reached outside φ_safe ∪ goal",
        )
    )

    # SC rollouts from φ_safe
    xs, vs = _sample_in_cells(g, safe & ~goal, 1, rng, samples)
    nmax = int(tab.steps[safe].max()) + 1
    x, v = xs.copy(), vs.copy()
    done = m.at_goal(x, v)
    failed = np.zeros(x.shape, bool)
    for _ in range(nmax):
        a = tab.sc(x, v)
        xn, vn = m.step(x, v, a)
        x, v = np.where(done | failed, x, xn), np.where(done | failed, v, vn)
        failed |= ~done & (m.fallen(x) | ~(tab.phi_safe(x, v) | m.at_goal(x, v)))
        done |= ~failed & m.at_goal(x, v)
    ok = bool(done.all())
    results.append(
        CheckResult(
            "P2a/P2b SC rollouts: φ_safe → goal without falling",
            ok,
            f"{xs.size} states, ≤ {nmax} steps: {int(done.sum())} reached the goal, "
            f"{int(failed.sum())} left φ_safe or fell",
        )
    )

    # margins: the cell construction is exact only for nearest-node lookup of whole-step values
    loose = []
    for name in ("phi_safe", "v_2delta", "v_kdelta"):
        t = artifact.tables[name]
        vals = np.asarray(t.values, np.float64)
        frac = vals - np.floor(vals)
        exact = np.all(frac == (0.5 if name != "phi_safe" else 0.0))
        if t.interpolation != "nearest" or not t.margin >= 0 or not exact:
            loose.append(
                f"{name} (interpolation {t.interpolation}, margin {t.margin:g}, "
                f"{'whole' if exact else 'not whole'}-step values)"
            )
    results.append(
        CheckResult(
            "margins (nearest-node cells, exact values)",
            not loose,
            "not covered by the cell construction: " + "; ".join(loose)
            if loose
            else "set tables use nearest-node lookup of certified cells with exact step "
            "counts (T - h - 1/2, N): margin 0 is sound",
        )
    )

    if sc_period is not None:
        results.append(
            CheckResult(
                "SC period = 1 step",
                _steps("--sc-period", sc_period) == 1,
                f"SC period {sc_period:g} steps (the table SC acts every step)",
            )
        )
    if ac_period is not None:
        results.append(
            CheckResult(
                "AC period <= Δ",
                _steps("--ac-period", ac_period) <= d,
                f"AC period {ac_period:g} steps, Δ = {d} steps",
            )
        )
    return results


def summary(artifact) -> str:
    """Extra lines for `hjreach info`: set sizes, steps to goal, the cliff."""
    s = artifact.scalars
    return "\n".join(
        [
            f"  mountain car: cliff at x = {s.get('cliff', float('nan')):g}; Δ = {artifact.delta:g} steps, k = {s.get('k', 0):g}",
            (
                f"    φ_safe {100 * s.get('phi_safe_fraction', 0):.1f}% of the (x, v) box, TTF2D band "
                f"{100 * s.get('ttf2d_fraction', 0):.1f}%, PhiSafer {100 * s.get('phi_safer_fraction', 0):.1f}%"
            ),
            f"    the table SC reaches the goal within {s.get('max_steps_to_goal', 0):g} steps from anywhere in φ_safe",
        ]
    )


if __name__ == "__main__":  # measured figures for PRESETS
    for name in PRESETS:
        sol = solve(resolution=name)
        print(
            f"{name}: {sol.grid.shape} φ_safe {100 * sol.safe.mean():.1f}% max N {sol.steps[sol.safe].max():g} "
            f"sweeps {sol.sweeps} {sol.seconds:.1f}s"
        )
