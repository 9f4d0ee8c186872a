"""Importing this package registers every PERIA task."""

from peria_envs.tasks import blocks_bowls  # noqa: F401
from peria_envs.tasks import letters  # noqa: F401
