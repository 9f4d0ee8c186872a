"""CLIPort (Shridhar et al., CoRL 2021): the end-to-end baseline and the shared low-level actor.

``config`` (CPU default and published CLIP RN50 configurations), ``nets`` (two-stream attention and
transport), ``model`` (losses, prediction, safetensors checkpoints), ``data`` (labels from the
demonstrations), ``train`` (the trainer), ``agent`` (``peria-bench run --agent cliport``).
See docs/cliport.md.
"""

from baselines.cliport.config import VARIANTS, CLIPortConfig

__all__ = ["VARIANTS", "CLIPortConfig"]
