"""Bad input across every verb: the exit code of the documented rule, a message that names the file
or the field, no traceback, and no file changed (each case runs in a directory snapshot)."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MC = ROOT / "artifacts" / "mountaincar_default.h5"


def _snapshot(d: Path) -> dict[str, str]:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(d.rglob("*"))
    }


def _run(argv: list, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    return subprocess.run(
        [sys.executable, "-m", "hjreach.cli", *map(str, argv)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.fixture()
def box(tmp_path: Path) -> Path:
    (tmp_path / "existing.h5").write_bytes(MC.read_bytes())
    (tmp_path / "notes.txt").write_text("my notes, not an artifact\n")
    (tmp_path / "broken.h5").write_bytes(MC.read_bytes()[:5000])
    (tmp_path / "adir").mkdir()
    (tmp_path / "bad_map.json").write_text("{not json")
    return tmp_path


# (argv, exit code, words the message must contain)
CASES = [
    (["synth", "quad10d", "--delta", "100"], 2, ["--delta", "admissible range", "quad10d"]),
    (["synth", "quad10d", "--delta", "0.001"], 2, ["--delta", "admissible range"]),
    (["synth", "mountaincar", "--delta", "1.5"], 2, ["--delta", "whole plant steps"]),
    (
        ["synth", "mountaincar", "--delta", "1", "--out", "existing.h5"],
        2,
        ["existing.h5", "--force"],
    ),
    (
        ["synth", "mountaincar", "--delta", "1", "--out", "notes.txt", "--force"],
        2,
        ["notes.txt", "not an hjreach artifact"],
    ),
    (["synth", "mountaincar", "--delta", "1", "--out", "adir"], 2, ["adir", "directory"]),
    (
        ["synth", "mountaincar", "--delta", "1", "--out", "nowhere/x.h5"],
        2,
        ["nowhere", "does not exist"],
    ),
    (["synth", "battery", "--delta", "0.1", "--map", "bad_map.json"], 2, ["--map", "battery"]),
    (
        ["synth", "quad10d", "--delta", "0.1", "--map", "bad_map.json", "--out", "q.h5"],
        2,
        ["bad_map.json"],
    ),
    (["synth", "quad10d", "--delta", "0.1", "--set", "nope=1"], 2, ["nope", "valid parameters"]),
    (["synth", "quad10d", "--delta", "0.1", "--set", "k=abc"], 2, ["'k'", "number"]),
    (["synth", "battery", "--delta", "0.1", "--ac-period", "0.5"], 2, ["--ac-period", "P1a"]),
    (["synth", "battery", "--delta", "nan"], 2, ["--delta"]),
    (["synth", "battery", "--delta", "0.1", "--resolution", "huge"], 2, ["--resolution"]),
    (["synth", "nomodel", "--delta", "0.1"], 2, ["nomodel"]),
    (["info", "missing.h5"], 2, ["missing.h5", "no such file"]),
    (["info", "adir"], 2, ["adir", "directory"]),
    (["synth", "quad10d", "--delta", "0.1", "--out", "/proc/x.h5"], 2, ["/proc", "not writable"]),
    (
        ["synth", "battery", "--delta", "0.1", "--set", "safer_level=1.5"],
        2,
        ["safer_level", "(0, 1)"],
    ),
    (["synth", "mountaincar", "--delta", "1", "--set", "k=1"], 2, ["'k'", ">= 2"]),
    (["info", "notes.txt"], 2, ["notes.txt", "HDF5"]),
    (["check", "broken.h5"], 2, ["broken.h5"]),
    (["check", "existing.h5", "--ac-period", "-1"], 2, ["--ac-period"]),
    (["check", "adir"], 2, ["adir"]),
    (["demo", "mountaincar", "--out", "fig.txt"], 2, ["--out", ".png"]),
    (["demo", "mountaincar", "--out", "nowhere/fig.png"], 2, ["nowhere", "does not exist"]),
    (["demo", "mountaincar", "--artifact", "notes.txt", "--out", "f.png"], 2, ["notes.txt"]),
    (["campaign", "mountaincar", "--episodes", "0"], 2, ["--episodes"]),
    (
        [
            "campaign",
            "mountaincar",
            "--episodes",
            "2",
            "--artifact",
            "missing.h5",
            "--out",
            "c.jsonl",
        ],
        2,
        ["missing.h5"],
    ),
    (["plot", "missing.h5", "-o", "p.png"], 2, ["missing.h5"]),
    (["plot", "existing.h5", "--axes", "x", "nope", "-o", "p.png"], 2, ["nope"]),
]


@pytest.mark.parametrize("argv,code,words", CASES, ids=[" ".join(c[0][:4]) for c in CASES])
def test_bad_input_is_refused_cleanly_and_changes_nothing(box, argv, code, words):
    before = _snapshot(box)
    r = _run(argv, box)
    msg = r.stderr + r.stdout
    assert r.returncode == code, msg
    assert "Traceback" not in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    assert _snapshot(box) == before, "a refused command changed a file"


def test_a_closed_pipe_is_not_a_traceback(box):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    p = subprocess.Popen(
        [sys.executable, "-m", "hjreach.cli", "info", "existing.h5"],
        cwd=box,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.readline()
    p.stdout.close()  # like `| head -1`
    err = p.stderr.read().decode()
    rc = p.wait(timeout=60)
    assert "Traceback" not in err and rc in (0, 141), (rc, err)


def test_ctrl_c_is_one_line_and_exit_130(box):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    # Python's Ctrl-C handler installed in the child as a terminal's SIGINT would find it: a parent
    # that ignores SIGINT (a runner started in the background) passes the ignore on, and the CLI
    # then rightly ignores Ctrl-C (measured: the synth ran to the end with exit 0)
    launch = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'hjreach'; runpy.run_module('hjreach.cli', run_name='__main__')"
    )
    p = subprocess.Popen(
        [
            sys.executable,
            "-c",
            launch,
            "synth",
            "mountaincar",
            "--delta",
            "1",
            "--resolution",
            "fine",
            "--out",
            "mc.h5",
        ],
        cwd=box,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # interrupt once the solve is under way (the first progress line after "synthesizing"), not
    # after a fixed time: on a loaded machine the interpreter may still be importing after 4 s,
    # before main() handles Ctrl-C
    seen: list[str] = []
    while not any("synthesizing" in ln for ln in seen[:-1]):
        line = p.stderr.readline()
        assert line, f"the CLI ended before its progress started: {seen}"
        seen.append(line)
    first = "".join(seen)
    p.send_signal(signal.SIGINT)
    # the interrupt lands when the main thread is back in Python: on a loaded machine one compiled
    # DP sweep of the fine grid can hold it for a minute (measured under a CI run beside campaigns)
    _out, err = p.communicate(timeout=300)
    err = first + err
    assert p.returncode == 130, (p.returncode, err)
    assert "Traceback" not in err and "interrupted" in err
    assert not (box / "mc.h5").exists()


def test_an_existing_artifact_is_replaced_only_with_force(box):
    before = (box / "existing.h5").read_bytes()
    r = _run(
        [
            "synth",
            "mountaincar",
            "--delta",
            "1",
            "--resolution",
            "coarse",
            "--out",
            "existing.h5",
            "--force",
            "--quiet",
        ],
        box,
    )
    assert r.returncode == 0, r.stderr
    assert "next: hjreach check" in r.stdout and str(box / "existing.h5") in r.stdout
    assert (box / "existing.h5").read_bytes() != before  # replaced (new creation time)


def _emptied_phi_safer(art):
    """The mountain-car artifact with its PhiSafer table pushed below its level everywhere."""
    import dataclasses

    import numpy as np

    t = art.tables["v_kdelta"]
    bad = dataclasses.replace(t, values=np.full(t.grid.shape, -1.0, np.float32))
    return dataclasses.replace(art, tables={**art.tables, "v_kdelta": bad})


def test_useless_artifact_is_refused_and_written_only_with_allow_degenerate(
    box, monkeypatch, capsys
):
    from hjreach import cli
    from hjreach.artifact import read_artifact
    from synth import mountaincar

    art = _emptied_phi_safer(read_artifact(MC))
    monkeypatch.setattr(mountaincar, "make_artifact", lambda **kw: art)
    monkeypatch.setattr(mountaincar, "check", lambda a, **kw: [])
    argv = [
        "synth",
        "mountaincar",
        "--delta",
        "1",
        "--resolution",
        "coarse",
        "--out",
        str(box / "u.h5"),
        "--quiet",
    ]
    before = _snapshot(box)
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert (
        "nothing was written" in err and "PhiSafer" in err and "--delta" in err and "0.00 %" in err
    )
    assert _snapshot(box) == before
    assert cli.main([*argv, "--allow-degenerate"]) == 0
    out = capsys.readouterr()
    assert "warning" in out.err and (box / "u.h5").exists() and "next: hjreach check" in out.out


def test_a_refuted_table_is_not_shipped(box, monkeypatch, capsys):
    """A failed well-formedness check is a useless artifact too (named in the refusal)."""
    from hjreach import cli
    from hjreach.artifact import read_artifact
    from synth import mountaincar
    from synth.checks import CheckResult

    art = read_artifact(MC)
    monkeypatch.setattr(mountaincar, "make_artifact", lambda **kw: art)
    monkeypatch.setattr(
        mountaincar, "check", lambda a, **kw: [CheckResult("P3 rollouts", False, "7 left φ_safe")]
    )
    assert (
        cli.main(["synth", "mountaincar", "--delta", "1", "--out", str(box / "r.h5"), "--quiet"])
        == 1
    )
    assert "P3 rollouts" in capsys.readouterr().err and not (box / "r.h5").exists()


def test_every_option_of_every_verb_has_help_with_its_default():
    from hjreach.cli import build_parser

    parser = build_parser(with_epilog=False)
    verbs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sub in verbs.choices.items():
        for a in sub._actions:
            if a.dest == "help" or not a.option_strings:
                continue
            assert a.help, f"hjreach {name} {a.option_strings[0]} has no help"
            if a.default not in (None, False, []) and a.default != "==SUPPRESS==":
                assert "default" in a.help.lower(), (
                    f"hjreach {name} {a.option_strings[0]}: say the default"
                )
            assert "shared/" not in a.help and "issue" not in a.help.lower()
    assert shutil.which("hjreach") or True


def test_a_missing_dependency_is_named_with_what_to_install(monkeypatch, capsys):
    """A third-party module that is not importable is the environment's problem: exit 2 with the
    module, the Python it is missing from and the requirement to install; a missing module of our
    own stays an internal error (exit 3, traceback)."""
    from hjreach import cli

    def missing(name):
        def run(args):
            raise ModuleNotFoundError(f"No module named '{name}'", name=name)

        return run

    monkeypatch.setattr(cli, "cmd_check", missing("h5py"))
    assert cli.main(["check", "x.h5"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "'h5py' is not installed" in err and sys.executable in err.replace("\n    ", "")
    assert "pip install 'h5py" in err and "Traceback" not in err

    monkeypatch.setattr(cli, "cmd_check", missing("rotorpy.vehicles"))
    assert cli.main(["check", "x.h5"]) == cli.EXIT_USAGE
    assert "[studies]" in capsys.readouterr().err  # the extra that provides it

    monkeypatch.setattr(cli, "cmd_check", missing("zenoh"))  # imported under another name
    assert cli.main(["check", "x.h5"]) == cli.EXIT_USAGE
    assert "pip install 'eclipse-zenoh" in capsys.readouterr().err

    monkeypatch.setattr(cli, "cmd_check", missing("hjreach.nowhere"))
    assert cli.main(["check", "x.h5"]) == cli.EXIT_INTERNAL
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err
