"""Regenerate docs/images/vima/objects.png and textures.png (real SAPIEN renders, labelled).

Run from the repository root: ``.venv/bin/python docs/images/vima/make_gallery.py`` (~30 s on CPU).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import sapien
from PIL import Image, ImageDraw, ImageFont

import peria_envs  # noqa: F401  (configures Vulkan)
from peria_envs import assets
from peria_envs.letters import glyphs
from peria_envs.vima import objects, shapes, textures

OUT = Path(__file__).resolve().parent
TILE = 180
LABEL = 20
#: Texture each gallery object wears (cycled), so the object gallery also shows textures on meshes.
SHOWCASE = ["red", "red and yellow stripe", "green", "polka dot", "blue", "wooden", "yellow", "tiger", "purple",
            "granite", "cyan", "rainbow", "orange", "checkerboard", "pink", "magma", "brown", "swirl",
            "green and blue stripe", "tiles", "brick"]  # fmt: skip


def _scene():
    scene = objects.bare_scene()
    scene.set_ambient_light([0.45, 0.45, 0.45])
    scene.add_directional_light([0.3, 0.2, -1], [0.6, 0.6, 0.6], shadow=True)
    assets.build_table(scene)
    return scene


def _camera(scene, name: str, view: float):
    """A camera looking at the origin from the front-top (35 degrees from vertical), ``view`` m wide."""
    cam = scene.add_camera(name, TILE, TILE, 2 * math.atan(view / 2 / 0.5), 0.05, 3.0)
    tilt = math.radians(35)
    eye = np.array([0.5 * math.sin(tilt), 0.0, 0.5 * math.cos(tilt)])
    # camera x = forward (towards the origin), z = up
    fwd = -eye / np.linalg.norm(eye)
    left = np.array([0.0, 1.0, 0.0])
    up = np.cross(fwd, left)
    rot = np.column_stack([fwd, left, up])
    cam.entity.set_pose(sapien.Pose(eye, _quat(rot)))
    return cam


def _quat(m: np.ndarray) -> list[float]:
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    return [w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)]


def _shot(scene, cam) -> Image.Image:
    scene.update_render()
    cam.take_picture()
    return Image.fromarray(objects.color_picture(cam))


def _font(size: int = 11):
    return ImageFont.truetype(glyphs.font_path(), size)


def _sheet(tiles: list[tuple[str, Image.Image]], cols: int) -> Image.Image:
    rows = math.ceil(len(tiles) / cols)
    sheet = Image.new("RGB", (cols * TILE, rows * (TILE + LABEL)), "white")
    draw = ImageDraw.Draw(sheet)
    for k, (label, img) in enumerate(tiles):
        x, y = (k % cols) * TILE, (k // cols) * (TILE + LABEL)
        sheet.paste(img.resize((TILE, TILE)), (x, y))
        draw.text((x + TILE / 2, y + TILE + 2), label, fill="black", font=_font(), anchor="ma")
    return sheet


def objects_gallery() -> Image.Image:
    scene = _scene()
    near, far = _camera(scene, "near", 0.11), _camera(scene, "far", 0.26)
    tiles = []
    for k, name in enumerate([*shapes.DRAGGED_SHAPES, *shapes.BASE_SHAPES]):
        tex = SHOWCASE[k % len(SHOWCASE)]
        actor = objects.build_object(scene, name, name, tex)
        actor.set_pose(sapien.Pose())
        tiles.append((f"{name} ({tex})", _shot(scene, near if name in shapes.DRAGGED_SHAPES else far)))
        actor.set_pose(sapien.Pose(p=[5.0 + k, 5.0, 0.0]))
    return _sheet(tiles, cols=6)


def textures_gallery() -> Image.Image:
    scene = _scene()
    cam = _camera(scene, "near", 0.11)
    tiles = []
    actor = objects.build_object(scene, "hexagon", "hexagon", "red")
    actor.set_pose(sapien.Pose())
    for name in textures.TEXTURES:
        objects.set_texture(actor, name)
        render = _shot(scene, cam)
        raw = Image.fromarray(np.asarray(textures.texture_image(name, 128))).resize((TILE // 2, TILE // 2), 0)
        render.paste(raw, (TILE - TILE // 2, 0))  # raw image inset at the top right
        tiles.append((f"{name} [{textures.TEXTURES[name].dominant_color}]", render))
    return _sheet(tiles, cols=7)


if __name__ == "__main__":
    objects_gallery().save(OUT / "objects.png", optimize=True)
    textures_gallery().save(OUT / "textures.png", optimize=True)
    print("wrote", OUT / "objects.png", OUT / "textures.png")
