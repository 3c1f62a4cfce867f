"""Recording of runs to MCAP, reading them back, deterministic replay and Rerun views (DESIGN §7)."""
