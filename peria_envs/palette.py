"""The named colors, color categories and block sizes shared by every PERIA task.

Colors are the Tableau palette used by Ravens/LoHoRavens (``cliport/utils/utils.py``), so images
look like the original benchmarks.  The train/held-out split follows the task catalog.
"""

from __future__ import annotations

COLORS: dict[str, tuple[float, float, float]] = {
    "blue": (78 / 255, 121 / 255, 167 / 255),
    "red": (255 / 255, 87 / 255, 89 / 255),
    "green": (89 / 255, 169 / 255, 79 / 255),
    "yellow": (237 / 255, 201 / 255, 72 / 255),
    "brown": (156 / 255, 117 / 255, 95 / 255),
    "gray": (186 / 255, 176 / 255, 172 / 255),
    "cyan": (118 / 255, 183 / 255, 178 / 255),
    "orange": (242 / 255, 142 / 255, 43 / 255),
    "purple": (176 / 255, 122 / 255, 161 / 255),
    "pink": (255 / 255, 157 / 255, 167 / 255),
    "white": (255 / 255, 255 / 255, 255 / 255),
}

TRAIN_COLORS: tuple[str, ...] = ("blue", "red", "green", "yellow", "brown", "gray", "cyan")
HELDOUT_COLORS: tuple[str, ...] = ("orange", "purple", "pink", "white")

COLOR_CATEGORIES: dict[str, tuple[str, ...]] = {
    "warm": ("red", "yellow", "orange", "brown", "pink"),
    "cool": ("blue", "green", "cyan", "purple", "gray"),
    "primary": ("blue", "red", "yellow"),
    "secondary": ("orange", "green", "purple"),
}

#: Block edge lengths in metres (LoHoRavens' ``block.urdf`` and ``bigger_block.urdf``).
BLOCK_SIZES: dict[str, float] = {"small": 0.04, "big": 0.06}

ZONE_SIZE = 0.12
BOWL_DIAMETER = 0.12


def rgba(color: str) -> list[float]:
    if color not in COLORS:
        raise ValueError(f"unknown color {color!r}; known colors: {', '.join(COLORS)}")
    return [*COLORS[color], 1.0]
