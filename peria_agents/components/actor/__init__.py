"""The shared low-level actor (CLIPort, Shridhar et al. 2021): what every planner hands its plan to.

``config`` (what conditions the actor and its network sizes), ``nets`` (two-stream attention and
transport), ``model`` (losses, prediction, safetensors checkpoints), ``transforms`` (image, height
and action conversions shared by training labels and acting), ``policy`` (observation -> env action).
The trainer and the end-to-end baseline agent live in ``baselines/cliport``.
"""
