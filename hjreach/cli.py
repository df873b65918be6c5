"""The `hjreach` command line: short verbs over the library.

    hjreach synth {quad10d,battery,mountaincar} --delta D [--out PATH] [--resolution R] ...
    hjreach info FILE
    hjreach check FILE [--ac-period P --sc-period P]
    hjreach demo mountaincar [--out fig.png]
    hjreach campaign mountaincar --episodes N [--workers K] [--seed S] [--out results.jsonl]

Heavy imports (jax, the pipelines, matplotlib) happen inside the verb that needs them, so `--help`
and `info` stay fast. Input is validated before any minutes are spent; errors name the problem.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from hjreach.errors import ConfigError, HjreachError

RESOLUTIONS = ("coarse", "default", "fine")
MODELS = ("quad10d", "battery", "mountaincar")  # = synth.pipeline.PIPELINES (a test holds them equal)


def _pipeline(model: str):
    """The pipeline module `synth.<model>` (its top level imports no jax)."""
    from synth import pipeline

    return pipeline.get(model)


def _positive(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {text!r}")
        return value

    return parse


def _parse_sets(model: str, items: Sequence[str], defaults: dict) -> dict:
    """`--set name=value` pairs -> the overrides, parsed and refused (unknown name, wrong type) by
    the pipelines' one rule (`synth._params.merge_params`)."""
    from synth._params import merge_params

    given: dict = {}
    for item in items:
        if "=" not in item:
            raise ConfigError("--set", f"expected name=value, got {item!r}")
        name, text = item.split("=", 1)
        given[name.strip()] = text.strip()
    merged = merge_params(model, defaults, given)
    return {name: merged[name] for name in given}


def _available_memory_bytes() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def cmd_synth(args: argparse.Namespace) -> int:
    if args.map is not None:
        map_path = Path(args.map)
        if not map_path.is_file() or not os.access(map_path, os.R_OK):
            raise ConfigError("--map", "file does not exist or is not readable", source=map_path)
    from synth.pipeline import validate_run

    pipeline = _pipeline(args.model)
    run = validate_run(pipeline.SPEC, delta=args.delta, ac_period=args.ac_period, sc_period=args.sc_period,
                       resolution=args.resolution, map_file=args.map)
    params = _parse_sets(args.model, args.set or [], pipeline.SPEC.defaults)
    # every pipeline estimates its peak memory from the preset (and map) before anything is solved;
    # the estimate also validates the parameters and parses the map
    need = pipeline.estimate_memory(resolution=args.resolution, params=params, map_file=args.map)
    avail = _available_memory_bytes()
    if avail is not None and need > avail:
        raise ConfigError("--resolution", f"the {args.resolution} grids need about {need / 2**30:.1f} GiB "
                          f"but only {avail / 2**30:.1f} GiB is available; use a coarser preset")
    out = Path(args.out) if args.out else Path(f"{args.model}_delta{args.delta:g}.h5")
    if out.parent and not out.parent.exists():
        raise ConfigError("--out", f"directory {out.parent} does not exist", source=out)
    from hjreach.solver import enable_compilation_cache

    enable_compilation_cache()
    command = "hjreach " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    path = pipeline.synthesize(delta=run.delta, out=out, resolution=run.resolution, params=params,
                               ac_period=run.ac_period, sc_period=run.sc_period, map_file=run.map_file,
                               progress=not args.quiet, command=command)
    print(f"wrote {path}")
    return 0


def _describe(path: Path) -> str:
    from hjreach.artifact import read_artifact

    art = read_artifact(path)
    lines = [f"{path}: hjreach artifact, model {art.model}",
             f"  delta {art.delta:g}, AC period {art.ac_period:g}, SC period {art.sc_period:g}",
             f"  made by: {art.command or '(unknown)'}",
             f"  input set (Reach ranged over): {art.input_set}"]
    for key in sorted(art.meta):
        lines.append(f"  {key}: {art.meta[key]}")
    if art.scalars:
        lines.append("  scalars: " + ", ".join(f"{k}={v:.6g}" for k, v in sorted(art.scalars.items())))
    lines.append("  parameters: " + ", ".join(f"{k}={v}" for k, v in sorted(art.params.items())))
    for name, table in art.tables.items():
        g = table.grid
        axes = ", ".join(f"{a}[{lo:g},{hi:g}]x{n}{' periodic' if p else ''} ({u})"
                         for a, u, lo, hi, n, p in zip(g.axes, g.units, g.lo, g.hi, g.shape, g.periodic))
        lines.append(f"  table {name} ({table.kind}): {axes}")
        for set_name, spec in table.sets.items():
            op = "<=" if spec.holds == "le" else ">"
            lines.append(f"    set {set_name}: value {op} {spec.level:g}  ({spec.description})")
        lines.append(f"    margin {table.margin:.4g}: {table.margin_source}")
    try:
        summary = getattr(_pipeline(art.model), "summary", None)
    except (ConfigError, ImportError):
        summary = None
    if summary is not None:
        lines.append(summary(art))
    return "\n".join(lines)


def cmd_info(args: argparse.Namespace) -> int:
    print(_describe(Path(args.file)))
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from hjreach.artifact import read_artifact
    from synth.checks import CheckResult

    art = read_artifact(Path(args.file))
    results: list[CheckResult] = []
    for role, recorded, given in (("AC", art.ac_period, args.ac_period), ("SC", art.sc_period, args.sc_period)):
        results.append(CheckResult(f"P1a {role} period <= delta", recorded <= art.delta + 1e-12,
                                   f"recorded {role} period {recorded:g}, delta {art.delta:g}"))
        if given is not None:
            results.append(CheckResult(f"{role} period covered by margins", given <= recorded + 1e-12,
                                       f"module {role} period {given:g}, margins assume {recorded:g}"))
    pipeline = _pipeline(art.model)
    results += pipeline.check(art, ac_period=args.ac_period, sc_period=args.sc_period)
    for r in results:
        print(r.line())
    failed = [r for r in results if not r.passed]
    print(f"{len(results) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


def cmd_demo(args: argparse.Namespace) -> int:
    from hjreach.studies import STUDIES

    demo = importlib.import_module(STUDIES[args.model])
    demo.main(args)
    return 0


def cmd_campaign(args: argparse.Namespace) -> int:
    campaign = importlib.import_module("hjreach.studies.campaign")
    return int(campaign.main(args) or 0)


def _synth_epilog() -> str:
    """Each model's admissible delta, presets and parameters with units and defaults (from the
    pipelines' specs; no solver is imported)."""
    lines = []
    for model in MODELS:
        spec = _pipeline(model).SPEC
        lo, hi = spec.delta_range
        lines.append(f"{model}: {spec.title}")
        lines.append(f"  delta in [{lo:g}, {hi:g}] {spec.time_unit}; presets: "
                     + "; ".join(f"{k} ({v})" for k, v in spec.presets.items()))
        for name, prm in spec.params.items():
            lines.append(f"  --set {name}={prm.default:g}  [{prm.unit}] {prm.help}")
    return "\n".join(lines)


def build_parser(with_epilog: bool = True) -> argparse.ArgumentParser:
    from hjreach import __version__

    parser = argparse.ArgumentParser(prog="hjreach", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"hjreach {__version__}")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")

    s = verbs.add_parser("synth", help="synthesize the DM's tables for a model into an .h5 artifact",
                         description="Solve the reachability problems of a model for DM period delta and "
                                     "write one artifact. Grid presets per model are listed in "
                                     "artifacts/FORMAT.md (section Presets): coarse (tests, < 60 s), "
                                     "default (minutes on 2 cores), fine (benchmarks).",
                         epilog=_synth_epilog() if with_epilog else None, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("model", choices=MODELS)
    s.add_argument("--delta", type=_positive("--delta"), required=True,
                   help="DM period (seconds; plant steps for mountaincar)")
    s.add_argument("--out", help="output file (default: <model>_delta<D>.h5)")
    s.add_argument("--resolution", default="default", choices=RESOLUTIONS)
    s.add_argument("--map", help="workspace map JSON (quad10d; default artifacts/maps/city.json)")
    s.add_argument("--ac-period", type=_positive("--ac-period"), default=None,
                   help="AC period the margins assume (default 0.01 s; 1 step for mountaincar)")
    s.add_argument("--sc-period", type=_positive("--sc-period"), default=None,
                   help="SC period the margins assume (default 0.01 s; 1 step for mountaincar)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a model parameter")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_synth)

    i = verbs.add_parser("info", help="summarize what is in an artifact")
    i.add_argument("file")
    i.set_defaults(func=cmd_info)

    c = verbs.add_parser("check", help="run the well-formedness checks (P1a, P3, TEB, margins)")
    c.add_argument("file")
    c.add_argument("--ac-period", type=_positive("--ac-period"))
    c.add_argument("--sc-period", type=_positive("--sc-period"))
    c.set_defaults(func=cmd_check)

    d = verbs.add_parser("demo", help="run a case study and write its figure")
    d.add_argument("model", choices=("mountaincar",))
    d.add_argument("--artifact", help="artifact to use (default: the shipped one)")
    d.add_argument("--out", default="mountaincar_rta.png", help="figure path (PNG)")
    d.set_defaults(func=cmd_demo)

    k = verbs.add_parser("campaign", help="fault-injection campaign over randomized episodes")
    k.add_argument("model", choices=("mountaincar",))
    k.add_argument("--episodes", type=int, default=100)
    k.add_argument("--workers", type=int, default=1)
    k.add_argument("--seed", type=int, default=0)
    k.add_argument("--out", default="campaign.jsonl", help="results file (JSON lines; resumed if present)")
    k.add_argument("--artifact", help="artifact to use (default: the shipped one)")
    k.add_argument("--replay", type=int, metavar="EPISODE", help="replay one episode instead")
    k.add_argument("--mcap", help="with --replay: write the episode's trace to this MCAP file")
    k.add_argument("--quiet", action="store_true")
    k.set_defaults(func=cmd_campaign)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # the synth epilog reads every pipeline's spec (numpy imports): only `synth --help` needs it
    parser = build_parser(with_epilog="synth" in argv and ("-h" in argv or "--help" in argv))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except HjreachError as exc:
        print(f"hjreach {args.verb}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
