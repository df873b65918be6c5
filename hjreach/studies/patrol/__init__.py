"""The composed surveillance stack of SOTER Figure 2c on the RotorPy drone (§4, §5.2).

planner (a waypoint planner behind a contract) → battery module (AC forwards the plan, SC sends a
landing plan, DM on the battery artifact) → motion-primitive module (the quad10d study's SE3 AC on
the plan, its tracking SC, DM on the quad10d artifact). Modules: `battery` (power model, plant,
nodes, rules), `motion` (the plan-following AC and its landing profile), `planner`, `stack` (the
study: build, run, the two comparison tables and figures), `campaign` (the two campaign scenarios),
`sampling` (OMPL's RRT* as a buggy third-party planner behind the segment topic's contract, §5.3),
`planning` (its campaign scenario, table and figure), `explorer` (safe exploration among unknown
walls with a hand-written TTF2D, appendix B.2) and `exploration` (its campaign, table and figure).
"""
