"""What a PERIA env sees: its cameras, the top-down keyframe and front view, pixel <-> table.

``TabletopViewsMixin`` gives ``PeriaTabletopEnv`` its sensors (the straight-down ``top`` camera
of ``camera.TopCamera``, the ``front`` camera when ``views`` asks for it, the human-render camera)
and its observations in the primitive modes: images rendered once per primitive step, never per
physics step.  ``top_rgb`` (and ``top_depth`` / ``top_segmentation`` when the obs mode asks) come
from the top camera with the arm hidden, as in Ravens, and refresh the heightmap the executor
senses; ``front_<...>`` show the arm.  The camera-geometry methods (``table_to_pixel`` ...) are the
env's handles on ``TopCamera``, the pure-numpy model agents build too.
"""

from __future__ import annotations

import math

import numpy as np
import sapien
import torch
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils

from peria_envs import workspace
from peria_envs.camera import TOP_CAMERA_HEIGHT, TopCamera
from peria_envs.executors.panda import Heightmap


class TabletopViewsMixin:
    """Cameras, rendering and camera geometry of a ``PeriaTabletopEnv`` (it sets the attributes below)."""

    image_width: int
    image_height: int
    views: tuple[str, ...]
    _heightmap: Heightmap | None

    # ------------------------------------------------------------------ cameras
    def _top_camera_pose(self) -> sapien.Pose:
        cx, cy = workspace.CENTER
        return sapien_utils.look_at(eye=[cx, cy, TOP_CAMERA_HEIGHT], target=[cx, cy, 0.0], up=[1, 0, 0])

    @property
    def top_camera(self) -> TopCamera:
        """The top camera's model at this env's image size (pure numpy; agents build the same)."""
        return TopCamera(self.image_width, self.image_height)

    def _front_camera_config(self, uid: str, width: int, height: int) -> CameraConfig:
        pose = sapien_utils.look_at(eye=[0.38, 0.0, 0.42], target=[-0.14, 0.0, 0.0])
        return CameraConfig(uid, pose=pose, width=width, height=height, fov=math.radians(55), near=0.01, far=10)

    @property
    def _default_sensor_configs(self):
        cfgs = [
            CameraConfig(
                "top",
                pose=self._top_camera_pose(),
                width=self.image_width,
                height=self.image_height,
                fov=self.top_camera.fov(),
                near=0.5,
                far=3.0,
            )
        ]
        if "front" in self.views:
            cfgs.append(self._front_camera_config("front", self.image_width, self.image_height))
        return cfgs

    @property
    def _default_human_render_camera_configs(self):
        return self._front_camera_config("render_camera", 512, 384)

    # ------------------------------------------------------------------ rendering
    def _robot_render_bodies(self):
        if not hasattr(self, "_robot_bodies_cache"):
            bodies = []
            for link in self.agent.robot.links:
                for obj in link._objs:
                    rb = obj.entity.find_component_by_type(sapien.render.RenderBodyComponent)
                    if rb is not None:
                        bodies.append(rb)
            self._robot_bodies_cache = bodies
        return self._robot_bodies_cache

    @property
    def _wants_depth(self) -> bool:
        return self.obs_mode == "rgbd" or "depth" in self.obs_mode

    def _render_top(self) -> dict[str, np.ndarray]:
        """Render the top-down keyframe (arm hidden); refresh the heightmap the executor senses."""
        bodies = self._robot_render_bodies()
        for rb in bodies:
            rb.visibility = 0.0
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        cam = self.scene.sensors["top"]
        cam.capture()
        seg = "segmentation" in self.obs_mode
        data = cam.get_obs(rgb=True, depth=True, position=False, segmentation=seg)
        for rb in bodies:
            rb.visibility = 1.0
        depth_m = data["depth"][0, ..., 0].cpu().numpy().astype(np.float32) / 1000.0
        self._heightmap = Heightmap(self.depth_to_points(depth_m))
        out = {"top_rgb": data["rgb"][0].cpu().numpy()}
        if self._wants_depth:
            out["top_depth"] = depth_m[..., None]
        if seg:
            out["top_segmentation"] = data["segmentation"][0].cpu().numpy().astype(np.int16)
        return out

    def _render_front(self) -> dict[str, np.ndarray]:
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        cam = self.scene.sensors["front"]
        cam.capture()
        seg = "segmentation" in self.obs_mode
        data = cam.get_obs(rgb=True, depth=self._wants_depth, position=False, segmentation=seg)
        out = {"front_rgb": data["rgb"][0].cpu().numpy()}
        if self._wants_depth:
            out["front_depth"] = data["depth"][0].cpu().numpy().astype(np.float32) / 1000.0
        if seg:
            out["front_segmentation"] = data["segmentation"][0].cpu().numpy().astype(np.int16)
        return out

    def get_obs(self, info: dict | None = None, unflattened: bool = False):
        """The step's images (primitive modes; ManiSkill's own observation otherwise), kept as a keyframe."""
        if self.obs_mode in ("state", "state_dict", "none") or not self.primitive_mode:
            return super().get_obs(info, unflattened)
        frames = self._render_top()
        if "front" in self.views:
            frames.update(self._render_front())
        self.keyframes.append({k: v for k, v in frames.items() if k.endswith("rgb")})
        return {k: torch.from_numpy(np.ascontiguousarray(v))[None] for k, v in frames.items()}

    def render_front(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """The front view with the arm drawn, at the human-render resolution (for people, videos)."""
        self.scene.update_render(update_sensors=False, update_human_render_cameras=True)
        cam = self.scene.human_render_cameras["render_camera"]
        cam.capture()
        return cam.get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"][0].cpu().numpy()

    # ------------------------------------------------------------------ camera geometry
    def top_intrinsics(self) -> np.ndarray:
        """The top camera's 3x3 pinhole intrinsics at this env's image size."""
        return self.top_camera.intrinsics()

    def depth_to_points(self, depth: np.ndarray) -> np.ndarray:
        """World points of a top-down depth image (metres, straight-down camera)."""
        return self.top_camera.depth_to_points(depth)

    def table_to_pixel(self, x: float, y: float, z: float = 0.0) -> tuple[float, float]:
        """Project a table point into the top-down image: (u column, v row), float pixels."""
        return self.top_camera.table_to_pixel(x, y, z)

    def pixel_to_table(self, u: float, v: float, z: float = 0.0) -> tuple[float, float]:
        """Table point seen at pixel (u, v) at height z (the inverse of ``table_to_pixel``)."""
        return self.top_camera.pixel_to_table(u, v, z)
