"""Package-level guarantees: the runtime imports without jax; the CLI parses and refuses bad input."""

import subprocess
import sys

import numpy as np
import pytest

from hjreach.cli import main
from hjreach.sets import Ball, Box, set_from_dict


def _fresh(code: str) -> str:
    return subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout


def test_top_level_and_runtime_import_without_jax():
    out = _fresh(
        "import sys, hjreach, hjreach.rta, hjreach.sets, hjreach.errors; print('jax' in sys.modules)"
    )
    assert out.strip() == "False"


def test_lazy_reexport_resolves_solver_names():
    out = _fresh(
        "import hjreach, sys; g = hjreach.Grid; a = 'jax' in sys.modules; "
        "s = hjreach.solve; print(a, 'jax' in sys.modules, g.__name__, s.__name__)"
    )
    assert out.split() == ["False", "True", "Grid", "solve"]  # the grid is numpy; the solver is jax


def test_cli_help_lists_verbs(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for verb in ("synth", "info", "check", "demo", "campaign"):
        assert verb in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["synth", "quad10d", "--delta", "0"], "--delta must be a finite number > 0"),
        (["synth", "quad10d", "--delta", "-1"], "--delta must be a finite number > 0"),
        (["synth", "quad10d", "--delta", "nan"], "--delta must be a finite number > 0"),
    ],
)
def test_cli_refuses_bad_delta(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_refuses_unreadable_map(tmp_path, capsys):
    code = main(["synth", "quad10d", "--delta", "0.1", "--map", str(tmp_path / "missing.json")])
    assert code == 2
    err = capsys.readouterr().err
    assert "missing.json" in err and "not readable" in err


def test_box_ball_membership_and_implication():
    box = Box([-1, -2], [1, 2])
    assert box.contains([0.5, -2.0]) and not box.contains([1.1, 0.0])
    assert not box.contains([np.nan, 0.0])
    np.testing.assert_array_equal(box.contains(np.array([[0, 0], [3, 0]])), [True, False])
    inner = Ball([0, 0], 1.0)
    assert inner.is_subset_of(box)
    assert not Ball([0, 0], 1.5).is_subset_of(box)
    assert Box([-0.5, -0.5], [0.5, 0.5]).is_subset_of(inner)
    assert not Box([-0.8, -0.8], [0.8, 0.8]).is_subset_of(inner)  # corner at radius 1.13
    assert Ball([0.2, 0], 0.5).is_subset_of(Ball([0, 0], 0.7))
    assert not Ball([0.3, 0], 0.5).is_subset_of(Ball([0, 0], 0.7))
    assert set_from_dict(box.to_dict()) == box and set_from_dict(inner.to_dict()) == inner
    assert not box.is_subset_of(Box([-1], [1]))  # dimension mismatch is never an implication
