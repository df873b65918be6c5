"""Result records of well-formedness checks (`hjreach check`), shared by every pipeline."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CheckResult:
    """One pass/fail line of `hjreach check`: the property's name, the verdict and the figures behind it.

    Audits (`synth.audit`) also fill `tried` (states rolled out) and `worst_slack` (the smallest
    phi_safe margin met, m; < 0 is a counterexample), so that tools can read the figures.
    """

    name: str
    passed: bool
    detail: str
    tried: int | None = None
    worst_slack: float | None = None

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'}  {self.name}: {self.detail}"
