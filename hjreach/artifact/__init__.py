"""The `.h5` artifact format (spec: `artifacts/FORMAT.md`; numpy + h5py + stdlib only).

`records` holds the frozen records (SetSpec, Table, Artifact) with paired write/read methods and
the grid's attribute layout; `io` writes atomically (temporary file, then `os.replace`) and reads
every array into memory, verifying the file before returning it and raising
`hjreach.errors.ArtifactError(path, check, detail)` on the first failed check; `provenance` stamps
the writer. The grid convention is `hjreach.grid`'s. h5py is imported on first use.
"""

from __future__ import annotations

from hjreach.artifact.io import read_artifact as read_artifact
from hjreach.artifact.io import write_artifact as write_artifact
from hjreach.artifact.records import (
    DEFAULT_WHEN_UNSURE as DEFAULT_WHEN_UNSURE,
)
from hjreach.artifact.records import (
    FORMAT_NAME as FORMAT_NAME,
)
from hjreach.artifact.records import (
    FORMAT_VERSION as FORMAT_VERSION,
)
from hjreach.artifact.records import (
    INTERPOLATIONS as INTERPOLATIONS,
)
from hjreach.artifact.records import (
    KNOWN_KINDS as KNOWN_KINDS,
)
from hjreach.artifact.records import Artifact as Artifact
from hjreach.artifact.records import SetSpec as SetSpec
from hjreach.artifact.records import Table as Table
from hjreach.grid import Grid as Grid

__all__ = [
    "DEFAULT_WHEN_UNSURE",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "INTERPOLATIONS",
    "KNOWN_KINDS",
    "Artifact",
    "Grid",
    "SetSpec",
    "Table",
    "read_artifact",
    "write_artifact",
]
