"""PERIA-Bench environments: ManiSkill3 tabletop tasks of the PERIA paper.

Importing the package selects a Vulkan driver SAPIEN can use (lavapipe on machines without a GPU
driver, never overriding ``VK_ICD_FILENAMES`` set by the user) and registers every env id
``PERIA/<Task>-v0`` with Gymnasium and ManiSkill.
"""

from peria_envs import vulkan as _vulkan

_vulkan.configure()

from peria_envs import tasks as _tasks  # noqa: E402,F401
from peria_envs.registration import TASKS, env_ids, make  # noqa: E402

__version__ = "0.1.0"
__all__ = ["TASKS", "env_ids", "make", "__version__"]
