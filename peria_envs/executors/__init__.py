"""The primitives that execute an env action on the real Panda under physics, one module each.

- :mod:`~peria_envs.executors.panda`: :class:`PandaExecutor`, the SE(2) pick-and-place of cubes
  (heightmap from the depth image, proprioceptive contact detection), and its constants
- :mod:`~peria_envs.executors.letter`: :class:`LetterExecutor`, the Panda executor keeping the
  commanded wrist turn (letters and VIMA's shaped objects)
- :mod:`~peria_envs.executors.push`: :class:`PushExecutor`, VIMA-Bench's push with a spatula

A task chooses its executor in the ``_make_executor`` hook of ``TabletopTask``.  Importing this
package imports none of the three (they load SAPIEN).
"""
