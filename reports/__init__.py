"""Tables and figures from the sweep results: seed means with bootstrap CIs, the paper's figures
redrawn, the paper's claims checked. ``python -m reports.build`` writes ``reports/REPORT.md``."""

from .aggregate import seed_summary, sweep_summary, training_curve
from .claims import ClaimResult, claims_table, evaluate_claims

__all__ = ["seed_summary", "sweep_summary", "training_curve", "ClaimResult", "claims_table",
           "evaluate_claims"]
