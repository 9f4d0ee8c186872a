"""PERIA-Bench harness and CLI: the only place where envs and agents meet."""
