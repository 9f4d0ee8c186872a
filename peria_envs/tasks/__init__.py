"""Importing this package registers every PERIA task."""

from peria_envs.tasks import blocks_bowls, letters

__all__ = ["blocks_bowls", "letters"]
