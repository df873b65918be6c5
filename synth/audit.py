"""An audit that can fail: counterexample search on the tables the DM reads (numpy only).

A DM table answers "safe" on one side of its level: `SetSpec.sure_test(margin)` gives the test the
runtime applies, in the direction the file states (`holds`, `when_unsure`). Each such answer is a
claim that *no* admissible input leaves phi_safe within the table's horizon. The audit looks for
states that refute it: it samples states the table calls safe near its level (a lattice refining
every cell that straddles the safe-side threshold, plus uniform samples in those cells), and hands
them to a model-specific `slack` function that rolls out optimal adversaries and returns, per
state, the smallest closed-form phi_safe margin met over the horizon. A negative slack is a
counterexample: a real trajectory, under admissible inputs held for the artifact's command period,
that leaves phi_safe from a state the table calls safe.

The search is not a proof of soundness (a proof is the per-cell reach bound of the pipelines'
`check`); it is a test that a wrong table fails. Its resolution: a lattice of spacing h per axis
finds every violation deeper than sum_i L_i h_i (L_i the table's slopes), where the adversary is
exact (the pipelines say where it is: e.g. constant bang-bang for the vertical double integrator).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hjreach.errors import ConfigError
from synth.checks import CheckResult


@dataclass(frozen=True)
class TableAudit:
    """The outcome of one table's counterexample search.

    tried: states the table calls safe that were rolled out; counterexamples: how many of them
    left phi_safe; worst_slack: the smallest phi_safe margin met (m, < 0 refutes the table);
    worst_state: where; resolution: the value resolution of the state lattice (sum_i L_i h_i).
    """

    table: str
    set_name: str
    horizon: float
    tried: int
    counterexamples: int
    worst_slack: float
    worst_state: tuple[float, ...]
    resolution: float
    adversaries: str

    @property
    def passed(self) -> bool:
        return self.tried > 0 and self.counterexamples == 0

    def result(self) -> CheckResult:
        where = ", ".join(f"{x:.3f}" for x in self.worst_state)
        if self.tried == 0:
            detail = "no state the table calls safe was found near its level: nothing to audit"
        else:
            detail = (
                f"{self.tried} states called safe near the level, {self.counterexamples} "
                f"counterexamples, worst slack {self.worst_slack:.4f} m at ({where}) over "
                f"{self.horizon:g} s; lattice resolution {self.resolution:.3g} m; adversaries: "
                f"{self.adversaries}"
            )
        return CheckResult(
            f"audit {self.table} ({self.set_name})",
            self.passed,
            detail,
            tried=self.tried,
            worst_slack=self.worst_slack,
        )

    def refusal(self) -> ConfigError:
        """The error synthesis raises instead of shipping a refuted table."""
        return ConfigError(
            self.table,
            f"refused: the audit found {self.counterexamples} states the table calls safe "
            f"({self.set_name}) that leave phi_safe within {self.horizon:g} s (worst margin "
            f"{self.worst_slack:.4f} m at {self.worst_state}); the table is not shipped",
        )


def safe_side(table, set_name: str) -> tuple[bool, float]:
    """(le, thr): the runtime claims safety iff value <= thr (le) or value > thr (FORMAT.md "Sets")."""
    if set_name not in table.sets:
        raise ConfigError(table.name, f"has no set {set_name!r} (sets: {', '.join(table.sets)})")
    spec = table.sets[set_name]
    if spec.when_unsure is None:
        from hjreach.artifact.records import DEFAULT_WHEN_UNSURE

        if set_name not in DEFAULT_WHEN_UNSURE:
            raise ConfigError(table.name, f"set {set_name!r} has no safe side (when_unsure unset)")
        import dataclasses

        spec = dataclasses.replace(spec, when_unsure=DEFAULT_WHEN_UNSURE[set_name])
    return spec.sure_test(table.margin)


def lookup(table, states: np.ndarray) -> np.ndarray:
    """The table's value at the states as the runtime reads it (its interpolation, float64)."""
    nearest = table.interpolation == "nearest"
    return table.grid.interpolate(np.asarray(table.values, float), states, nearest=nearest)


def called_safe(table, set_name: str, states: np.ndarray) -> np.ndarray:
    """Which states the table calls safe, as the runtime's lookup would (interpolated, float64)."""
    le, thr = safe_side(table, set_name)
    v = lookup(table, states)
    ok = (v <= thr) if le else (v > thr)
    return ok & table.grid.inside(states)


def _boundary_boxes(s: np.ndarray, band: float) -> np.ndarray:
    """Nearest tables: nodes on the safe side (s > 0) within `band` of the level or next to a node
    that is not (their boxes, half a spacing around the node, are where the level runs)."""
    from scipy.ndimage import binary_dilation  # scipy stays out of the CLI's import path

    safe = s > 0
    grown = binary_dilation(~safe, np.ones((3,) * s.ndim, bool))  # the 3^d block around each node
    return safe & (grown | (s <= band))


def candidate_states(
    table,
    set_name: str,
    *,
    band: float,
    refine: int = 2,
    n_random: int = 0,
    max_lattice: int = 20000,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """States the table calls safe within `band` (value units) of its safe-side threshold.

    Cells whose corner values straddle [thr, thr + band] (safe side) are refined into a lattice of
    `refine` + 1 points per axis (at most `max_lattice` cells, the nearest to the threshold first)
    and get `n_random` uniform samples in total. A nearest-lookup table is constant on the box
    around each node: the boxes of the safe nodes within `band` of the level or beside a node that
    is not are refined instead (every state in them is called safe). Returns (states, lattice
    spacing per axis).
    """
    le, thr = safe_side(table, set_name)
    g = table.grid
    v = np.asarray(table.values, float)
    s = (thr - v) if le else (v - thr)  # > 0 on the claimed-safe side
    dx = np.asarray(g.spacing)
    nearest = table.interpolation == "nearest"
    if nearest:
        cmin = s
        near = _boundary_boxes(s, band)
    else:
        cmin, cmax = s, s
        for j in range(v.ndim):
            n = cmin.shape[j]
            a, b = cmin.take(range(n - 1), axis=j), cmin.take(range(1, n), axis=j)
            cmin = np.minimum(a, b)
            a, b = cmax.take(range(n - 1), axis=j), cmax.take(range(1, n), axis=j)
            cmax = np.maximum(a, b)
        near = (cmax > 0) & (cmin <= band)
    idx = np.argwhere(near)
    if idx.shape[0] > max_lattice:
        order = np.argsort(np.maximum(cmin[near], 0.0), kind="stable")
        idx = idx[order[:max_lattice]]
    lo = np.asarray(g.lo) + idx * dx - (dx / 2 if nearest else 0.0)
    h = dx / refine
    offs = np.array(list(itertools.product(range(refine + 1), repeat=v.ndim)), float) * h
    pts = (lo[:, None, :] + offs[None]).reshape(-1, v.ndim)
    if n_random and idx.shape[0]:
        rng = rng or np.random.default_rng(0)
        pick = rng.integers(0, idx.shape[0], n_random)
        pts = np.concatenate([pts, lo[pick] + rng.uniform(0, 1, (n_random, v.ndim)) * dx])
    pts = np.unique(np.round(pts, 12), axis=0)
    pts = pts[g.inside(pts)]
    iv = lookup(table, pts)
    si = (thr - iv) if le else (iv - thr)
    keep = (si > 0) & ((si <= band) | nearest)
    return pts[keep], h


def lattice_resolution(table, h: np.ndarray) -> float:
    """sum_i L_i h_i with L_i the table's largest finite-difference slope along axis i."""
    from synth.margins import lipschitz

    return float(np.sum(lipschitz(table) * np.asarray(h)))


def audit_table(
    table,
    set_name: str,
    slack: Callable[[np.ndarray], np.ndarray],
    *,
    horizon: float,
    band: float,
    adversaries: str,
    refine: int = 2,
    n_random: int = 0,
    max_lattice: int = 20000,
    max_states: int | None = None,
    rng: np.random.Generator | None = None,
    slopes: object | None = None,
) -> TableAudit:
    """Sample states `table` calls safe near its level and run `slack` on them (see module doc).
    `slopes`: the table whose slopes state the resolution (a cell table's node table: the cell
    values jump at the level and say nothing of how fast V changes)."""
    rng = rng or np.random.default_rng(0)
    xs, h = candidate_states(
        table,
        set_name,
        band=band,
        refine=refine,
        n_random=n_random,
        max_lattice=max_lattice,
        rng=rng,
    )
    if max_states is not None and xs.shape[0] > max_states:
        xs = xs[rng.choice(xs.shape[0], max_states, replace=False)]
    if xs.shape[0] == 0:
        return TableAudit(table.name, set_name, horizon, 0, 0, float("nan"), (), 0.0, adversaries)
    m = np.asarray(slack(xs), float)
    i = int(np.argmin(m))
    return TableAudit(
        table.name,
        set_name,
        horizon,
        int(xs.shape[0]),
        int(np.sum(m < 0)),
        float(m[i]),
        tuple(float(x) for x in xs[i]),
        lattice_resolution(table if slopes is None else slopes, h),
        adversaries,
    )


def consistency(
    name: str, pairs: list[tuple[str, float, float]], *, rtol: float = 1e-6
) -> CheckResult:
    """A re-derivation check: every (what, stored, recomputed) pair must agree within rtol."""
    bad = [
        (w, a, b)
        for w, a, b in pairs
        if not (np.isfinite(a) and np.isfinite(b) and abs(a - b) <= rtol * max(1.0, abs(a), abs(b)))
    ]
    shown = bad if bad else pairs[:4]
    detail = "; ".join(f"{w}: stored {a:.6g}, re-derived {b:.6g}" for w, a, b in shown)
    if bad:
        detail = f"{len(bad)} of {len(pairs)} disagree: " + detail
    else:
        detail = f"{len(pairs)} values agree (" + detail + (", ..." if len(pairs) > 4 else "") + ")"
    return CheckResult(name, not bad, detail)
