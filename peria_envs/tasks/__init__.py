"""The PERIA task packages, one per domain (``blocks_bowls``, ``letters``, ``vima``), each with one
module per task family and the family base beside them.  A family module registers its
``@peria_env`` classes when it is imported, which ``peria_envs.registration`` does on demand
(``gym.make``, ``TASKS[env_id]``, ``load_all()``); ``common`` holds ``TabletopTask``, the base of all.
"""

__all__ = ["blocks_bowls", "common", "letters", "vima"]
