"""The `hjreach` command line: synth, info and check end to end, exit codes, refusals before solving,
and each `check` line failing on a file built to violate it."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from hjreach import cli
from hjreach.artifact import read_artifact, write_artifact

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = {m: ROOT / "artifacts" / f"{m}_default.h5" for m in ("battery", "mountaincar")}


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main([str(a) for a in argv])
        except SystemExit as exc:  # argparse refusals
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def verdict(text: str, name: str) -> bool | None:
    """True/False if `hjreach check` printed a PASS/FAIL line for check `name`, None if none."""
    for line in text.splitlines():
        if line.startswith(f"PASS  {name}: "):
            return True
        if line.startswith(f"FAIL  {name}: "):
            return False
    return None


def rewrite(src: Path, dst: Path, *, tables: dict | None = None, **fields) -> Path:
    """Write a copy of an artifact with some root fields and tables replaced (a violating file)."""
    art = read_artifact(src)
    new_tables = dict(art.tables)
    for name, changes in (tables or {}).items():
        new_tables[name] = dataclasses.replace(art.tables[name], **changes)
    return write_artifact(dst, dataclasses.replace(art, tables=new_tables, **fields))


# ------------------------------------------------------------------------------- synth, info, check


@pytest.mark.slow  # fast subset under 5 min (measured 418 s with it, 2026-12-22)
def test_synth_info_check_mountaincar(tmp_path):
    out = tmp_path / "mc.h5"
    rc, stdout, err = run(
        ["synth", "mountaincar", "--delta", 1, "--resolution", "coarse", "--out", out]
    )
    assert rc == 0 and out.is_file(), err
    assert f"wrote {out}" in stdout
    assert "it/s" in err or "sweep" in err  # the DP's progress bar
    art = read_artifact(out)
    assert art.command.startswith("hjreach ") and art.params["resolution"] == "coarse"
    rc, stdout, _ = run(["info", out])
    assert (
        rc == 0 and stdout.startswith("OK  ") and "'mountaincar'" in stdout and "φ_safe" in stdout
    )
    rc, stdout, _ = run(["check", out])
    assert rc == 0 and stdout.rstrip().endswith("0 failed")
    for name in (
        "P1a AC period <= delta",
        "nested PhiSafer ⊂ ¬TTF2D ⊂ φ_safe",
        "margins (nearest-node cells, exact values)",
    ):
        assert verdict(stdout, name) is True, name


@pytest.fixture(scope="module")
def quad(tmp_path_factory):
    """`hjreach synth quad10d --delta 0.1 --resolution coarse` (with its progress bars)."""
    out = tmp_path_factory.mktemp("cli") / "quad.h5"
    rc, stdout, err = run(
        ["synth", "quad10d", "--delta", 0.1, "--resolution", "coarse", "--out", out]
    )
    assert rc == 0, err
    return out, stdout, err


@pytest.mark.slow
def test_quad_synth_shows_progress_with_eta_and_info_shows_the_tebs(quad):
    out, stdout, err = quad
    assert "max_cost to convergence" in err and "brt (" in err  # progress of tracking and reach
    assert "\r" not in err and "%)" in err  # a non-terminal gets plain lines with the share done
    assert "still working" in err or "stopped at" in err  # no silent stretch, early stops said
    assert "TEB x/y" in stdout
    rc, text, _ = run(["info", out])
    art = read_artifact(out)
    assert rc == 0
    for what in (
        "FaSTrack planner padding",
        "hand-over level c",
        "TEB used",
        f"{art.scalars['teb_xy']:.3f} m",
        f"{art.scalars['planner_padding_xy']:.3f} m",
    ):
        assert what in text, what


@pytest.mark.slow
def test_quad_check_lines_fail_on_a_file_built_to_violate_them(quad, tmp_path):
    from synth.margins import float32_term

    src = quad[0]
    art = read_artifact(src)
    e = art.tables["v_2delta_planar_error_bound"]
    node = "v_2delta_planar_nodes" if "v_2delta_planar_nodes" in art.tables else "v_2delta_planar"
    half = np.asarray(e.values, float) / 2
    grown = art.tables["v_kdelta_vertical"].values + 2.0
    bad = rewrite(
        src,
        tmp_path / "bad_quad.h5",
        scalars={**art.scalars, "teb_z": 0.01},  # TEB z understated: below any tracking error
        tables={
            # PhiSafer (vertical) claims 2 m more than the solve: P3 vertical
            # (with the float32 margin of the new values, so that only P3 can object)
            "v_kdelta_vertical": {"values": grown, "margin": float32_term(grown).value},
            # the same raw V_2Delta shipped with half its error bound: margins planar (on the
            # node table the DM's cell table derives from)
            node: {"values": art.tables[node].values + half},
            "v_2delta_planar_error_bound": {"values": half},
        },
    )
    rc, stdout, _ = run(["check", bad])
    assert rc == 1
    for name in (
        "P3 vertical rollouts",
        "P3 vertical per-cell bound",
        "margins planar",
        "TEB z level",
    ):
        assert verdict(stdout, name) is False, name
    for name in (
        "P1a AC period <= delta",
        "P3 planar rollouts",
        "P3 planar per-cell bound",
        "margins vertical",
        "TEB x/y level",
    ):
        assert verdict(stdout, name) is True, name


# ------------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("delta", ["0", "-0.1", "nan", "abc"])
def test_bad_delta_is_refused(delta, tmp_path):
    rc, _, err = run(["synth", "mountaincar", "--delta", delta, "--out", tmp_path / "x.h5"])
    assert rc == 2 and "--delta must be" in err


@pytest.mark.parametrize("model", ["quad10d", "battery", "mountaincar"])
def test_unknown_parameter_is_refused_listing_the_valid_ones(model, tmp_path):
    rc, _, err = run(
        [
            "synth",
            model,
            "--delta",
            1 if model == "mountaincar" else 0.1,
            "--set",
            "nope=1",
            "--out",
            tmp_path / "x.h5",
        ]
    )
    assert rc == 2 and "unknown parameter 'nope'" in err and "valid parameters" in err
    assert not (tmp_path / "x.h5").exists()


def test_unknown_parameter_preset_is_refused_naming_the_known_ones(tmp_path):
    rc, _, err = run(
        ["synth", "quad10d", "--delta", 0.1, "--preset", "nope", "--out", tmp_path / "x.h5"]
    )
    assert rc == 2 and "no parameter preset 'nope'" in err and "rotorpy" in err
    rc, _, err = run(
        ["synth", "battery", "--delta", 0.1, "--preset", "rotorpy", "--out", tmp_path / "y.h5"]
    )
    assert rc == 2 and "its presets: none" in err
    assert not (tmp_path / "x.h5").exists() and not (tmp_path / "y.h5").exists()


def test_parameter_preset_values_and_their_recorded_source():
    from synth.quad10d.config import DEFAULT_PARAMS, SPEC, parameter_source

    pre = SPEC.param_presets["rotorpy"]
    merged = {**DEFAULT_PARAMS, **SPEC.preset_values("rotorpy")}
    assert merged["d1"] == pre.values["d1"] != DEFAULT_PARAMS["d1"]
    assert parameter_source(merged).startswith("preset rotorpy: fitted to RotorPy")
    # --set on top of a preset is recorded as an override of it
    assert "overrides {'k': 4}" in parameter_source({**merged, "k": 4})
    assert parameter_source(dict(DEFAULT_PARAMS)).startswith("defaults")


@pytest.mark.parametrize(
    "item, problem",
    [
        ("k=2.5", "whole number"),
        ("k=three", "expects a number"),
        ("cliff=inf", "must be finite"),
        ("cliff", "name=value"),
    ],
)
def test_badly_typed_parameters_are_refused(item, problem, tmp_path):
    rc, _, err = run(
        ["synth", "mountaincar", "--delta", 1, "--set", item, "--out", tmp_path / "x.h5"]
    )
    assert rc == 2 and problem in err


def test_bad_maps_are_refused_naming_the_file(tmp_path):
    missing = tmp_path / "missing.json"
    rc, _, err = run(
        ["synth", "quad10d", "--delta", 0.1, "--map", missing, "--out", tmp_path / "x.h5"]
    )
    assert rc == 2 and "missing.json" in err and "not readable" in err
    broken = tmp_path / "broken.json"
    broken.write_text('{"bounds": {"min": [0, 0, 0], "max": [10, 10')
    rc, _, err = run(
        ["synth", "quad10d", "--delta", 0.1, "--map", broken, "--out", tmp_path / "x.h5"]
    )
    assert rc == 2 and "broken.json" in err and "not valid JSON" in err
    wrong = tmp_path / "wrong.json"
    wrong.write_text(
        json.dumps(
            {
                "bounds": {"min": [0, 0, 0], "max": [10, 10, 5]},
                "obstacles": [{"min": [1, 1, 0], "max": [0, 2, 1]}],
            }
        )
    )
    rc, _, err = run(
        ["synth", "quad10d", "--delta", 0.1, "--map", wrong, "--out", tmp_path / "x.h5"]
    )
    assert rc == 2 and "wrong.json" in err and "obstacles[0]" in err
    rc, _, err = run(
        ["synth", "mountaincar", "--delta", 1, "--map", wrong, "--out", tmp_path / "x.h5"]
    )
    assert rc == 2 and "no map" in err
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("model", ["quad10d", "battery", "mountaincar"])
def test_a_grid_that_does_not_fit_in_memory_is_refused(model, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "_available_memory_bytes", lambda: 64 * 2**20)
    rc, _, err = run(
        [
            "synth",
            model,
            "--delta",
            1 if model == "mountaincar" else 0.1,
            "--resolution",
            "fine",
            "--out",
            tmp_path / "x.h5",
        ]
    )
    assert rc == 2 and "GiB is available" in err and "coarser preset" in err


def test_memory_estimates_grow_with_the_preset():
    for model in cli.MODELS:
        mod = cli._pipeline(model)
        sizes = [mod.estimate_memory(resolution=r) for r in ("coarse", "default", "fine")]
        assert sizes[0] < sizes[1] <= sizes[2], model


def test_info_and_check_refuse_a_corrupt_file(tmp_path):
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(SHIPPED["battery"].read_bytes()[:4000])
    for verb in ("info", "check"):
        rc, _, err = run([verb, bad])
        assert rc == 2 and "truncated.h5" in err and "artifact check" in err


# ------------------------------------------------------------------------------- each check line fails


def _battery_violations(art):
    s = art.scalars
    phi = art.tables["phi_safe"]
    vk = art.tables["v_kdelta"]
    low = {"phi_safer": dataclasses.replace(vk.sets["phi_safer"], level=0.005)}
    return {
        "P1a AC period <= delta": ({"ac_period": 0.2}, []),
        "cost* = P_max·2Δ/E": ({"scalars": {**s, "cost_star": 0.5 * s["cost_star"]}}, []),
        "T_max(h_max) ≥ simulated slowest landing, ≤ closed-form bound": (
            {"scalars": {**s, "T_max": 0.5 * s["T_max_lower_bound"]}},
            [],
        ),
        "P3: safer_level - cost* > T_max(h_max)": ({"scalars": {**s, "safer_level": 0.005}}, []),
        "nested φ_safer ⊂ ¬TTF2D ⊂ φ_safe": ({}, [("v_kdelta", {"sets": low})]),
        "margins (interpolation along h + float32)": (
            {},
            [("phi_safe", {"margin": 0.0 * phi.margin})],
        ),
        "AC period covered by the margins": (
            {},
            [],
        ),  # a module period above the recorded one (argv)
    }


def _mountaincar_violations(art):
    vk, ctl = art.tables["v_kdelta"], art.tables["control"]
    return {
        "P1a SC period <= delta": ({"sc_period": 2.0}, []),
        "nested PhiSafer ⊂ ¬TTF2D ⊂ φ_safe": ({}, [("v_kdelta", {"values": vk.values + 1000.0})]),
        "P3 rollouts: Reach(PhiSafer, *, 2Δ) ⊂ φ_safe": (
            {},
            [("v_kdelta", {"values": vk.values + 1000.0})],
        ),
        "P3 per-cell bound (forward interval reach, 2Δ steps)": (
            {},
            [("v_kdelta", {"values": vk.values + 1000.0})],
        ),
        "P2a/P2b SC rollouts: φ_safe → goal without falling": (
            {},
            [("control", {"values": -ctl.values})],
        ),
        "margins (nearest-node cells, exact values)": (
            {},
            [("v_2delta", {"interpolation": "multilinear"})],
        ),
        "SC period = 1 step": ({}, []),
    }


_EXTRA_ARGV = {
    "AC period covered by the margins": ["--ac-period", "0.05"],
    "SC period = 1 step": ["--sc-period", "2"],
}


@pytest.mark.parametrize(
    "model, violations",
    [("battery", _battery_violations), ("mountaincar", _mountaincar_violations)],
)
def test_each_check_line_fails_on_a_file_built_to_violate_it(model, violations, tmp_path):
    src = SHIPPED[model]
    rc, stdout, _ = run(["check", src])
    assert rc == 0, stdout
    art = read_artifact(src)
    cases = violations(art)
    for name in set(cases) - set(_EXTRA_ARGV):
        assert verdict(stdout, name) is True, f"{name} is not a check line of a good file"
    for i, (name, (fields, tabs)) in enumerate(cases.items()):
        bad = rewrite(src, tmp_path / f"bad{i}.h5", tables=dict(tabs), **fields)
        rc, stdout, _ = run(["check", bad, *_EXTRA_ARGV.get(name, [])])
        assert rc == 1 and verdict(stdout, name) is False, f"{name}:\n{stdout}"


def test_check_full_reaches_the_fuller_search_or_says_there_is_none(monkeypatch):
    rc, out, _ = run(["check", SHIPPED["mountaincar"], "--full"])
    assert rc == 0 and "note: --full: the mountaincar checks have no fuller search" in out
    rc, out, _ = run(["check", SHIPPED["mountaincar"], "--full", "--json"])
    doc = json.loads(out)
    assert rc == 0 and doc["full"] is False and "no fuller search" in doc["note"]

    import synth.quad10d
    from synth.checks import CheckResult

    seen = []

    def spy(art, *, ac_period=None, sc_period=None, full=False):
        seen.append(full)
        return [CheckResult("spy", True, f"full={full}")]

    monkeypatch.setattr(synth.quad10d, "check", spy)
    quad = ROOT / "artifacts" / "quad10d_default.h5"
    for argv, want in (([], False), (["--full"], True)):
        rc, out, _ = run(["check", quad, *argv])
        assert rc == 0 and f"full={want}" in out and "note:" not in out
    assert seen == [False, True]


@pytest.mark.parametrize("stacks", ["rta,ghost", ",", "sc,"])
def test_campaign_stacks_are_checked_by_the_campaign_config(stacks, tmp_path):
    """`--stacks` is only split by the parser; the one check (`CampaignConfig`) names the option,
    and a list the scenario does not run (mountaincar has no SC alone) is refused before any run."""
    out = tmp_path / "c.jsonl"
    rc, _, err = run(["campaign", "mountaincar", "--episodes", 1, "--stacks", stacks, "--out", out])
    assert rc == 2 and ("--stacks" in err or "runs the stacks" in err), err
    assert not out.exists()
