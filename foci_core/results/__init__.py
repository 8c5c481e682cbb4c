"""Results: success rates with one definition of the spread, the tables and curves of an ablation, and
report.md with its plots."""
