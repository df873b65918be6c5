"""The mountain-car comparison table and Figure 10 (same as `hjreach demo mountaincar`).

    python examples/mountaincar/compare.py [--artifact artifacts/mountaincar_default.h5] [--out figure10.png]

Runs the learned AC alone, the table SC alone and the RTA module (AC + SC + DM from the artifact)
on gymnasium's MountainCarContinuous-v0 with the cliff, from the fixed starts of
`hjreach.studies.mountaincar.scenario.comparison_starts`, prints the table and writes the figure.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hjreach.resources import data_file
from hjreach.studies.mountaincar.scenario import run_demo


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--artifact", type=Path, default=data_file("mountaincar_default.h5"))
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("figure10.png"))
    ap.add_argument(
        "--weights", type=Path, default=None, help="AC weights (default: the shipped ones)"
    )
    args = ap.parse_args(argv)
    run_demo(args.artifact, args.out, weights=args.weights)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
