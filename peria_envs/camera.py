"""The top camera's model, pure numpy: pixel <-> table for an image of any size.

The straight-down camera hangs ``TOP_CAMERA_HEIGHT`` above the workspace centre, image up along
the table's +x, and its field of view just covers the workspace (plus 1 cm) at the image's aspect.
The env renders through these numbers (``PeriaTabletopEnv`` builds its sensor from
:meth:`TopCamera.fov` and converts with the same object), dataset labels are made with it, and
agents decode actions with it: what a real robot's camera calibration gives CLIPort, known to every
agent without a handle on the simulator.
"""

from __future__ import annotations

import math

import numpy as np

from peria_envs import workspace

TOP_CAMERA_HEIGHT = 2.0


class TopCamera:
    """Pixel <-> table conversions of the straight-down camera for an image of ``width x height``.

    Pixel coordinates are continuous: pixel ``(iu, iv)`` covers ``[iu, iu + 1) x [iv, iv + 1)``;
    ``u`` is the column (image right is table -y), ``v`` the row (image down is table -x).
    """

    def __init__(self, width: int = 128, height: int = 96):
        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"camera image size must be positive, got {width}x{height}")
        self.image_width, self.image_height = int(width), int(height)
        self.camera_height = TOP_CAMERA_HEIGHT

    def __repr__(self) -> str:
        return f"TopCamera({self.image_width}, {self.image_height})"

    def fov(self) -> float:
        """Vertical field of view (radians) that covers the workspace at this aspect."""
        half_x = (workspace.X_MAX - workspace.X_MIN) / 2 + 0.01
        half_y = (workspace.Y_MAX - workspace.Y_MIN) / 2 + 0.01
        aspect = self.image_width / self.image_height
        half = max(half_x, half_y / aspect)
        return 2 * math.atan(half / TOP_CAMERA_HEIGHT)

    def intrinsics(self) -> np.ndarray:
        """The 3x3 pinhole matrix (square pixels, principal point at the image centre)."""
        fy = self.image_height / 2 / math.tan(self.fov() / 2)
        return np.array([[fy, 0, self.image_width / 2], [0, fy, self.image_height / 2], [0, 0, 1]])

    def table_to_pixel(self, x: float, y: float, z: float = 0.0) -> tuple[float, float]:
        """Project a table point at height ``z`` into the image: (u column, v row), float pixels."""
        k = self.intrinsics()
        cx, cy = workspace.CENTER
        d = TOP_CAMERA_HEIGHT - z
        u = k[0, 2] + (cy - y) * k[0, 0] / d
        v = k[1, 2] + (cx - x) * k[1, 1] / d
        return float(u), float(v)

    def pixel_to_table(self, u: float, v: float, z: float = 0.0) -> tuple[float, float]:
        """Table point seen at pixel (u, v) at height z (the inverse of :meth:`table_to_pixel`)."""
        k = self.intrinsics()
        cx, cy = workspace.CENTER
        d = TOP_CAMERA_HEIGHT - z
        return float(cx - (v - k[1, 2]) * d / k[1, 1]), float(cy - (u - k[0, 2]) * d / k[0, 0])

    def depth_to_points(self, depth: np.ndarray) -> np.ndarray:
        """World points (H, W, 3) of a top-down depth image in metres; NaN where depth <= 0."""
        k = self.intrinsics()
        h, w = depth.shape
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        xc = (u - k[0, 2]) * depth / k[0, 0]  # image right
        yc = (v - k[1, 2]) * depth / k[1, 1]  # image down
        cx, cy = workspace.CENTER
        pts = np.stack([cx - yc, cy - xc, TOP_CAMERA_HEIGHT - depth], axis=-1)
        pts[depth <= 0] = np.nan
        return pts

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
