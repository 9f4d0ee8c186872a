"""The committed shared components a method starts from when it is not told otherwise, named once.

Checkpoint names (``peria_agents.checkpoints``) of the Blocks&Bowls parts (docs/components.md).
Changing which editor, encoder or language model is the default (as ``editor`` -> ``editor_cw``
did) is one line here; every trainer and model config reads these.
"""

VISION = "components/blocks_bowls/vision"  # the frozen CLIP stand-in
LM = "components/blocks_bowls/lm"  # the GPT-2 every LM planner fine-tunes
#: the change-weighted editor, whose subgoals the goal actor can act on (docs/components.md)
EDITOR = "components/blocks_bowls/editor_cw"
