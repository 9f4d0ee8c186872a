"""The top camera's calibration without an env: what a real robot's camera config gives CLIPort.

The formulas are the env's own (``PeriaTabletopEnv.table_to_pixel`` / ``pixel_to_table`` called on
this object), so labels made here and actions decoded here are exactly the env's conversions.
"""

from __future__ import annotations

import numpy as np


class TopCamera:
    """Pixel <-> table conversions of the straight-down camera for an image of ``width x height``."""

    def __init__(self, width: int = 128, height: int = 96):
        from peria_envs.base_env import TOP_CAMERA_HEIGHT, PeriaTabletopEnv

        self.image_width, self.image_height = int(width), int(height)
        self.camera_height = float(TOP_CAMERA_HEIGHT)
        self._env_cls = PeriaTabletopEnv

    def _top_camera_fov(self) -> float:
        return self._env_cls._top_camera_fov(self)

    def top_intrinsics(self) -> np.ndarray:
        return self._env_cls.top_intrinsics(self)

    def table_to_pixel(self, x: float, y: float, z: float = 0.0) -> tuple[float, float]:
        return self._env_cls.table_to_pixel(self, x, y, z)

    def pixel_to_table(self, u: float, v: float, z: float = 0.0) -> tuple[float, float]:
        return self._env_cls.pixel_to_table(self, u, v, z)

    def heights(self, depth_m: np.ndarray) -> np.ndarray:
        """Height above the table of each pixel of a top-down depth image (metres along the axis)."""
        d = np.asarray(depth_m, dtype=np.float32)
        h = self.camera_height - d
        h[d <= 0] = 0.0
        return np.clip(h, 0.0, None)

    def pixel_of(self, x: float, y: float, height: np.ndarray | None) -> tuple[int, int]:
        """Integer pixel (u, v) where table point (x, y) is seen, on the surface ``height`` shows there.

        The camera is perspective, so a block top 6 cm up appears up to ~4 px from its footprint;
        one fixed-point iteration on the observed height makes label and decoding exact inverses.
        """
        z = 0.0
        for _ in range(2 if height is not None else 1):
            u, v = self.table_to_pixel(x, y, z)
            iu = int(np.clip(np.floor(u), 0, self.image_width - 1))
            iv = int(np.clip(np.floor(v), 0, self.image_height - 1))
            if height is not None:
                z = float(height[iv, iu])
        return iu, iv

    def table_of(self, iu: int, iv: int, height: np.ndarray | None) -> tuple[float, float]:
        """Table (x, y) of the centre of integer pixel (iu, iv), on the observed surface."""
        z = float(height[iv, iu]) if height is not None else 0.0
        return self.pixel_to_table(iu + 0.5, iv + 0.5, z)
