"""PERIA-Bench environments: ManiSkill3 tabletop tasks of the PERIA paper.

Importing the package selects a Vulkan driver SAPIEN can use (lavapipe on machines without a GPU
driver, never overriding ``VK_ICD_FILENAMES`` set by the user) and registers every env id
``PERIA/<Task>-v0`` with Gymnasium.  It imports neither SAPIEN, ManiSkill nor any task module:
``gym.make`` imports the id's task module (which registers it with ManiSkill too), so the pure
helpers (``peria_envs.captions``, ``.splits``, ``.camera``, ...) stay light.
"""

from peria_envs import vulkan as _vulkan

_vulkan.configure()

from peria_envs.registration import TASKS, env_ids, make  # noqa: E402

__version__ = "0.1.0"
__all__ = ["TASKS", "env_ids", "make", "__version__"]
