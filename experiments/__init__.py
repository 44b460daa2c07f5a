"""Opt-in experiments built on the evaluation's public functions: `claims` (the paper's claims measured,
`python -m experiments.claims`) and `claims-gpu` (its one-GPU run, scripts only)."""
