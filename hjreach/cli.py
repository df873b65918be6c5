"""The `hjreach` command line: short verbs over the library.

    hjreach synth MODEL --delta D [--out PATH] [--force] [--resolution R] [--preset NAME] [--set NAME=VALUE ...] [--devices N]
    hjreach info FILE [--json]
    hjreach check FILE [--ac-period P --sc-period P] [--json] [--full]
    hjreach plot FILE [--table NAME] [--axes A B] [--at NAME=VALUE ...] [--trace TRACE] -o out.png
    hjreach demo STUDY [--out fig.png]
    hjreach campaign STUDY --episodes N [--workers K] [--seed S] [--out results.jsonl]
    hjreach train-shield --seeds N [--intervention-cost C] [--json out.json]
    hjreach tune-delta MODEL --deltas 1,2,4 [--resolution R] [--preset NAME] [--episodes N] [--scheduler ADDR]

Exit codes: 0 ok; 1 a check failed (or synthesis made a useless artifact); 2 usage or input
error (the message names the option or file); 3 internal error (a bug: the traceback is printed);
130 interrupted (Ctrl-C); 141 the output pipe was closed (`hjreach info F | head`).

Heavy imports (jax, the pipelines' solvers, matplotlib) happen inside the verb that needs them, so
`--help` and `info` stay fast. Input is validated before any minutes are spent.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import shlex
import shutil
import sys
import textwrap
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hjreach.errors import ConfigError, HjreachError

RESOLUTIONS = ("coarse", "default", "fine")
MODELS = (
    "quad10d",
    "battery",
    "mountaincar",
)  # = synth.pipeline.PIPELINES (a test holds them equal)
DEMOS = ("mountaincar", "quad10d")
# = studies.campaign.SCENARIOS
CAMPAIGNS = ("mountaincar", "quad10d", "battery", "patrol", "planner", "exploration")

EXIT_OK, EXIT_CHECK, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPT, EXIT_PIPE = 130, 141


def _pipeline(model: str):
    """The pipeline module `synth.<model>` (its top level imports no jax)."""
    from synth import pipeline

    return pipeline.get(model)


def _width() -> int:
    return max(60, min(shutil.get_terminal_size((100, 24)).columns, 120))


def _wrap(text: str, indent: str = "", first: str | None = None) -> str:
    first = indent if first is None else first
    return textwrap.fill(
        text,
        width=_width(),
        initial_indent=first,
        subsequent_indent=indent + "  ",
        break_long_words=True,
        break_on_hyphens=False,
    )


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


def _count(name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} must be a whole number, got {text!r}"
            ) from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {text!r}")
        return value

    return parse


def _stacks(text: str) -> tuple[str, ...]:
    """`--stacks rta,ac,sc` -> its names; `CampaignConfig` refuses an unknown or empty list."""
    return tuple(t.strip() for t in text.split(",") if t.strip())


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


# ------------------------------------------------------------------------------------- output paths
def _is_artifact(path: Path) -> bool:
    try:
        import h5py

        with h5py.File(path, "r") as f:
            return f.attrs.get("format") == "hjreach-artifact"
    except (OSError, ValueError):
        return False


def check_output_path(
    path: Path, *, force: bool, option: str = "--out", what: str = "artifact"
) -> Path:
    """Refuse, before any work, an output that cannot be written or would silently replace a file.

    A directory, a missing or read-only parent, a read-only file, an existing file without
    `force`, and (for artifacts) an existing file that is not an hjreach artifact even with `force`
    are refused with ConfigError naming the file."""
    path = Path(path).expanduser()
    if path.is_dir():
        raise ConfigError(option, "is a directory; give a file name", source=path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(option, f"directory {parent} does not exist", source=path)
    try:  # a real write: os.access says yes to root on read-only mounts and /proc
        import tempfile

        with tempfile.NamedTemporaryFile(dir=parent, prefix=f".{path.name}.", suffix=".probe"):
            pass
    except OSError as e:
        raise ConfigError(
            option, f"directory {parent} is not writable ({e.strerror})", source=path
        ) from None
    if path.exists():
        if not force:
            raise ConfigError(
                option, "exists; pass --force to replace it (nothing was written)", source=path
            )
        if what == "artifact" and not _is_artifact(path):
            raise ConfigError(
                option,
                "exists and is not an hjreach artifact; refusing to replace it even with --force",
                source=path,
            )
        if not os.access(path, os.W_OK):
            raise ConfigError(option, "exists and is not writable", source=path)
    return path.resolve()


# ------------------------------------------------------------------------------------------- synth
def _shares_line(shares: dict) -> str:
    def pct(v):
        return "n/a" if v is None else f"{100 * v:.1f} %"

    return (
        f"φ_safe {pct(shares['phi_safe'])} of the tables' box; of φ_safe: PhiSafer (hand back) "
        f"{pct(shares['phi_safer'])}, TTF2D band (switch to SC) {pct(shares['ttf2d_band'])}"
    )


def assess(art: Any, spec: Any, checks: list, shares: dict | None = None) -> list[str]:
    """Why an artifact is useless (empty if it is not): failed well-formedness checks, an empty or
    too small φ_safe or PhiSafer (the pipeline's declared minimum shares), naming the lever."""
    from hjreach.rta.lookup import LoadedArtifact

    problems = [f"check failed: {r.name}: {r.detail}" for r in checks if not r.passed]
    if shares is None:
        shares = LoadedArtifact(art).region_shares()
    ps, pr = shares["phi_safe"], shares["phi_safer"]
    levers = dict(spec.levers)
    if ps is not None and ps < spec.min_phi_safe_share:
        problems.append(
            f"φ_safe covers {100 * ps:.2f} % of the tables' box, below {spec.name}'s minimum "
            f"{100 * spec.min_phi_safe_share:g} %"
            + (f"; it is set by {levers['phi_safe']}" if "phi_safe" in levers else "")
        )
    elif pr is not None and pr < spec.min_phi_safer_share:
        problems.append(
            f"PhiSafer (hand back to the AC) is {100 * pr:.2f} % of φ_safe, below {spec.name}'s "
            f"minimum {100 * spec.min_phi_safer_share:g} %: the AC would rarely get control"
            + (f"; it is set by {levers['phi_safer']}" if "phi_safer" in levers else "")
        )
    return problems


def _summary_lines(art: Any, shares: dict, wall: float, path: Path | None) -> list[str]:
    lines = [_shares_line(shares)]
    sc = art.scalars
    names = [("teb_xy", "x/y"), ("teb_z", "z")]
    tebs = [f"{label} {sc[k]:.3g} m" for k, label in names if k in sc]
    if tebs:
        audited = [
            f"{label} {sc[k + '_audited']:.3g} m" for k, label in names if k + "_audited" in sc
        ]
        lines.append(
            "TEB "
            + ", ".join(tebs)
            + (f" (largest error the audit reached: {', '.join(audited)})" if audited else "")
        )
    margins = [
        (n, t.margin)
        for n, t in art.tables.items()
        if any(s.when_unsure is not None for s in t.sets.values())
    ]
    if margins:
        lines.append("margins " + ", ".join(f"{n} {m:.3g}" for n, m in margins))
    only = [n for n, t in art.tables.items() if "certified_only" in t.attrs]
    if only:
        lines.append(
            f"certified-only (no convergence order observed; only proven cells granted, FORMAT.md): "
            f"{', '.join(only)}"
        )
    lines.append(f"time {wall:.1f} s")
    if path is not None:
        lines.append(f"next: hjreach check {shlex.quote(str(path))}")
    return lines


def _sharding(devices: int):
    """``--devices N``: the `Sharding` every solve of the pipeline uses (None for 1). On CPU the
    N devices are made here, before jax starts (`hjreach.solver.sharding.request_cpu_devices`)."""
    if devices is None or devices == 1:
        return None
    from hjreach.solver.sharding import Sharding, request_cpu_devices

    request_cpu_devices(devices)
    return Sharding(devices=devices)


def cmd_synth(args: argparse.Namespace) -> int:
    from synth.pipeline import validate_run

    pipeline = _pipeline(args.model)
    spec = pipeline.SPEC
    run = validate_run(
        spec,
        delta=args.delta,
        ac_period=args.ac_period,
        sc_period=args.sc_period,
        resolution=args.resolution,
        map_file=args.map,
    )
    params = {
        **spec.preset_values(getattr(args, "preset", None)),
        **_parse_sets(args.model, args.set or [], spec.defaults),
    }
    resolve = getattr(pipeline, "resolve_params", None)
    if (
        resolve is not None
    ):  # the pipeline's own rules on the values (ranges, k >= 2, ...), up front
        resolve(params)
    out = Path(args.out) if args.out else Path.cwd() / f"{args.model}_delta{run.delta:g}.h5"
    out = check_output_path(out, force=args.force)
    # every pipeline estimates its peak memory from the preset (and map) before anything is solved
    need = pipeline.estimate_memory(resolution=run.resolution, params=params, map_file=run.map_file)
    avail = _available_memory_bytes()
    if avail is not None and need > avail:
        raise ConfigError(
            "--resolution",
            f"the {run.resolution} grids need about {need / 2**30:.1f} GiB "
            f"but only {avail / 2**30:.1f} GiB is available; use a coarser preset",
        )
    sharded = _sharding(getattr(args, "devices", 1))  # before anything starts jax's backends
    from hjreach import progress
    from hjreach.artifact import write_artifact
    from hjreach.rta.lookup import LoadedArtifact
    from hjreach.solver import enable_compilation_cache
    from hjreach.solver.sharding import use_sharding

    enable_compilation_cache()
    command = "hjreach " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    show = not args.quiet
    if show:
        on = f", {sharded.devices} devices" if sharded is not None else ""
        progress.say(
            f"synthesizing {args.model} (delta {run.delta:g} {spec.time_unit}, {run.resolution}"
            f"{on}) -> {out}"
        )
    t0 = time.perf_counter()
    with progress.heartbeat(f"synth {args.model}", enabled=show), use_sharding(sharded):
        art = pipeline.make_artifact(
            delta=run.delta,
            resolution=run.resolution,
            params=params,
            ac_period=run.ac_period,
            sc_period=run.sc_period,
            map_file=run.map_file,
            progress=show,
            command=command,
        )
        if show:
            progress.say("checking the artifact (well-formedness, region sizes)")
        checks = pipeline.check(art, ac_period=run.ac_period, sc_period=run.sc_period)
        shares = LoadedArtifact(art).region_shares()
        problems = assess(art, spec, checks, shares)
    wall = time.perf_counter() - t0
    if problems and not args.allow_degenerate:
        print(
            f"hjreach synth: the {args.model} artifact is not usable; nothing was written at {out}",
            file=sys.stderr,
        )
        for p in problems:
            print(_wrap(p, "  ", "  - "), file=sys.stderr)
        print(_wrap("(pass --allow-degenerate to write it anyway)", "  "), file=sys.stderr)
        for line in _summary_lines(art, shares, wall, None):
            print(_wrap(line, "  "), file=sys.stderr)
        return EXIT_CHECK
    path = Path(write_artifact(out, art))
    if problems:
        print(
            f"hjreach synth: warning: wrote a degenerate artifact (--allow-degenerate): {path}",
            file=sys.stderr,
        )
        for p in problems:
            print(_wrap(p, "  ", "  - "), file=sys.stderr)
    print(f"wrote {path}")
    for line in _summary_lines(art, shares, wall, path):
        print(_wrap(line, "  "))
    return EXIT_OK


# -------------------------------------------------------------------------------------------- info
def _round(v: Any) -> Any:
    if isinstance(v, float):
        return float(f"{v:.6g}")
    if isinstance(v, list):
        return [_round(x) for x in v]
    return v


def _set_text(d: dict) -> str:
    kind = d.get("kind", d.get("type", "set"))
    rest = {k: v for k, v in d.items() if k not in ("kind", "type", "topic")}
    body = ", ".join(f"{k} {json.dumps(_round(v), separators=(',', ':'))}" for k, v in rest.items())
    topic = f" on topic '{d['topic']}'" if "topic" in d else ""
    return f"{kind} {body}{topic}"


def _short(v: Any, room: int) -> str:
    s = v if isinstance(v, str) else json.dumps(v, separators=(", ", ": "), ensure_ascii=False)
    return s if len(s) <= room else s[: max(room - 1, 10)] + "…"


def _describe(path: Path) -> tuple[list[str], dict]:
    from hjreach.artifact import read_artifact

    art = read_artifact(path)
    unit = "steps" if art.time_unit == "step" else "s"
    step = f" (a plant step is {art.plant_step:g} s at run time)" if art.plant_step else ""
    lines = [
        _wrap(
            f"OK  {path}: hjreach artifact for '{art.model}' (format {art.meta.get('format_version')}, "
            "verified: checksums, shapes, sets)",
            "  ",
            "",
        ),
        (
            f"  delta {art.delta:g} {unit}, AC period {art.ac_period:g} {unit}, SC period "
            f"{art.sc_period:g} {unit}{step}"
        ),
        _wrap(f"made by: {art.command or '(unknown)'}", "  ", "  "),
        _wrap(f"input set (Reach ranged over): {_set_text(dict(art.input_set))}", "  ", "  "),
        _wrap("state axes: " + ", ".join(art.state_axes), "  ", "  "),
    ]
    for key in sorted(art.meta):
        lines.append(f"  {key}: {_short(art.meta[key], _width() - len(key) - 6)}")
    if art.scalars:
        lines.append(
            _wrap(
                "scalars: " + ", ".join(f"{k}={v:.6g}" for k, v in sorted(art.scalars.items())),
                "  ",
                "  ",
            )
        )
    lines.append(
        _wrap(
            "parameters: " + ", ".join(f"{k}={v}" for k, v in sorted(art.params.items())),
            "  ",
            "  ",
        )
    )
    for name, table in art.tables.items():
        g = table.grid
        axes = ", ".join(
            f"{a} [{lo:g}, {hi:g}] x{n}{' periodic' if p else ''} ({u})"
            for a, u, lo, hi, n, p in zip(g.axes, g.units, g.lo, g.hi, g.shape, g.periodic)
        )
        lines.append(_wrap(f"table {name} ({table.kind}): {axes}", "  ", "  "))
        for set_name, spec in table.sets.items():
            op = "<=" if spec.holds == "le" else ">"
            lines.append(
                _wrap(
                    f"set {set_name}: value {op} {spec.level:g} ({spec.description})",
                    "      ",
                    "    ",
                )
            )
        lines.append(_wrap(f"margin {table.margin:.4g}: {table.margin_source}", "      ", "    "))
    try:
        summary = getattr(_pipeline(art.model), "summary", None)
    except (ConfigError, ImportError):
        summary = None
    if summary is not None:
        for line in summary(art).splitlines():
            lines.append(_wrap(line.strip(), "  ", "  ") if len(line) > _width() else line)
    doc = {
        "file": str(path),
        "model": art.model,
        "format_version": art.meta.get("format_version"),
        "delta": art.delta,
        "time_unit": art.time_unit,
        "plant_step": art.plant_step,
        "ac_period": art.ac_period,
        "sc_period": art.sc_period,
        "command": art.command,
        "input_set": dict(art.input_set),
        "state_axes": list(art.state_axes),
        "scalars": dict(art.scalars),
        "params": dict(art.params),
        "meta": {k: v for k, v in art.meta.items()},
        "tables": {
            n: {
                "kind": t.kind,
                "grid": t.grid.to_dict(),
                "margin": t.margin,
                "margin_source": t.margin_source,
                "sets": {s: v.to_dict() for s, v in t.sets.items()},
            }
            for n, t in art.tables.items()
        },
    }
    return lines, doc


def cmd_info(args: argparse.Namespace) -> int:
    lines, doc = _describe(Path(args.file))
    print(json.dumps(doc, indent=1, default=str) if args.json else "\n".join(lines))
    return EXIT_OK


# ------------------------------------------------------------------------------------------- check
def cmd_check(args: argparse.Namespace) -> int:
    from hjreach.artifact import read_artifact
    from synth.checks import CheckResult

    path = Path(args.file)
    art = read_artifact(path)
    unit = "steps" if art.time_unit == "step" else "s"
    # one period per role for every line: the module's (given) or the one the margins assumed
    periods = {"AC": args.ac_period or art.ac_period, "SC": args.sc_period or art.sc_period}
    results: list[CheckResult] = []
    for role, recorded in (("AC", art.ac_period), ("SC", art.sc_period)):
        p = periods[role]
        results.append(
            CheckResult(
                f"P1a {role} period <= delta",
                p <= art.delta * (1 + 1e-12),
                f"{role} period {p:g} {unit}, delta {art.delta:g} {unit}",
            )
        )
        results.append(
            CheckResult(
                f"{role} period covered by the margins",
                p <= recorded * (1 + 1e-12),
                f"{role} period {p:g} {unit}, the margins assume at most {recorded:g} {unit}",
            )
        )
    pipeline = _pipeline(art.model)
    kw: dict = {}
    note = None
    if getattr(args, "full", False):
        import inspect

        if "full" in inspect.signature(pipeline.check).parameters:
            kw["full"] = True
        else:
            note = f"--full: the {art.model} checks have no fuller search; it changes nothing"
    results += pipeline.check(art, ac_period=periods["AC"], sc_period=periods["SC"], **kw)
    failed = [r for r in results if not r.passed]
    if note is not None and not args.json:
        print(f"note: {note}")
    if args.json:
        print(
            json.dumps(
                {
                    "file": str(path),
                    "passed": not failed,
                    "full": bool(kw.get("full")),
                    "note": note,
                    "ac_period": periods["AC"],
                    "sc_period": periods["SC"],
                    "checks": [
                        {"name": r.name, "passed": r.passed, "detail": r.detail} for r in results
                    ],
                },
                indent=1,
            )
        )
        return EXIT_CHECK if failed else EXIT_OK
    if failed:
        print(
            f"FAIL  {path}: {len(failed)} of {len(results)} checks failed: "
            + "; ".join(r.name for r in failed)
        )
    else:
        print(
            f"PASS  {path}: all {len(results)} checks passed (AC period {periods['AC']:g} {unit}, "
            f"SC period {periods['SC']:g} {unit})"
        )
    for r in sorted(results, key=lambda r: r.passed):
        print(_wrap(f"{r.name}: {r.detail}", "      ", "FAIL  " if not r.passed else "PASS  "))
    print(f"{len(results) - len(failed)} passed, {len(failed)} failed")
    return EXIT_CHECK if failed else EXIT_OK


# ---------------------------------------------------------------------------------- demo, campaign
def cmd_demo(args: argparse.Namespace) -> int:
    from hjreach.studies import STUDIES

    out = check_output_path(Path(args.out), force=True, option="--out", what="figure")
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ConfigError("--out", "the figure must end in .png, .pdf or .svg", source=out)
    args.out = str(out)
    demo = importlib.import_module(STUDIES[args.model])
    return int(getattr(demo, "demo_main", demo.main)(args) or 0)


def cmd_campaign(args: argparse.Namespace) -> int:
    campaign = importlib.import_module("hjreach.studies.campaign")
    return int(campaign.main(args) or 0)


def cmd_train_shield(args: argparse.Namespace) -> int:
    from hjreach.studies.shield.train import run

    return int(run(args) or 0)


def cmd_tune_delta(args: argparse.Namespace) -> int:
    from hjreach.studies.tune import run

    return int(run(args) or 0)


def _synth_epilog() -> str:
    """Each model's admissible delta, presets and parameters with units and defaults (from the
    pipelines' specs; no solver is imported)."""
    lines = []
    for model in MODELS:
        spec = _pipeline(model).SPEC
        lo, hi = spec.delta_range
        lines.append(f"{model}: {spec.title}")
        lines.append(
            _wrap(f"delta in [{lo:g}, {hi:g}] {spec.time_unit}: {spec.delta_reason}", "    ", "  ")
        )
        lines.append(
            _wrap(
                "presets: " + "; ".join(f"{k} ({v})" for k, v in spec.presets.items()), "    ", "  "
            )
        )
        for name, prm in spec.params.items():
            lines.append(
                _wrap(f"--set {name}={prm.default:g} [{prm.unit}] {prm.help}", "      ", "  ")
            )
    return "\n".join(lines)


def build_parser(with_epilog: bool = True) -> argparse.ArgumentParser:
    from hjreach import __version__

    parser = argparse.ArgumentParser(
        prog="hjreach",
        description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"hjreach {__version__}")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")

    s = verbs.add_parser(
        "synth",
        help="synthesize the DM's tables for a model into an .h5 artifact",
        description="Solve the reachability problems of a model for DM period delta, check "
        "the result and write one artifact. Presets: coarse (tests, < 60 s), "
        "default (minutes on 2 cores), fine (benchmarks).",
        epilog=_synth_epilog() if with_epilog else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("model", choices=MODELS, help="which pipeline")
    s.add_argument(
        "--delta",
        type=_positive("--delta"),
        required=True,
        help="DM period: seconds (quad10d, battery) or plant steps (mountaincar); each model's "
        "admissible range is listed below",
    )
    s.add_argument("--out", help="output file (default: ./<model>_delta<D>.h5, printed in full)")
    s.add_argument(
        "--force",
        action="store_true",
        help="replace an existing artifact at --out (default: refuse)",
    )
    s.add_argument(
        "--allow-degenerate",
        action="store_true",
        help="write an artifact that fails its checks or has an empty/tiny PhiSafer (default: refuse)",
    )
    s.add_argument(
        "--resolution",
        default="default",
        choices=RESOLUTIONS,
        help="grid preset (default: default)",
    )
    s.add_argument("--map", help="workspace map JSON (quad10d only; default: the shipped city map)")
    s.add_argument(
        "--ac-period",
        type=_positive("--ac-period"),
        default=None,
        help="AC period the margins assume, in the model's time unit (default 0.01 s; 1 step "
        "for mountaincar)",
    )
    s.add_argument(
        "--sc-period",
        type=_positive("--sc-period"),
        default=None,
        help="SC period the margins assume, in the model's time unit (default 0.01 s; 1 step "
        "for mountaincar)",
    )
    s.add_argument(
        "--preset",
        default=None,
        metavar="NAME",
        help="a named parameter set of the model (quad10d: rotorpy, the model fitted to RotorPy's "
        "crazyflie); --set overrides it (default: the model's defaults)",
    )
    s.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a model parameter (repeatable; names, units and defaults below)",
    )
    s.add_argument(
        "--devices",
        type=_count("--devices"),
        default=1,
        metavar="N",
        help="split every solve's grid over N devices (GPUs; on CPU, N host devices are made "
        "before jax starts); each solve cuts its longest axis that N blocks fit (default: 1)",
    )
    s.add_argument(
        "--quiet", action="store_true", help="no progress output (default: progress on stderr)"
    )
    s.set_defaults(func=cmd_synth)

    i = verbs.add_parser("info", help="summarize what is in an artifact")
    i.add_argument("file", help="an .h5 artifact")
    i.add_argument(
        "--json", action="store_true", help="one JSON document instead of text (default: text)"
    )
    i.set_defaults(func=cmd_info)

    c = verbs.add_parser("check", help="run the well-formedness checks (P1a, P3, TEB, margins)")
    c.add_argument("file", help="an .h5 artifact")
    c.add_argument(
        "--ac-period",
        type=_positive("--ac-period"),
        help="the module's AC period, in the artifact's time unit (default: the recorded one)",
    )
    c.add_argument(
        "--sc-period",
        type=_positive("--sc-period"),
        help="the module's SC period, in the artifact's time unit (default: the recorded one)",
    )
    c.add_argument(
        "--json", action="store_true", help="one JSON document instead of text (default: text)"
    )
    c.add_argument(
        "--full",
        action="store_true",
        help="the fuller counterexample search where the model has one (quad10d: 4x the states, "
        "two-switch adversaries at every hold boundary, 8x the worst states; several minutes)",
    )
    c.set_defaults(func=cmd_check)

    try:
        from hjreach.plot.cli import add_parser as add_plot_parser
    except ImportError:  # pragma: no cover - the plot package ships with hjreach
        add_plot_parser = None
    if add_plot_parser is not None:
        add_plot_parser(verbs)

    d = verbs.add_parser("demo", help="run a case study, print its comparison and write its figure")
    d.add_argument("model", choices=DEMOS, help="which study")
    d.add_argument("--artifact", help="artifact to use (default: the shipped one)")
    d.add_argument(
        "--out", default=None, help="figure path, .png/.pdf/.svg (default: <study>_rta.png)"
    )
    d.set_defaults(func=cmd_demo)

    k = verbs.add_parser("campaign", help="fault-injection campaign over randomized episodes")
    k.add_argument("model", choices=CAMPAIGNS, help="which study")
    k.add_argument(
        "--episodes", type=_count("--episodes"), default=100, help="episodes in all (default 100)"
    )
    k.add_argument(
        "--workers", type=_count("--workers"), default=1, help="worker processes (default 1)"
    )
    k.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    k.add_argument(
        "--out",
        default="campaign.jsonl",
        help="results file, JSON lines; resumed if it exists (default campaign.jsonl)",
    )
    k.add_argument("--artifact", help="artifact to use (default: the shipped one)")
    k.add_argument(
        "--stacks",
        type=_stacks,
        default=None,
        metavar="LIST",
        help="stacks to run per episode, comma-separated, of rta,ac,sc (default rta,ac; sc, the "
        "SC alone, where the study has it: battery, patrol); on an existing --out, the stacks its "
        "episodes lack are run and added to them",
    )
    k.add_argument(
        "--replay", type=int, metavar="EPISODE", help="replay one episode instead (default: run)"
    )
    k.add_argument("--mcap", help="with --replay: write the episode's trace to this MCAP file")
    k.add_argument(
        "--quiet", action="store_true", help="no progress output (default: progress on stderr)"
    )
    k.set_defaults(func=cmd_campaign)

    from hjreach.studies.shield import add_arguments as shield_arguments

    t = verbs.add_parser(
        "train-shield",
        help="safe exploration: train the mountain-car policy with and "
        "without the RTA shield and compare",
    )
    shield_arguments(t)
    t.set_defaults(func=cmd_train_shield)

    from hjreach.studies.tune import add_arguments as tune_arguments

    u = verbs.add_parser(
        "tune-delta",
        help="choose delta from evidence: synthesize, check and run a short "
        "fault campaign per delta, in parallel on Dask",
    )
    tune_arguments(u)
    u.set_defaults(func=cmd_tune_delta)
    return parser


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null so the interpreter's final flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


_OWN_PACKAGES = frozenset({"hjreach", "synth", "dynamics"})
#: the requirements whose import name is not their distribution's name
_IMPORT_TO_DIST = {"zenoh": "eclipse-zenoh", "skimage": "scikit-image"}


def _missing_module(name: str) -> str:
    """What to install for a third-party module that is not importable: the project's requirement
    that provides it (and its extra) when the installed metadata names one."""
    import re
    from importlib.metadata import PackageNotFoundError, requires

    top = name.split(".")[0]
    want = _IMPORT_TO_DIST.get(top, top).replace("-", "_").lower()
    hint = "install the project with its extras (pip install -e '.[all]')"
    try:
        reqs = requires("hjreach") or []
    except PackageNotFoundError:
        reqs = []
    for req in reqs:
        dist, _, marker = req.partition(";")
        base = re.match(r"[A-Za-z0-9_.\-]+", dist.strip())
        if base is None or base.group(0).replace("-", "_").lower() != want:
            continue
        extra = re.search(r"extra\s*==\s*['\"]([^'\"]+)", marker)
        hint = f"pip install '{dist.strip()}'" + (
            f" (or the project's extra: pip install -e '.[{extra.group(1)}]')" if extra else ""
        )
        break
    return f"the module '{top}' is not installed in this Python ({sys.executable}); {hint}"


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # the synth epilog reads every pipeline's spec (numpy imports): only `synth --help` needs it
    parser = build_parser(with_epilog="synth" in argv and ("-h" in argv or "--help" in argv))
    args = parser.parse_args(argv)
    if getattr(args, "verb", None) == "demo" and args.out is None:
        args.out = f"{args.model}_rta.png"
    try:
        return args.func(args)
    except HjreachError as exc:
        print(_wrap(f"hjreach {args.verb}: error: {exc}", "  ", ""), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"hjreach {args.verb}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPT
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_PIPE
    except ModuleNotFoundError as exc:
        if exc.name is None or exc.name.split(".")[0] in _OWN_PACKAGES:
            return _internal_error(args.verb)  # our own module missing: a packaging bug
        print(
            _wrap(f"hjreach {args.verb}: error: {_missing_module(exc.name)}", "  ", ""),
            file=sys.stderr,
        )
        return EXIT_USAGE
    except Exception:  # noqa: BLE001 - a bug: say so, with the traceback, and a distinct code
        return _internal_error(args.verb)


def _internal_error(verb: str) -> int:
    traceback.print_exc()
    print(
        f"hjreach {verb}: internal error (a bug in hjreach, not in your input); "
        "please report it with the traceback above",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
