"""The learned parts every method shares, each implemented once.

``tokenizer`` (closed word vocabulary), ``encoders`` (small text and image towers), ``actor`` (the
CLIPort-style low-level policy: two-stream attention and transport, conditioned on an instruction,
a sub-instruction, a subgoal image or both); and the planners' shared stack (docs/components.md): ``text_tokenizer``
(byte-level BPE with the planners' specials), ``vision`` (the CLIP stand-in), ``language_model``
(GPT-2 from config), ``image_editor`` (pixel InstructPix2Pix), ``metrics``, ``pretrained`` (full-scale
loaders, local files only) and their ``trainers``.  Submodules import torch; this package does not.
"""
