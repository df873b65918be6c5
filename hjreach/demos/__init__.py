"""Case studies runnable from the CLI (`hjreach demo <model>`, `hjreach campaign <model>`).

Each module `hjreach.demos.<model>` exposes `run_demo(...)`, `make_scenario(...)` (a
`hjreach.campaign.Scenario`) and `main(args)` for the CLI verb. Heavy imports (gymnasium,
matplotlib) happen inside the functions that need them.
"""
