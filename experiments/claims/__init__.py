"""The claims experiment's verdicts: each claim of the paper measured as one signed effect with a 95 %
interval, from the runs and evaluations of `experiments/claims` (`python -m experiments.claims`).

`curves` measures effects on pretraining curves, `effects` on evaluation results and holds the
verdict rule, `catalog` lists the claims, `report` writes claims.json, report.md and the figures.
"""
