"""Files that ship inside the installed package: the default artifacts, maps and the study data.

The sources stay in the user's top-level folders (`artifacts/` is mapped to the package
`hjreach.data` by pyproject.toml; each study's data sits in its own folder under
`hjreach/studies/`); code finds them here with `importlib.resources`, so a wheel installed
without the checkout finds the same files.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from hjreach.errors import ConfigError


def data_file(name: str) -> Path:
    """Path of a shipped data file, e.g. ``data_file("quad10d_default.h5")`` or ``"maps/city.json"``."""
    try:
        root = files("hjreach.data")
    except ModuleNotFoundError:  # a source tree used without installing
        root = Path(__file__).resolve().parents[1] / "artifacts"
    p = Path(str(root.joinpath(name)))
    if not p.is_file():
        raise ConfigError("data file", f"{name!r} is not shipped with hjreach (looked in {root})")
    return p


def study_file(study: str, name: str) -> Path:
    """Path of a file that a study ships in its folder (e.g. trained weights)."""
    p = Path(str(files(f"hjreach.studies.{study}").joinpath(name)))
    if not p.is_file():
        raise ConfigError(
            "study data", f"{name!r} is not shipped with the {study} study ({p.parent})"
        )
    return p
