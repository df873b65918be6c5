"""Provenance written into every artifact: the hjreach version and the git revision of the writer."""

from __future__ import annotations

from pathlib import Path


def _hjreach_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hjreach")
    except PackageNotFoundError:
        return "unknown"


def _git_revision() -> str:
    """`git rev-parse HEAD` of the hjreach source tree (+ "-dirty" if tracked files changed), or "unknown"."""
    import subprocess

    src = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        if rev.returncode != 0 or not rev.stdout.strip():
            return "unknown"
        out = rev.stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        if dirty.returncode == 0 and dirty.stdout.strip():
            out += "-dirty"
        return out
    except (OSError, subprocess.SubprocessError):
        return "unknown"
