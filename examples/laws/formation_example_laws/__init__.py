"""Example formation laws (docs/laws.md): ``formation_example_laws.high_order:HighOrderConsensus``."""
