"""The mountain car with a cliff (SOTER appendix B): trained AC, table SC, DM from the artifact.

`scenario` (rollouts, comparison, Figure 10, campaign scenario), `policy` (the AC and its shipped
weights `ac_weights.json`), `train` (re-creates the weights).
"""
