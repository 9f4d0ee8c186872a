"""Example third-party agent package for PERIA-Bench (see docs/plugins.md).

Keep this module light: the registry lists agents without importing it, and builds an agent only
when a run asks for it, so heavy imports (torch, model weights) belong in the agent's module or
its ``__init__``.
"""
