"""The pipeline interface: one protocol, one registry, one shared validation of a synthesis run.

A pipeline is a module (or package) `synth.<name>` whose top level imports no jax (the solver is
imported inside the functions that solve), exposing:

- ``SPEC``: a `PipelineSpec` (name, time unit, admissible Δ with its reason, default periods,
  parameters with units and defaults, presets);
- ``estimate_memory(*, resolution, params, map_file) -> int`` (peak bytes, before any solve);
- ``make_artifact(*, delta, resolution, params, ac_period, sc_period, map_file, progress, command)
  -> hjreach.artifact.Artifact`` (solve and assemble; no file I/O);
- ``check(artifact, *, ac_period, sc_period) -> list[CheckResult]`` (well-formedness, independent
  of the tables' own set logic); a pipeline whose check has a fuller (slower) counterexample search
  takes ``full: bool = False`` too (`hjreach check --full`);
- ``summary(artifact) -> str`` (a few lines for `hjreach info` and the end of `synth`).

`synthesize(name, ...)` validates the run (`validate_run`), makes the artifact and writes it.
The CLI reads only this module and the specs, so `hjreach --help` never imports jax.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol

from hjreach.errors import ConfigError

#: name -> module implementing it
PIPELINES: dict[str, str] = {
    "quad10d": "synth.quad10d",
    "battery": "synth.battery",
    "mountaincar": "synth.mountaincar",
}


@dataclass(frozen=True)
class Param:
    """One overridable parameter (``--set name=value``): default, unit and what it means."""

    default: float | int
    unit: str
    help: str


@dataclass(frozen=True)
class ParamPreset:
    """A named parameter set: the overriding values and how they were obtained (recorded in the
    artifact's meta "parameter_source")."""

    values: Mapping[str, Any]
    source: str


@dataclass(frozen=True)
class PipelineSpec:
    """What the CLI and the shared validation know about a pipeline before anything is solved.

    time_unit: the unit of Δ and of the periods in the artifact ("s", or "step" for a discrete
    plant). delta_range: admissible Δ [time_unit], with delta_reason the model's time scale that
    bounds it. default_period: the AC and SC period the margins assume when none is given.
    """

    name: str
    title: str
    time_unit: str
    delta_range: tuple[float, float]
    delta_reason: str
    default_period: float
    params: Mapping[str, Param]
    presets: Mapping[str, str]
    has_map: bool = False
    integer_time: bool = False
    #: An artifact is useless (synth refuses to write it without --allow-degenerate) when φ_safe
    #: covers less than `min_phi_safe_share` of the tables' box or PhiSafer less than
    #: `min_phi_safer_share` of φ_safe (`LoadedArtifact.region_shares`).
    min_phi_safe_share: float = 0.01
    min_phi_safer_share: float = 0.05
    #: what shrinks φ_safe and PhiSafer, for the refusal message: {"phi_safe": ..., "phi_safer": ...}
    levers: Mapping[str, str] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)
    #: named parameter sets (``hjreach synth MODEL --preset NAME``): values that override the
    #: defaults (``--set`` overrides them in turn) and where the values came from
    param_presets: Mapping[str, ParamPreset] = field(default_factory=dict)

    @property
    def defaults(self) -> dict[str, Any]:
        return {k: p.default for k, p in self.params.items()}

    def preset_values(self, name: str | None) -> dict[str, Any]:
        """The values of parameter preset `name` (``--preset``); {} for None. An unknown name is a
        ConfigError naming ``--preset`` and the presets there are."""
        if not name:
            return {}
        if name not in self.param_presets:
            from hjreach.errors import ConfigError

            known = ", ".join(sorted(self.param_presets)) or "none"
            raise ConfigError(
                "--preset", f"{self.name} has no parameter preset {name!r} (its presets: {known})"
            )
        return dict(self.param_presets[name].values)


class Pipeline(Protocol):
    SPEC: PipelineSpec

    def estimate_memory(
        self, *, resolution: str, params: Mapping[str, Any] | None, map_file: str | None
    ) -> int: ...

    def make_artifact(self, **kwargs: Any) -> Any: ...

    def check(self, artifact: Any, *, ac_period: float | None, sc_period: float | None) -> list: ...

    def summary(self, artifact: Any) -> str: ...


def names() -> tuple[str, ...]:
    return tuple(PIPELINES)


def get(name: str) -> ModuleType:
    """The pipeline module for `name` (ConfigError listing the known ones otherwise)."""
    if name not in PIPELINES:
        raise ConfigError("model", f"unknown model {name!r}; choose one of {', '.join(PIPELINES)}")
    return importlib.import_module(PIPELINES[name])


def _time(spec: PipelineSpec, field_name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(
            field_name, f"must be a number of {spec.time_unit}, got {value!r}"
        ) from None
    if not math.isfinite(v) or v <= 0:
        raise ConfigError(
            field_name, f"must be a finite number of {spec.time_unit} > 0, got {value!r}"
        )
    if spec.integer_time and v != int(v):
        raise ConfigError(
            field_name, f"{spec.name} counts time in whole plant steps, got {value!r}"
        )
    return v


@dataclass(frozen=True)
class Run:
    """A validated synthesis run (every field judged before any solve starts)."""

    delta: float
    ac_period: float
    sc_period: float
    resolution: str
    map_file: str | None


def validate_run(
    spec: PipelineSpec,
    *,
    delta: Any,
    ac_period: Any = None,
    sc_period: Any = None,
    resolution: str = "default",
    map_file: str | None = None,
) -> Run:
    """Δ inside the pipeline's admissible range, periods P1a-consistent, a known preset, a readable
    map where the model has one (and none where it has not). Raises ConfigError naming the field."""
    d = _time(spec, "--delta", delta)
    lo, hi = spec.delta_range
    if not lo <= d <= hi:
        raise ConfigError(
            "--delta",
            f"{d:g} {spec.time_unit} is outside {spec.name}'s admissible range "
            f"[{lo:g}, {hi:g}] {spec.time_unit}: {spec.delta_reason}",
        )
    ac = _time(spec, "--ac-period", spec.default_period if ac_period is None else ac_period)
    sc = _time(spec, "--sc-period", spec.default_period if sc_period is None else sc_period)
    for name, v in (("--ac-period", ac), ("--sc-period", sc)):
        if v > d * (1 + 1e-12):
            raise ConfigError(
                name,
                f"P1a needs the controller period ({v:g} {spec.time_unit}) <= delta ({d:g} {spec.time_unit})",
            )
    if resolution not in spec.presets:
        raise ConfigError(
            "--resolution",
            f"unknown preset {resolution!r}; choose one of {', '.join(spec.presets)}",
        )
    if map_file is not None:
        if not spec.has_map:
            raise ConfigError("--map", f"{spec.name} has no map")
        p = Path(map_file)
        if not p.is_file():
            raise ConfigError("--map", "file does not exist or is not readable", source=p)
        try:
            p.open("rb").close()
        except OSError as e:
            raise ConfigError("--map", f"cannot be read: {e.strerror}", source=p) from None
    return Run(d, ac, sc, resolution, map_file)


def synthesize(
    name: str,
    *,
    delta: Any,
    out: str | Path,
    resolution: str = "default",
    params: Mapping[str, Any] | None = None,
    ac_period: Any = None,
    sc_period: Any = None,
    map_file: str | None = None,
    progress: bool = False,
    command: str = "",
) -> Path:
    """Validate, solve and write one artifact for pipeline `name`; returns the written path."""
    from hjreach.artifact import write_artifact

    pipe = get(name)
    run = validate_run(
        pipe.SPEC,
        delta=delta,
        ac_period=ac_period,
        sc_period=sc_period,
        resolution=resolution,
        map_file=map_file,
    )
    out = Path(out)
    if not out.parent.is_dir():
        raise ConfigError("--out", f"directory {out.parent} does not exist", source=out)
    art = pipe.make_artifact(
        delta=run.delta,
        resolution=run.resolution,
        params=params,
        ac_period=run.ac_period,
        sc_period=run.sc_period,
        map_file=run.map_file,
        progress=progress,
        command=command,
    )
    return Path(write_artifact(out, art))
