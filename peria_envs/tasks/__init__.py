"""Importing this package registers every PERIA task."""

from peria_envs.tasks import blocks_bowls, letters, vima_follow, vima_rearrange, vima_same, vima_sweep

__all__ = ["blocks_bowls", "letters", "vima_same", "vima_sweep", "vima_rearrange", "vima_follow"]
