"""Reading and writing whole artifact files: atomic writes, verified reads."""

from __future__ import annotations

import os
from pathlib import Path

from hjreach.artifact.records import Artifact
from hjreach.errors import ArtifactError, ConfigError

# ---------------------------------------------------------------------------------------------
# public entry points
# ---------------------------------------------------------------------------------------------


def write_artifact(path: str | Path, artifact: Artifact, *, compress: bool = True) -> Path:
    """Write `artifact` to `path` atomically (a crash never leaves a partial file); returns the path.

    The file is written to a temporary name in the same directory, flushed and fsync'ed, then moved
    over `path` with `os.replace`. compress: gzip level 4 + shuffle on tables above 1024 entries.
    """
    import tempfile

    import h5py

    if not isinstance(artifact, Artifact):
        raise ConfigError("artifact", f"expected an Artifact, got {type(artifact).__name__}")
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ArtifactError(path, "write", f"directory {directory} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            artifact.write(f, compress=compress)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; an artifact is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def read_artifact(path: str | Path, *, required_tables: tuple[str, ...] = ()) -> Artifact:
    """Read and verify an artifact; every array is loaded into memory before the file is closed.

    Raises ArtifactError(path, check, detail) naming the first failed check: "open" (missing, not
    HDF5, truncated), "wrong format", "unsupported version", "missing attribute", "bad attribute",
    "bad JSON", "missing group", "missing table", "unlisted table", "missing dataset", "bad grid",
    "bad set", "bad table", "bad margin", "shape mismatch", "non-finite values", "read table data",
    "checksum mismatch".
    """
    import h5py

    path = Path(path)
    if path.is_dir():
        raise ArtifactError(path, "open", "is a directory, not an artifact file")
    if not path.is_file():
        raise ArtifactError(path, "open", "no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ArtifactError(
            path, "open", f"not a readable HDF5 file (truncated or not HDF5): {e}"
        ) from None
    try:
        with f:
            return Artifact.read(f, path, tuple(required_tables))
    except ArtifactError:
        raise
    except Exception as e:  # noqa: BLE001  (h5py's errors on a damaged or odd file vary: refuse them all)
        raise ArtifactError(path, "read", f"the file is damaged: {type(e).__name__}: {e}") from None
