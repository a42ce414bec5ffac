"""Tables and figures from the sweep results: seed means with bootstrap CIs, the paper's figures
redrawn, the paper's claims checked. ``python -m reports.build`` writes ``reports/REPORT.md``."""
