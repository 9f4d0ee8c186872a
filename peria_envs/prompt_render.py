"""Rendering of prompt assets: an object alone (object placeholders) or the whole scene (scenes).

VIMA-Bench renders object placeholders in a separate PyBullet scene.  Here the separate scene is a
*stage*: a second, empty table ``STAGE_X`` metres away inside the same SAPIEN scene (no camera of
the task can see it), with its own top and front cameras placed exactly like the task's.  To
render an object alone, its actor is moved onto the stage, captured, and put back at the very same
pose, during the layout of the episode (before any physics step), so the episode is unchanged and
the images use the same shader, lights, materials and camera model as the observations.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import sapien
from mani_skill.sensors.camera import CameraConfig

from peria_envs import workspace
from peria_envs.prompts import PromptAsset

#: How far the stage table sits from the task table, along +x (behind the front camera).
STAGE_X = 20.0
STAGE_TOP, STAGE_FRONT = "stage_top", "stage_front"


def stage_sensor_configs(env) -> list[CameraConfig]:
    """Top and front cameras of the stage: the task's cameras shifted by ``STAGE_X``."""
    top = _sapien_pose(env._top_camera_pose())
    front = env._front_camera_config("front", env.image_width, env.image_height)
    shift = sapien.Pose(p=[STAGE_X, 0, 0])
    return [
        CameraConfig(STAGE_TOP, pose=shift * top, width=env.image_width, height=env.image_height,
                     fov=env.top_camera.fov(), near=0.5, far=3.0),
        CameraConfig(STAGE_FRONT, pose=shift * _sapien_pose(front.pose), width=env.image_width,
                     height=env.image_height, fov=front.fov, near=front.near, far=front.far),
    ]


def _sapien_pose(pose) -> sapien.Pose:
    if isinstance(pose, sapien.Pose):
        return pose
    return pose.sp  # a ManiSkill batched Pose of one


def build_stage(scene) -> Any:
    """The stage's empty table (visual only: nothing ever rests on it during physics)."""
    builder = scene.create_actor_builder()
    builder.add_box_visual(
        pose=sapien.Pose(p=[STAGE_X - 0.1, 0, -0.02]),
        half_size=[0.6, 0.7, 0.02],
        material=sapien.render.RenderMaterial(base_color=[0.82, 0.74, 0.62, 1.0], roughness=0.9),
    )
    builder.set_initial_pose(sapien.Pose())
    return builder.build_static(name="prompt_stage")


def _capture(env, uid: str) -> tuple[np.ndarray, np.ndarray]:
    cam = env.scene.sensors[uid]
    cam.capture()
    data = cam.get_obs(rgb=True, depth=False, position=False, segmentation=True)
    return data["rgb"][0].cpu().numpy(), data["segmentation"][0, ..., 0].cpu().numpy().astype(np.int32)


def _render_views(env, top_uid: str, front_uid: str) -> tuple[dict, dict]:
    bodies = env._robot_render_bodies()
    for rb in bodies:
        rb.visibility = 0.0  # VIMA hides the arm in prompt images (hide_arm_rgb)
    try:
        env.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        rgb, segm = {}, {}
        for view, uid in (("top", top_uid), ("front", front_uid)):
            rgb[view], segm[view] = _capture(env, uid)
    finally:
        for rb in bodies:
            rb.visibility = 1.0
    return rgb, segm


def obj_info(obj) -> dict[str, Any]:
    """VIMA's ``obj_info`` record: segmentation id, name, texture."""
    return {
        "obj_id": int(obj.actor._objs[0].per_scene_id),
        "obj_name": obj.attrs.get("shape", obj.kind),
        "obj_color": obj.attrs.get("texture", obj.color),
    }


def render_object(env, obj, yaw: float = 0.0) -> PromptAsset:
    """``obj`` alone on the stage, centred, at ``yaw``; the actor is then put back exactly."""
    actor = obj.actor._objs[0]
    saved = actor.pose
    cx, cy = workspace.CENTER
    z = float(saved.p[2]) if abs(float(saved.p[2])) < 0.2 else 0.0005
    actor.set_pose(sapien.Pose(p=[STAGE_X + cx, cy, z], q=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]))
    try:
        rgb, segm = _render_views(env, STAGE_TOP, STAGE_FRONT)
    finally:
        actor.set_pose(saved)
    return PromptAsset("object", rgb, segm, obj_info(obj))


def render_scene(env, objects: list | None = None) -> PromptAsset:
    """The task table as it is now, from the task's top and front cameras, arm hidden."""
    objs = env.objects if objects is None else objects
    rgb, segm = _render_views(env, "top", "front")
    return PromptAsset("scene", rgb, segm, [obj_info(o) for o in objs])


__all__ = ["STAGE_X", "build_stage", "render_object", "render_scene", "stage_sensor_configs"]
