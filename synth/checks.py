"""Result records of well-formedness checks (`hjreach check`), shared by every pipeline."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CheckResult:
    """One pass/fail line of `hjreach check`: the property's name, the verdict and the figures behind it."""

    name: str
    passed: bool
    detail: str

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'}  {self.name}: {self.detail}"
