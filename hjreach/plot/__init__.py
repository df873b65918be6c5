"""Region plots for hjreach artifacts and run traces (matplotlib; never imported by `hjreach.rta`).

- `region_slice` / `plot_regions`: a 2D slice of an artifact's state space (two axes chosen by
  name, the others fixed by value, at the nearest node or interpolated) shaded as the SOTER paper's
  Figure 6: outside φ_safe, the TTF2D band (the DM switches to SC), φ_safe where the controller in
  charge keeps it, and φ_safer (the DM hands back to AC); the zero level sets as contours; the
  obstacles of a stored map on workspace slices.
- `plot_table`: a 2D slice of any one table's values (value, time-to-failure, control, bound).
- `isosurface`: a 3D view of one set over three axes (marching cubes, scikit-image).
- `trace_path` / `overlay_trace` / `plot_trace`: a run's trajectory from a `hjreach.rta.Trace` or an
  MCAP file, AC and SC segments in different colours, switch points marked.
- `flight_map` / `tracking_error` / `write_figures`: the quadrotor study's flight over the city map
  (SOTER Figure 8) and its tracking error against the TEB during SC episodes (`hjreach.plot.quad`).

matplotlib (and scikit-image for `isosurface`) are imported inside the functions, so importing
this package is cheap; `hjreach plot` (`hjreach.plot.cli`) is the command line.
"""

from __future__ import annotations

from typing import Any

_EXPORTS = {
    "RegionSlice": "hjreach.plot.regions",
    "region_slice": "hjreach.plot.regions",
    "plot_regions": "hjreach.plot.regions",
    "plot_table": "hjreach.plot.regions",
    "isosurface": "hjreach.plot.regions",
    "REGION_COLORS": "hjreach.plot.regions",
    "REGION_NAMES": "hjreach.plot.regions",
    "TracePath": "hjreach.plot.trace",
    "trace_path": "hjreach.plot.trace",
    "overlay_trace": "hjreach.plot.trace",
    "plot_trace": "hjreach.plot.trace",
    "AC_COLOR": "hjreach.plot.trace",
    "SC_COLOR": "hjreach.plot.trace",
    "flight_map": "hjreach.plot.quad",
    "tracking_error": "hjreach.plot.quad",
    "write_figures": "hjreach.plot.quad",
}

__all__ = [  # noqa: RUF022  (the names of _EXPORTS)
    "AC_COLOR",
    "REGION_COLORS",
    "REGION_NAMES",
    "RegionSlice",
    "SC_COLOR",
    "TracePath",
    "flight_map",
    "isosurface",
    "overlay_trace",
    "plot_regions",
    "plot_table",
    "plot_trace",
    "region_slice",
    "trace_path",
    "tracking_error",
    "write_figures",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'hjreach.plot' has no attribute {name!r}")
