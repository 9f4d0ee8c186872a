"""The learned parts every method shares, each implemented once.

``tokenizer`` (closed word vocabulary), ``encoders`` (small text and image towers), ``actor`` (the
CLIPort-style low-level policy: two-stream attention and transport, conditioned on an instruction,
a sub-instruction, a subgoal image or both).  Submodules import torch; this package does not.
"""
