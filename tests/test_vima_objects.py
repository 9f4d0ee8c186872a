"""VIMA object library: names, geometry, grasps, textures, and building/rendering in real scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sapien
import torch
import trimesh
from shapely.geometry import Point

import peria_envs  # noqa: F401  (configures Vulkan)
from peria_envs import assets
from peria_envs.base_env import PeriaTabletopEnv
from peria_envs.camera import TOP_CAMERA_HEIGHT
from peria_envs.letters import grasping, meshes
from peria_envs.vima import objects, shapes, textures
from peria_envs.vima.shapes import BASE_SHAPES, DRAGGED_SHAPES

DRAGGED = [
    "block", "l_shape", "cross", "star", "heart", "hexagon", "pentagon", "triangle", "ring", "diamond", "round",
    "flower", "letter_A", "letter_E", "letter_G", "letter_M", "letter_R", "letter_T", "letter_V",
]  # fmt: skip
BASES = ["container", "frame", "pan", "pallet", "bowl"]
TEXTURE_NAMES = [
    "red", "green", "blue", "yellow", "purple", "cyan", "orange", "pink", "brown", "red and yellow stripe",
    "green and blue stripe", "polka dot", "checkerboard", "granite", "wooden", "tiles", "brick", "rainbow", "tiger",
    "magma", "swirl",
]  # fmt: skip
ALL = DRAGGED + BASES


# ---------------------------------------------------------------------------------- tables
def test_a_slab_is_built_from_its_outline_without_the_mesh_cache():
    """The extrusion runs only on a cold mesh cache (a fresh machine): build one directly."""
    from shapely.geometry import box

    ring = box(-0.02, -0.02, 0.02, 0.02).difference(box(-0.01, -0.01, 0.01, 0.01))
    slab = objects._slab(ring, 0.001, 0.011)
    assert slab.is_watertight
    assert np.allclose(slab.bounds, [[-0.02, -0.02, 0.001], [0.02, 0.02, 0.011]])
    assert slab.volume == pytest.approx((0.04 ** 2 - 0.02 ** 2) * 0.01, rel=1e-6)  # the hole is kept


def test_names_and_specs():
    assert list(DRAGGED_SHAPES) == DRAGGED
    assert list(BASE_SHAPES) == BASES
    assert list(textures.TEXTURES) == TEXTURE_NAMES
    for name, s in DRAGGED_SHAPES.items():
        assert s.name == name and s.profile in shapes.PROFILES and 0 <= s.symmetry <= 2 * math.pi
        assert s.outline.is_valid and s.outline.area > 5e-4
        x, y, z = shapes.object_extent(name)
        assert 0.035 <= max(x, y) <= 0.08 and z == pytest.approx(0.03)
    assert DRAGGED_SHAPES["l_shape"].display == "L-shaped block"
    assert DRAGGED_SHAPES["letter_A"].display == "letter A"
    for name, b in BASE_SHAPES.items():
        assert b.name == name and 0.05 < b.inner < b.extent[0] / 2 + 1e-9


def test_round_shapes_collide_as_coarse_polygons_with_the_same_extents():
    # the smooth ring split into 192 slivers the gripper pads sank into (docs/vima_objects.md)
    for name in ("ring", "round"):
        s = DRAGGED_SHAPES[name]
        assert s.collision is not None and s.collision.is_valid
        assert np.allclose(s.collision_outline.bounds, s.outline.bounds, atol=1e-9)
        assert s.outline.symmetric_difference(s.collision_outline).area < 0.04 * s.outline.area
        assert len(s.outline.exterior.coords) - 1 == 192  # the visual stays smooth
    assert len(meshes.convex_pieces(DRAGGED_SHAPES["ring"].collision_outline)) <= 24
    assert len(meshes.convex_pieces(DRAGGED_SHAPES["round"].collision_outline)) == 1
    assert all(s.collision_outline is s.outline for n, s in DRAGGED_SHAPES.items() if n not in ("ring", "round"))


def test_bad_names_list_the_known_ones():
    with pytest.raises(ValueError, match="known shapes: block, l_shape"):
        shapes.object_extent("teapot")
    with pytest.raises(ValueError, match="known shapes"):
        shapes.grasps("teapot")
    with pytest.raises(ValueError, match="known textures: red, green"):
        textures.texture_image("plaid")
    with pytest.raises(ValueError, match="known textures"):
        textures.render_material("plaid")
    scene = objects.bare_scene()
    with pytest.raises(ValueError, match="known shapes"):
        objects.build_object(scene, "x", "teapot", "red")
    with pytest.raises(ValueError, match="known textures"):
        objects.build_object(scene, "x", "block", "plaid")
    with pytest.raises(ValueError, match="not a base"):
        shapes.contains("block", (0, 0), 0.0, (0, 0))


def test_footprint_pose_and_contains():
    fp = shapes.footprint("l_shape", 0.1, -0.2, math.pi / 2)
    assert fp.area == pytest.approx(DRAGGED_SHAPES["l_shape"].outline.area)
    assert fp.centroid.distance(shapes.footprint("l_shape", 0, 0, math.pi / 2).centroid) == pytest.approx(
        math.hypot(0.1, 0.2)
    )
    inner = BASE_SHAPES["container"].inner
    assert shapes.contains("container", (0.1, 0.1), 0.0, (0.1 + inner - 0.005, 0.1))
    assert not shapes.contains("container", (0.1, 0.1), 0.0, (0.1 + inner + 0.005, 0.1))
    # rotated by 45 degrees the square's corner direction reaches further
    assert shapes.contains("container", (0, 0), math.pi / 4, (inner * 1.3, 0.0))
    assert not shapes.contains("container", (0, 0), 0.0, (inner * 1.3, 0.0))
    assert shapes.contains("bowl", (0, 0), 0.0, (0.03, 0.03))
    assert not shapes.contains("pan", (0, 0), 0.0, (0.0, BASE_SHAPES["pan"].inner + 0.01))


def test_every_dragged_shape_has_a_grasp():
    for name in DRAGGED:
        gs = shapes.grasps(name)
        assert gs, name
        for g in gs:
            assert 0.005 < g.span <= grasping.MAX_SPAN + 1e-9, (name, g)
            # the two contacts touch the object (within the pad band)
            a, _ = g.axes()
            for side in (g.lo, g.hi):
                contact = Point(*(np.asarray(g.offset) + a * side))
                assert (
                    DRAGGED_SHAPES[name].outline.distance(contact) < grasping.PAD_HALF_WIDTH + grasping.BAND_MARGIN
                ), (
                    name,
                    g,
                )
    assert shapes.grasps("container") == ()


# ---------------------------------------------------------------------------------- textures
def test_textures_deterministic_and_distinct():
    assert len(textures.TEXTURES) >= 16
    imgs = {}
    for name in TEXTURE_NAMES:
        img = textures.texture_image(name)
        assert img.shape == (128, 128, 3) and img.dtype == np.uint8
        textures._image.cache_clear()
        assert np.array_equal(img, textures.texture_image(name)), name
        imgs[name] = img.astype(np.int16)
        assert textures.texture_image(name, 32).shape == (32, 32, 3)
    names = list(imgs)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert np.abs(imgs[a] - imgs[b]).mean() > 12, (a, b)
    for name, spec in textures.TEXTURES.items():
        if spec.kind == "solid":
            assert spec.dominant_color == name and (imgs[name] == imgs[name][0, 0]).all()
        else:
            assert imgs[name].reshape(-1, 3).std(0).max() > 20, name  # a pattern, not a flat color
    cov = textures.palette_coverage("red and yellow stripe")
    assert cov["red"] > 0.4 and cov["yellow"] > 0.4


# ---------------------------------------------------------------------------------- bare SAPIEN scene
def _bare_scene() -> sapien.Scene:
    scene = objects.bare_scene()
    scene.set_ambient_light([0.45, 0.45, 0.45])
    scene.add_directional_light([0, 0, -1], [0.55, 0.55, 0.55])
    assets.build_table(scene)
    return scene


def _collision_extent(entity) -> np.ndarray:
    """Full (x, y, z) size of the entity's collision shapes in its own frame.

    Why not mani_skill's get_component_mesh: it builds cylinders along z, SAPIEN's run along x.
    """
    comp = entity.find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
    pts = []
    for geom in comp.get_collision_shapes():
        if isinstance(geom, sapien.physx.PhysxCollisionShapeBox):
            local = trimesh.creation.box(extents=2 * geom.half_size).vertices
        elif isinstance(geom, sapien.physx.PhysxCollisionShapeCylinder):
            ring = np.linspace(0, 2 * np.pi, 64, endpoint=False)
            circle = np.column_stack([np.cos(ring), np.sin(ring)]) * geom.radius
            local = np.vstack(
                [np.column_stack([np.full(64, h), circle]) for h in (-geom.half_length, geom.half_length)]
            )
        elif isinstance(geom, sapien.physx.PhysxCollisionShapeConvexMesh):
            local = geom.vertices * geom.scale
        else:
            raise TypeError(type(geom))
        m = geom.get_local_pose().to_transformation_matrix()
        pts.append(local @ m[:3, :3].T + m[:3, 3])
    pts = np.vstack(pts)
    return pts.max(0) - pts.min(0)


def _top_camera(scene, fov_deg: float = 20.0, size: int = 96):
    cam = scene.add_camera("top", size, size, math.radians(fov_deg), 0.1, 2.0)
    cam.entity.set_pose(sapien.Pose(p=[0, 0, 0.4], q=[0.7071068, 0, 0.7071068, 0]))  # looking down
    return cam


def _picture(scene, cam) -> np.ndarray:
    scene.update_render()
    cam.take_picture()
    return objects.color_picture(cam)


def _colors(pixels: np.ndarray) -> dict[str, float]:
    names = [textures.nearest_color(p) for p in pixels.reshape(-1, 3)]
    return {n: names.count(n) / len(names) for n in set(names)}


def test_bare_scene_builds_every_object_with_matching_extents():
    scene = _bare_scene()
    for k, name in enumerate(ALL):
        ent = objects.build_object(scene, f"obj_{k}", name, TEXTURE_NAMES[k % len(TEXTURE_NAMES)])
        ext = _collision_extent(ent)
        tol = 0.002 if name in DRAGGED else 0.006  # tilted bowl-wall boxes stick out a little
        assert np.allclose(ext, shapes.object_extent(name), atol=tol), (name, ext, shapes.object_extent(name))
        body = ent.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
        assert body is not None and body.kinematic == (name in BASES), name
    big = objects.build_object(scene, "big", "star", "red", scale=1.5)
    assert np.allclose(_collision_extent(big), np.array(shapes.object_extent("star")) * 1.5, atol=0.002)


def _two_color_split(patch: np.ndarray, ref_a: np.ndarray, ref_b: np.ndarray) -> tuple[float, float, float]:
    """Fractions of pixels nearest each reference color, and the 90th-percentile distance to it.

    Why references: the renderer's lighting and tone mapping shift colors, so pixels are compared
    with renders of the same object in each solid color rather than with the palette.
    """
    px = patch.reshape(-1, 3).astype(np.float64)
    da = np.linalg.norm(px - ref_a, axis=1)
    db = np.linalg.norm(px - ref_b, axis=1)
    return float((da < db).mean()), float((db <= da).mean()), float(np.percentile(np.minimum(da, db), 90))


def _solid_ref(render, ent, color: str) -> np.ndarray:
    objects.set_texture(ent, color)
    return np.median(render().reshape(-1, 3), axis=0)


def test_stripes_show_both_colors_in_a_top_down_render_and_set_texture_changes_them():
    scene = _bare_scene()
    ent = objects.build_object(scene, "block", "block", "red and yellow stripe")
    ent.set_pose(sapien.Pose())
    cam = _top_camera(scene)
    table = _picture(scene, cam)[3, 3].astype(np.float64)

    def render() -> np.ndarray:
        return _picture(scene, cam)[38:58, 38:58]  # the block covers the central ~45 pixels

    stripes = render()
    red, yellow = _solid_ref(render, ent, "red"), _solid_ref(render, ent, "yellow")
    green, blue = _solid_ref(render, ent, "green"), _solid_ref(render, ent, "blue")
    assert min(np.linalg.norm(red - yellow), np.linalg.norm(green - blue), np.linalg.norm(red - table)) > 40
    assert blue[2] > blue[0] + 30 and red[0] > red[2] + 50  # solid re-texturing shows the color
    fa, fb, dist = _two_color_split(stripes, red, yellow)
    assert fa > 0.25 and fb > 0.25 and dist < 25, (fa, fb, dist)
    objects.set_texture(ent, "green and blue stripe")
    fa, fb, dist = _two_color_split(render(), green, blue)
    assert fa > 0.25 and fb > 0.25 and dist < 25, (fa, fb, dist)


# ---------------------------------------------------------------------------------- ManiSkill scene
class _VimaGalleryEnv(PeriaTabletopEnv):
    """Every VIMA object built into a real ManiSkill scene (via the task-scene hook)."""

    def _load_task_scene(self, options: dict) -> None:
        self.vima = {
            n: objects.build_object(self.scene, f"vima_{n}", n, "red and yellow stripe", initial_pose=_parked(k))
            for k, n in enumerate(ALL)
        }

    def _reset_task(self, rng, options) -> None:
        for k, name in enumerate(ALL):
            self.vima[name].set_pose(_parked(k))


def _parked(k: int) -> sapien.Pose:
    """Apart from each other, beside the table, in the air (never touching anything)."""
    return sapien.Pose(p=[-0.5 + 0.25 * (k % 5), -1.2 - 0.25 * (k // 5), 0.5])

    def _check_success(self):
        return False, 0.0


@pytest.fixture(scope="module")
def ms_env():
    env = _VimaGalleryEnv(obs_mode="rgb", control_mode="pick_place", image_size=(128, 96))
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


def test_maniskill_scene_builds_every_object(ms_env):
    for name in ALL:
        actor = ms_env.vima[name]
        ext = _collision_extent(actor._objs[0])
        tol = 0.002 if name in DRAGGED else 0.006
        assert np.allclose(ext, shapes.object_extent(name), atol=tol), name


def test_dragged_objects_dropped_on_the_table_rest_flat(ms_env):
    env = ms_env
    rng = np.random.default_rng(0)
    xs = np.linspace(-0.3, 0.08, 5)
    ys = np.linspace(-0.26, 0.26, 4)
    for k, name in enumerate(DRAGGED):
        yaw = float(rng.uniform(-math.pi, math.pi))
        tilt = 0.15  # dropped from 4 cm, slightly tilted about x
        q = sapien.Pose(q=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]) * sapien.Pose(
            q=[math.cos(tilt / 2), math.sin(tilt / 2), 0, 0]
        )
        env.vima[name].set_pose(sapien.Pose(p=[float(xs[k % 5]), float(ys[k // 5]), 0.04], q=q.q))
        env.vima[name].set_linear_velocity(torch.zeros((1, 3)))
        env.vima[name].set_angular_velocity(torch.zeros((1, 3)))
    for _ in range(150):
        env.scene.px.step()
    for name in DRAGGED:
        pose = env.vima[name]._objs[0].pose
        up = pose.to_transformation_matrix()[:3, 2]
        assert abs(pose.p[2]) < 0.002, (name, pose.p)
        assert math.degrees(math.acos(min(1.0, up[2]))) < 2.0, (name, up)
        comp = env.vima[name]._objs[0].find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
        assert np.linalg.norm(comp.linear_velocity) < 0.01, name


def test_textured_object_in_the_env_top_image(ms_env):
    env = ms_env
    x, y = -0.15, 0.0
    block = env.vima["block"]
    block.set_pose(sapien.Pose(p=[x, y, 0.0]))
    u, v = _project(env, x, y, 0.03)
    k = env.top_intrinsics()[0, 0]
    half = max(2, int(0.02 * k / (TOP_CAMERA_HEIGHT - 0.03)))

    def render() -> np.ndarray:
        return env.get_obs()["top_rgb"][0].numpy()[v - half : v + half, u - half : u + half]

    objects.set_texture(block, "red and yellow stripe")
    stripes = render()
    red, yellow = _solid_ref(render, block, "red"), _solid_ref(render, block, "yellow")
    assert np.linalg.norm(red - yellow) > 40
    fa, fb, dist = _two_color_split(stripes, red, yellow)
    assert fa > 0.2 and fb > 0.2 and dist < 30, (fa, fb, dist)


def _project(env, x: float, y: float, z: float) -> tuple[int, int]:
    cam = env.scene.sensors["top"].camera
    extr = cam.get_extrinsic_matrix()
    extr = extr[0].cpu().numpy() if isinstance(extr, torch.Tensor) else np.asarray(extr)
    k = cam.get_intrinsic_matrix()
    k = k[0].cpu().numpy() if isinstance(k, torch.Tensor) else np.asarray(k)
    pc = extr[:3, :3] @ np.array([x, y, z]) + extr[:3, 3]
    uv = k @ pc
    return int(round(uv[0] / uv[2])), int(round(uv[1] / uv[2]))
