"""HDF5 and JSON helpers shared by the artifact records: typed attribute reads that refuse with
ArtifactError naming the file, the field and the check."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hjreach.errors import ArtifactError, ConfigError


class _Invalid(ConfigError):
    """A record failed a format check; `check` names it (the reader turns it into ArtifactError)."""

    def __init__(self, check: str, field_name: str, problem: str):
        self.check = check
        super().__init__(field_name, problem)


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "to_dict"):
        return o.to_dict()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _to_json(field_name: str, obj: Any) -> str:
    try:
        return json.dumps(obj, default=_json_default, allow_nan=False, sort_keys=False)
    except (TypeError, ValueError) as e:
        raise _Invalid("bad attribute", field_name, f"not JSON serialisable: {e}") from None


def _normalise_json(field_name: str, obj: Any, *, want: type = dict) -> Any:
    """JSON round trip (tuples -> lists, numpy scalars -> Python) so that read == written."""
    out = json.loads(_to_json(field_name, obj))
    if not isinstance(out, want):
        raise _Invalid(
            "bad attribute",
            field_name,
            f"expected a JSON {want.__name__}, got {type(out).__name__}",
        )
    return out


def _str_tuple(field_name: str, v: Any) -> tuple[str, ...]:
    if isinstance(v, str):
        raise _Invalid(
            "bad grid", field_name, f"expected a sequence of names, got the string {v!r}"
        )
    out = tuple(v)
    if not all(isinstance(s, str) for s in out):
        raise _Invalid("bad grid", field_name, f"entries must be strings, got {list(out)!r}")
    return out


def _float(
    field_name: str,
    v: Any,
    *,
    check: str = "bad attribute",
    positive: bool = False,
    finite: bool = True,
) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise _Invalid(check, field_name, f"expected a number, got {v!r}") from None
    if math.isnan(f) or (finite and math.isinf(f)):
        raise _Invalid(check, field_name, f"must be finite, got {f}")
    if positive and not f > 0:
        raise _Invalid(check, field_name, f"must be > 0, got {f}")
    return f


def _checksum(values: np.ndarray) -> str:
    """SHA-256 (hex) of the values as little-endian float32 bytes in C order."""
    import hashlib  # imported on use: ~10 ms of the runtime's import budget

    return hashlib.sha256(np.ascontiguousarray(values, dtype="<f4").tobytes()).hexdigest()


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------------------------


def _attr(obj: Any, key: str, path: str | Path, where: str) -> Any:
    if key not in obj.attrs:
        raise ArtifactError(
            path, "missing attribute", f"{where}: required attribute '{key}' is absent"
        )
    try:
        return obj.attrs[key]
    except (OSError, ValueError, TypeError) as e:
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' cannot be read ({e})"
        ) from None


def _read_str(obj: Any, key: str, path: str | Path, where: str) -> str:
    v = _attr(obj, key, path, where)
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if not isinstance(v, str):
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' must be a string, got {v!r}"
        )
    return v


def _read_json(obj: Any, key: str, path: str | Path, where: str, *, want: type) -> Any:
    s = _read_str(obj, key, path, where)
    try:
        v = json.loads(s)
    except json.JSONDecodeError as e:
        raise ArtifactError(
            path, "bad JSON", f"{where}: attribute '{key}' is not valid JSON ({e}): {s[:80]!r}"
        ) from None
    if not isinstance(v, want):
        raise ArtifactError(
            path,
            "bad JSON",
            f"{where}: attribute '{key}' must be a JSON {want.__name__}, got {s[:80]!r}",
        )
    return v


def _read_scalar(obj: Any, key: str, path: str | Path, where: str, *, finite: bool = True) -> float:
    v = _attr(obj, key, path, where)
    if isinstance(v, np.ndarray) and v.shape in ((), (1,)):
        v = v.reshape(())[()]
    if not isinstance(v, (float, int, np.floating, np.integer)) or isinstance(v, (bool, np.bool_)):
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' must be a number, got {v!r}"
        )
    f = float(v)
    if math.isnan(f) or (finite and math.isinf(f)):
        raise ArtifactError(
            path, "bad attribute", f"{where}: attribute '{key}' must be finite, got {f}"
        )
    return f


def _read_array(obj: Any, key: str, path: str | Path, where: str) -> np.ndarray:
    v = _attr(obj, key, path, where)
    a = np.atleast_1d(np.asarray(v))
    if a.ndim != 1 or a.dtype.kind not in "fiub":
        raise ArtifactError(
            path, "bad grid", f"{where}: attribute '{key}' must be a 1-D numeric array, got {v!r}"
        )
    return a


# ---------------------------------------------------------------------------------------------
# provenance
# ---------------------------------------------------------------------------------------------
