"""The Letters domain: 3-D letters built from font outlines, word lists, symmetry classes."""

from peria_envs.letters.glyphs import GLYPHS, SYMMETRY, has_symmetry
from peria_envs.letters.meshes import build_letter

__all__ = ["GLYPHS", "SYMMETRY", "build_letter", "has_symmetry"]
