"""Safe exploration study (SOTER appendix B): cross-entropy training of the mountain-car policy on
the cliff env, with and without the RTA shield (`python -m hjreach.studies.shield.train`).

`add_arguments` declares the study's command-line options without importing gymnasium (so a CLI
can build its parser cheaply); `hjreach.studies.shield.train.run(args)` runs it.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of the comparison. Search options left out (None) take `TrainConfig`'s values
    (hjreach/studies/mountaincar/train.py: 25 iterations, population 40, elite 8, 5 starts per
    candidate, 400 steps, 100 evaluation episodes)."""
    ap.add_argument(
        "--seeds", type=int, default=3, help="number of seeds, trained each way (default 3)"
    )
    ap.add_argument("--first-seed", type=int, default=0, help="first seed of the range (default 0)")
    ap.add_argument("--iterations", type=int, default=None, help="cross-entropy iterations")
    ap.add_argument("--population", type=int, default=None, help="candidates per iteration")
    ap.add_argument("--elite", type=int, default=None, help="candidates the refit keeps")
    ap.add_argument("--episodes", type=int, default=None, help="starts per candidate")
    ap.add_argument("--max-steps", type=int, default=None, help="steps per training episode")
    ap.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help="starts for the final evaluation (no shield, 999 steps)",
    )
    ap.add_argument(
        "--fall-penalty", type=float, default=100.0, help="reward on a fall (default 100)"
    )
    ap.add_argument(
        "--intervention-cost",
        type=float,
        default=0.0,
        help="shielded training: score penalty per step the SC drove (default 0)",
    )
    ap.add_argument(
        "--artifact", default=None, help="mountain-car artifact (default: the shipped one)"
    )
    ap.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    ap.add_argument("--verbose", action="store_true", help="per-iteration progress on stderr")
    return ap
