"""The PERIA task modules.  Each registers its ``@peria_env`` classes when it is imported, which
``peria_envs.registration`` does on demand (``gym.make``, ``TASKS[env_id]``, ``load_all()``).
"""

__all__ = ["blocks_bowls", "letters", "vima_rearrange", "vima_follow", "vima_same", "vima_sweep"]
