"""Case studies and the machinery to run them: one folder per study, the campaign runner, faults.

Each study folder (`mountaincar/`, `quad10d/`, ...) holds its scenario (plant, AC, SC, DM wiring),
its figure and its data (weights, maps) as package data. `campaign` runs any registered scenario
over randomized, seeded, resumable episodes; `faults` injects AC faults. The `hjreach demo` and
`hjreach campaign` verbs read `STUDIES`.
"""

from __future__ import annotations

#: study name -> module with `demo_main(args)` (or `main(args)`) for `hjreach demo`
STUDIES: dict[str, str] = {
    "mountaincar": "hjreach.studies.mountaincar.scenario",
    "quad10d": "hjreach.studies.quad10d.scenario",
}
