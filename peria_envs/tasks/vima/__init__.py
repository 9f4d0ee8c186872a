"""The 8 VIMA-BENCH tasks of the PERIA paper, multimodal prompts (VIMA-Bench's layout and names).

- ``base``: ``VimaEnv`` (per-episode objects, multimodal prompts) and ``VimaObjectSpec``
- ``rearrange``: RearrangeObjtoGoal, RearrangeObjtoGoalthenRestore, and ``StrictVimaEnv`` (the
  failure flag the rearrange and follow tasks share)
- ``follow``: FollowMotionObj, StackObjFollow
- ``same``: PutSameTextfromGoal, PutSameShapefromGoal
- ``sweep``: SweepNoExceedCons, SweepNoTouchCons; their shared scene and rules in ``sweep_base``

The oracles live in ``peria_envs/oracles/`` (``vima``, ``vima_goals``, ``vima_same``, ``sweep``);
the object library, textures and sweep geometry in ``peria_envs/vima/``.

``peria_envs.tasks.vima.<Task>`` and ``.ALL_TASKS`` import only the family modules needed.
"""

from peria_envs.registration import package_getattr

__getattr__ = package_getattr(__name__)
