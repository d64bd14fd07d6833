"""Baselines of the same Controller interface: Koopman static pregain, TPWL, RL (coming issues)."""
