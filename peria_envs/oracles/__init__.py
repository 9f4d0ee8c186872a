"""The scripted solvers (oracles) of the PERIA tasks, one module per family, and their geometry.

- :mod:`~peria_envs.oracles.base`: :class:`OracleStep` and :class:`Oracle` (``next_step`` around a
  family's ``plan``)
- :mod:`~peria_envs.oracles.geometry`: grasp yaws, free spots and action assembly (blocks)
- one module per family: ``blocks_bowls``, ``letters``, ``vima``, ``vima_same``, ``sweep``

A task names its oracle with the class attribute ``ORACLE``; ``env.oracle`` is that class built on
the env and ``env.plan_next()`` is ``env.oracle.next_step()``.  Oracles import no task module: they
read the env they are given (its objects, slots and state queries) and pure helper modules.
Importing this package imports none of the family modules.
"""

from peria_envs.oracles.base import Oracle, OracleStep

__all__ = ["Oracle", "OracleStep"]
