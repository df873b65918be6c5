"""`hjreach plot FILE [--table NAME] [--axes A B [C]] [--at name=value ...] [--trace TRACE] -o out.png`.

- no --table: the regions of the artifact's sets over two state axes (default: the first two);
- --table NAME: that table's values over two of its axes (a table that encodes sets over state
  axes is shown as regions, with its grid as the raster when --resolution nodes);
- three --axes: a 3D isosurface of one set (--set, default ttf2d/phi_safer/phi_safe);
- --trace FILE.mcap: the run's trajectory over the regions (AC and SC segments, switches).

matplotlib is imported when the verb runs, so `hjreach --help` stays fast. Bad input raises
`hjreach.errors.ConfigError` naming the option or the file.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from hjreach.errors import ConfigError

_FORMATS = ("png", "pdf", "svg")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the `plot` verb on an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "plot",
        help="plot an artifact's regions, a table slice, an isosurface or a trace overlay",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", help="artifact (.h5)")
    p.add_argument("--table", help="plot this table (default: the regions of the artifact's sets)")
    p.add_argument("--axes", nargs="+", metavar="AXIS", help="two axis names (three: isosurface)")
    p.add_argument(
        "--at",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="fix an axis at a value (default: the middle of its range)",
    )
    p.add_argument(
        "--method",
        choices=("nearest", "interpolate"),
        default="nearest",
        help="fixed axes: each table's nearest node (default) or interpolated",
    )
    p.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        dest="ranges",
        help="window of a plotted axis (regions only)",
    )
    p.add_argument(
        "--resolution",
        default=None,
        help="raster: 'nodes' (one cell per table node) or points per axis (regions)",
    )
    p.add_argument("--set", dest="set_name", help="the set an isosurface shows")
    p.add_argument("--channel", help="channel of a control table")
    p.add_argument(
        "--no-margins",
        action="store_true",
        help="compare values with the bare levels (default: with the margins, as the DM)",
    )
    p.add_argument(
        "--trace", help="an MCAP trace (Trace.to_mcap, hjreach campaign --replay --mcap)"
    )
    p.add_argument("--trace-topic", help="the state topic in the trace (default: 'state')")
    p.add_argument("--module", help="the RTA module whose mode colours the trace")
    p.add_argument("-o", "--out", required=True, help="output image (.png, .pdf or .svg)")
    p.add_argument("--dpi", type=int, default=130, help="resolution of a PNG (default 130)")
    p.set_defaults(func=cmd_plot)
    return p


def _pairs(items: list[str], field: str) -> dict[str, str]:
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(field, f"expected NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k or k in out:
            raise ConfigError(field, f"{'empty' if not k else 'repeated'} name in {item!r}")
        out[k] = v.strip()
    return out


def _number(field: str, name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(field, f"{name}={text!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(field, f"{name}={text!r} must be finite")
    return v


def cmd_plot(args: argparse.Namespace) -> int:
    """Run `hjreach plot`; prints what was drawn (region shares) and the output path."""
    path = Path(args.file)
    if not path.is_file():
        raise ConfigError("FILE", "no such file", source=path)
    out = Path(args.out)
    if out.suffix.lower().lstrip(".") not in _FORMATS:
        raise ConfigError(
            "--out",
            f"the image must end in {', '.join('.' + f for f in _FORMATS)}, got {out.name!r}",
        )
    if not out.parent.is_dir():
        raise ConfigError("--out", f"directory {out.parent} does not exist", source=out)
    if args.trace is not None and not Path(args.trace).is_file():
        raise ConfigError("--trace", "no such file", source=args.trace)
    at = {k: _number("--at", k, v) for k, v in _pairs(args.at, "--at").items()}
    lims = {}
    for k, v in _pairs(args.ranges, "--range").items():
        lo, sep, hi = v.partition(":")
        if not sep:
            raise ConfigError("--range", f"expected NAME=LO:HI, got {k}={v!r}")
        lims[k] = (_number("--range", k, lo), _number("--range", k, hi))
    resolution: Any = args.resolution
    if resolution is not None and resolution != "nodes":
        try:
            resolution = int(resolution)
        except ValueError:
            raise ConfigError(
                "--resolution", f"'nodes' or an integer, got {resolution!r}"
            ) from None
    if args.dpi < 20 or args.dpi > 1200:
        raise ConfigError("--dpi", f"must be in [20, 1200], got {args.dpi}")

    try:
        import matplotlib
    except ImportError as exc:
        raise ImportError("hjreach plot needs matplotlib: pip install 'hjreach[plot]'") from exc

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hjreach.plot.regions import _loaded, isosurface, plot_regions, plot_table

    la = _loaded(path)
    margins = not args.no_margins
    axes = args.axes
    if axes is not None and len(axes) not in (2, 3):
        raise ConfigError("--axes", f"give two axis names (three for an isosurface), got {axes}")
    summary = ""
    if axes is not None and len(axes) == 3:
        if args.trace:
            raise ConfigError("--trace", "a trace is drawn on a 2D slice, not on an isosurface")
        ax, iso = isosurface(
            la, args.set_name, axes, at, table=args.table, method=args.method, margins=margins
        )
        summary = (
            f"isosurface of {iso.set_name} (table {iso.table}) over {list(iso.axes)}: "
            f"{len(iso.faces)} triangles, enclosed volume {iso.volume:.4g}"
        )
    else:
        if args.set_name:
            raise ConfigError("--set", "only with three --axes (an isosurface)")
        t = la.tables.get(args.table) if args.table else None
        if args.table and t is None:
            raise ConfigError("--table", f"no table {args.table!r}; tables: {list(la.tables)}")
        regions = t is None or (bool(t.sets) and all(a in la.axes for a in t.grid.axes))
        if regions:
            if args.channel:
                raise ConfigError("--channel", "only for a control table")
            kw = {
                "table": args.table,
                "method": args.method,
                "resolution": resolution,
                "lims": lims,
                "margins": margins,
            }
            if args.trace:
                from hjreach.plot.trace import plot_trace

                ax, tp = plot_trace(
                    args.trace, la, axes, at, topic=args.trace_topic, module=args.module, **kw
                )
                summary = (
                    f"trace: {len(tp.times)} samples of {tp.topic!r}, module {tp.module!r}, "  # None: no RTA
                    f"{len(tp.switches)} switches, {tp.time_in_ac():.4g} s under the AC; "
                )
                sl_shares = _shares(la, axes, at, kw)
            else:
                ax, sl = plot_regions(la, axes, at, **kw)
                sl_shares = sl.shares()
            summary += "region shares of the slice: " + ", ".join(
                f"{k} {v:.1%}" for k, v in sl_shares.items()
            )
        else:
            if args.trace or lims or args.no_margins:
                which = "--trace" if args.trace else ("--range" if lims else "--no-margins")
                raise ConfigError(
                    which,
                    f"only for region plots; table {args.table!r} encodes no sets over state axes",
                )
            ax, ts = plot_table(
                la,
                args.table,
                axes,
                at,
                channel=args.channel,
                method=args.method,
                resolution=resolution if resolution is not None else "nodes",
            )
            import numpy as np

            f = ts.values[np.isfinite(ts.values)]
            summary = (
                f"table {ts.table} over {list(ts.axes)}: {ts.values.size} cells, values "
                f"[{f.min():.4g}, {f.max():.4g}]"
                if f.size
                else f"table {ts.table}: no finite values"
            )
    ax.figure.savefig(out, dpi=args.dpi, bbox_inches="tight")
    plt.close(ax.figure)
    print(summary)
    print(f"wrote {out}")
    return 0


def _shares(la: Any, axes: Any, at: Any, kw: dict) -> dict[str, float]:
    from hjreach.plot.regions import region_slice

    return region_slice(la, axes, at, **kw).shares()


__all__ = ["add_parser", "cmd_plot"]
