"""Parameter overrides shared by every pipeline: DEFAULT_PARAMS merged with `--set`/`params`.

One place decides what an override may be: a known name, and a value of its default's type (an
int default takes whole numbers only, a float default any finite number; strings from the command
line are parsed the same way). Range checks that depend on the model stay in each pipeline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from hjreach.errors import ConfigError


def _coerce(model: str, name: str, default: Any, value: Any) -> Any:
    where = f"{model} parameter {name!r}"
    if isinstance(value, bool):
        raise ConfigError(where, f"expects a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(where, f"expects a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ConfigError(where, f"must be finite, got {value!r}")
    if isinstance(default, int):
        if number != int(number):
            raise ConfigError(where, f"expects a whole number, got {value!r}")
        return int(number)
    return number


def merge_params(
    model: str, defaults: Mapping[str, Any], given: Mapping[str, Any] | None
) -> dict[str, Any]:
    """`defaults` overridden by `given`; unknown names raise ConfigError listing the valid ones."""
    out = dict(defaults)
    for name, value in dict(given or {}).items():
        if name not in defaults:
            raise ConfigError(
                f"{model} parameter {name!r}",
                f"unknown parameter {name!r}; valid parameters: {', '.join(sorted(defaults))}",
            )
        out[name] = _coerce(model, name, defaults[name], value)
    return out
