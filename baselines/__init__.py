"""Baselines of the same Controller interface: Koopman static pregain (``koopman``), TPWL
(``tpwl``) and RL agents (``rl``, SAC)."""
