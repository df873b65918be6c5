"""One error tree for hjreach. Every error builds its message from data (file, field, expected, actual)."""

from __future__ import annotations

from pathlib import Path


class HjreachError(Exception):
    """Base of every error hjreach raises on purpose."""


class ConfigError(HjreachError, ValueError):
    """Bad user input (a parameter, a CLI option, a map file) refused before any work is done."""

    def __init__(self, field: str, problem: str, *, source: str | Path | None = None):
        self.field, self.problem, self.source = field, problem, source
        where = f" in {source}" if source is not None else ""
        super().__init__(f"{field}{where}: {problem}")


class ArtifactError(HjreachError):
    """An artifact file failed a format check at load (or write); nothing from it is used."""

    def __init__(self, path: str | Path, check: str, detail: str):
        self.path, self.check, self.detail = Path(path), check, detail
        super().__init__(f"{path}: artifact check '{check}' failed: {detail}")


class WellFormednessError(HjreachError):
    """An RTA module or system violates a well-formedness property (P1a, P1b, P3, composition...)."""

    def __init__(self, module: str, prop: str, detail: str):
        self.module, self.prop, self.detail = module, prop, detail
        super().__init__(f"RTA module '{module}' violates {prop}: {detail}")


class SolverError(HjreachError):
    """A solve failed (NaN values, collapsed time step, horizon not reached)."""


class SafeControllerError(HjreachError):
    """The safe controller raised: the run cannot continue safely and stops."""
