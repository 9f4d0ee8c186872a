"""VIMA-Bench texture library, generated procedurally (deterministic numpy images, no files).

Why procedural: VIMA's ``TexturePedia`` ships JPEGs (``assets/textures/*.jpg``); drawing the same
families in code keeps the benchmark download-free and lets tests pin every pixel.  Solid textures
are the shared palette colors (``peria_envs.palette``); patterns are tileable images in UV space
(UV = table-plane metres / ``TILE``, so a pattern has the same physical scale on every object).
Names are spelled as VIMA spells them.
"""

from __future__ import annotations

import colorsys
import zlib
from dataclasses import dataclass
from functools import cache

import numpy as np

from peria_envs.palette import COLORS

#: Metres of table covered by one copy of a pattern image (meshes get UV = xy / TILE).
TILE = 0.08

SOLID_TEXTURES: tuple[str, ...] = ("red", "green", "blue", "yellow", "purple", "cyan", "orange", "pink", "brown")
PATTERN_TEXTURES: tuple[str, ...] = (
    "red and yellow stripe",
    "green and blue stripe",
    "polka dot",
    "checkerboard",
    "granite",
    "wooden",
    "tiles",
    "brick",
    "rainbow",
    "tiger",
    "magma",
    "swirl",
)


@dataclass(frozen=True)
class TextureSpec:
    """A texture: ``kind`` is "solid" or "pattern"; ``dominant_color`` the palette color name that
    covers most of the image (for language like "the red object" and for color-only baselines)."""

    name: str
    kind: str
    dominant_color: str


def _c(name: str) -> np.ndarray:
    return np.asarray(COLORS[name], dtype=np.float64)


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates in [0, 1): (u, v), row 0 = v near 0."""
    c = (np.arange(size) + 0.5) / size
    u, v = np.meshgrid(c, c)
    return u, v


def _rng(name: str) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(name.encode()))


def _value_noise(size: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Tileable smooth noise in [0, 1]: random lattice of ``cells`` x ``cells``, smoothstep-blended."""
    lattice = rng.random((cells, cells))
    c = np.arange(size) / size * cells
    i0 = np.floor(c).astype(int)
    f = c - i0
    f = f * f * (3 - 2 * f)
    i1 = (i0 + 1) % cells
    i0 = i0 % cells
    a = lattice[np.ix_(i0, i0)]
    b = lattice[np.ix_(i0, i1)]
    cc = lattice[np.ix_(i1, i0)]
    d = lattice[np.ix_(i1, i1)]
    fx = f[None, :]
    fy = f[:, None]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (cc * (1 - fx) + d * fx) * fy


def _fractal(size: int, rng: np.random.Generator, octaves: int = 4, base: int = 4) -> np.ndarray:
    out = np.zeros((size, size))
    amp, total = 1.0, 0.0
    for k in range(octaves):
        out += amp * _value_noise(size, base * 2**k, rng)
        total += amp
        amp *= 0.5
    return out / total


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a * (1 - t[..., None]) + b * t[..., None]


def _two_color(a: str, b: str, mask: np.ndarray) -> np.ndarray:
    return _mix(np.broadcast_to(_c(a), (*mask.shape, 3)), np.broadcast_to(_c(b), (*mask.shape, 3)), mask.astype(float))


def _pattern(name: str, size: int) -> np.ndarray:
    u, v = _grid(size)
    rng = _rng(name)
    if name == "red and yellow stripe":
        return _two_color("red", "yellow", (np.floor((u + v) * 4) % 2) == 1)
    if name == "green and blue stripe":
        return _two_color("green", "blue", (np.floor((u + v) * 4) % 2) == 1)
    if name == "polka dot":
        fu, fv = (u * 4) % 1 - 0.5, (v * 4) % 1 - 0.5
        return _two_color("purple", "yellow", fu**2 + fv**2 < 0.28**2)
    if name == "checkerboard":
        black = np.array([0.12, 0.12, 0.12])
        white = _c("white")
        mask = ((np.floor(u * 4) + np.floor(v * 4)) % 2) == 1
        return _mix(
            np.broadcast_to(black, (size, size, 3)), np.broadcast_to(white, (size, size, 3)), mask.astype(float)
        )
    if name == "granite":
        n = _fractal(size, rng, octaves=5, base=8)
        speck = rng.random((size, size))
        img = _mix(
            np.broadcast_to(np.array([0.35, 0.33, 0.33]), (size, size, 3)),
            np.broadcast_to(_c("gray"), (size, size, 3)),
            n,
        )
        img[speck > 0.93] = [0.12, 0.11, 0.11]
        img[speck < 0.05] = [0.92, 0.9, 0.88]
        return img
    if name == "wooden":
        n = _fractal(size, rng, octaves=3, base=4)
        rings = 0.5 + 0.5 * np.sin((v * 10 + 1.5 * n) * 2 * np.pi)
        dark = np.array([0.36, 0.21, 0.11])
        light = np.array([0.76, 0.57, 0.40])
        return _mix(np.broadcast_to(dark, (size, size, 3)), np.broadcast_to(light, (size, size, 3)), rings**0.7)
    if name == "tiles":
        fu, fv = (u * 4) % 1, (v * 4) % 1
        grout = (fu < 0.08) | (fv < 0.08)
        tile = np.broadcast_to(np.array([0.93, 0.93, 0.9]), (size, size, 3)).copy()
        shade = 0.04 * (_value_noise(size, 4, rng) - 0.5)
        tile += shade[..., None]
        tile[grout] = [0.45, 0.45, 0.47]
        return tile
    if name == "brick":
        rows = np.floor(v * 8)
        fu = (u * 4 + 0.5 * (rows % 2)) % 1
        fv = (v * 8) % 1
        mortar = (fu < 0.06) | (fv < 0.12)
        brick = np.array([0.66, 0.27, 0.2]) + 0.08 * (_value_noise(size, 16, rng)[..., None] - 0.5)
        brick[mortar] = [0.78, 0.76, 0.72]
        return brick
    if name == "rainbow":
        hue = (u * 0.85) % 1.0
        return np.array([colorsys.hsv_to_rgb(h, 0.75, 0.95) for h in hue.ravel()]).reshape(size, size, 3)
    if name == "tiger":
        n = _fractal(size, rng, octaves=3, base=4)
        stripes = np.sin((u * 6 + 0.8 * n) * 2 * np.pi + 2.0 * np.sin(v * 2 * np.pi)) > 0.55
        return (
            _two_color("orange", "white", np.zeros_like(u, dtype=bool)) * (~stripes)[..., None]
            + np.array([0.08, 0.06, 0.05]) * stripes[..., None]
        )
    if name == "magma":
        n = _fractal(size, rng, octaves=5, base=4)
        t = np.clip((n - 0.3) / 0.45, 0, 1)
        stops = np.array([[0.15, 0.02, 0.02], _c("red"), _c("orange"), _c("yellow")])
        idx = np.minimum((t * 3).astype(int), 2)
        f = t * 3 - idx
        return _mix(stops[idx], stops[idx + 1], f)
    if name == "swirl":
        x, y = u - 0.5, v - 0.5
        r = np.hypot(x, y)
        a = np.arctan2(y, x)
        return _two_color("blue", "cyan", np.sin(3 * a + 18 * r) > 0)
    raise KeyError(name)


@cache
def _image(name: str, size: int) -> np.ndarray:
    if name in SOLID_TEXTURES:
        img = np.broadcast_to(_c(name), (size, size, 3))
    else:
        img = _pattern(name, size)
    out = np.clip(np.round(np.asarray(img) * 255), 0, 255).astype(np.uint8)
    out.setflags(write=False)
    return out


def _check(name: str) -> None:
    if name not in SOLID_TEXTURES and name not in PATTERN_TEXTURES:
        known = ", ".join([*SOLID_TEXTURES, *PATTERN_TEXTURES])
        raise ValueError(f"unknown VIMA texture {name!r}; known textures: {known}")


def texture_image(name: str, size: int = 128) -> np.ndarray:
    """The texture as a read-only ``size`` x ``size`` x 3 uint8 image (deterministic)."""
    _check(name)
    return _image(name, int(size))


def nearest_color(rgb) -> str:
    """The palette color name nearest (Euclidean in RGB) to ``rgb`` (0-1 or 0-255 floats)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    if rgb.max() > 1.0:
        rgb = rgb / 255.0
    names = list(COLORS)
    d = [float(np.sum((rgb - _c(n)) ** 2)) for n in names]
    return names[int(np.argmin(d))]


#: Dominant palette color of each pattern, judged from the image (checked in the tests: it is one
#: of the two palette colors covering most pixels, except where the pattern uses off-palette
#: black/gray, e.g. checkerboard and granite).
PATTERN_DOMINANT: dict[str, str] = {
    "red and yellow stripe": "red",
    "green and blue stripe": "green",
    "polka dot": "purple",
    "checkerboard": "gray",
    "granite": "gray",
    "wooden": "brown",
    "tiles": "white",
    "brick": "brown",
    "rainbow": "cyan",
    "tiger": "orange",
    "magma": "orange",
    "swirl": "blue",
}


def palette_coverage(name: str) -> dict[str, float]:
    """Fraction of the image's pixels nearest to each palette color."""
    img = texture_image(name, 64).reshape(-1, 3).astype(np.float64) / 255.0
    pal = np.array([COLORS[n] for n in COLORS])
    idx = np.argmin(((img[:, None, :] - pal[None]) ** 2).sum(-1), axis=1)
    counts = np.bincount(idx, minlength=len(pal)) / len(idx)
    return {n: float(c) for n, c in zip(COLORS, counts)}


TEXTURES: dict[str, TextureSpec] = {
    **{n: TextureSpec(n, "solid", n) for n in SOLID_TEXTURES},
    **{n: TextureSpec(n, "pattern", PATTERN_DOMINANT[n]) for n in PATTERN_TEXTURES},
}


@cache
def render_texture(name: str, size: int = 128):
    """The pattern as a SAPIEN texture (cached: one GPU upload per pattern per process)."""
    import sapien

    img = texture_image(name, size)
    rgba = np.concatenate([img, np.full((*img.shape[:2], 1), 255, np.uint8)], axis=-1)
    # srgb=False: texel values are used as-is, like RenderMaterial.base_color, so the red of a
    # stripe renders exactly like a solid red object (srgb=True would darken and saturate it)
    return sapien.render.RenderTexture2D(np.ascontiguousarray(rgba), "R8G8B8A8Unorm", srgb=False)


def apply_texture(material, name: str) -> None:
    """Set ``material`` (a ``sapien.render.RenderMaterial``) to show texture ``name``."""
    _check(name)
    # texture first, then color: SAPIEN 3 drops a color set before the texture is cleared
    if TEXTURES[name].kind == "solid":
        material.set_base_color_texture(None)
        material.set_base_color([*COLORS[name], 1.0])
    else:
        material.set_base_color_texture(render_texture(name))
        material.set_base_color([1.0, 1.0, 1.0, 1.0])


def render_material(name: str, roughness: float = 0.6):
    """A new ``sapien.render.RenderMaterial`` showing texture ``name`` (needs mesh UVs for patterns)."""
    import sapien

    _check(name)
    mat = sapien.render.RenderMaterial(base_color=[1.0, 1.0, 1.0, 1.0], roughness=roughness, metallic=0.0)
    apply_texture(mat, name)
    return mat


__all__ = [
    "PATTERN_TEXTURES",
    "SOLID_TEXTURES",
    "TEXTURES",
    "TILE",
    "TextureSpec",
    "apply_texture",
    "nearest_color",
    "palette_coverage",
    "render_material",
    "texture_image",
]
