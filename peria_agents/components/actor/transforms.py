"""The actor's image, height and action transforms, shared by its training data and its policy.

Labels follow Transporter/CLIPort: the pick pixel and the place pixel come from the oracle's
action through the top camera's calibration (``table_to_pixel`` on the observed surface height),
the pick yaw bin from the pick yaw, and the place rotation bin from the *relative* yaw
(place yaw - pick yaw), both modulo a half turn (the Panda's parallel fingers are symmetric).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch.nn import functional as F

from peria_agents.components.actor.config import CLIPortConfig
from peria_envs.camera import TopCamera


def pool_rgb(rgb: torch.Tensor, pool: int) -> torch.Tensor:
    """uint8 [B, 3, H, W] -> uint8 [B, 3, H/pool, W/pool] by area averaging (rounded)."""
    if pool == 1:
        return rgb
    return F.avg_pool2d(rgb.float(), pool).round().clamp(0, 255).to(torch.uint8)


def height_from_depth(depth_m: torch.Tensor, camera_height: float, pool: int) -> torch.Tensor:
    """Depth along the axis, metres [B, 1, H, W] -> height above the table, average-pooled."""
    d = depth_m.float()
    h = torch.where(d > 0, (camera_height - d).clamp(min=0.0), torch.zeros_like(d))
    return F.avg_pool2d(h, pool) if pool > 1 else h


def wrap_pi(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def yaw_bin(yaw: float, n: int) -> int:
    """Bin of an angle modulo pi into ``n`` bins centred on multiples of pi / n."""
    return int(round((yaw % math.pi) / (math.pi / n))) % n


def action_labels(action: Sequence[float], height: np.ndarray | None, cam: TopCamera, cfg: CLIPortConfig) -> np.ndarray:
    """(pick u, v, yaw bin, place u, v, rotation bin) of an action, at the network resolution."""
    px, py, pyaw, qx, qy, qyaw = (float(a) for a in action)
    pu, pv = cam.pixel_of(px, py, height)
    qu, qv = cam.pixel_of(qx, qy, height)
    return np.array([pu, pv, yaw_bin(pyaw, cfg.pick_rotations), qu, qv, yaw_bin(qyaw - pyaw, cfg.place_rotations)], dtype=np.int64)


def decode_action(pick: Sequence[int], place: Sequence[int], height: np.ndarray | None, cam: TopCamera,
                  cfg: CLIPortConfig) -> np.ndarray:
    """The env action of a pick (u, v, bin) and a place (u, v, rotation bin), inverse of the labels."""
    px, py = cam.table_of(int(pick[0]), int(pick[1]), height)
    qx, qy = cam.table_of(int(place[0]), int(place[1]), height)
    pyaw = (int(pick[2]) * math.pi / cfg.pick_rotations + math.pi / 2) % math.pi - math.pi / 2  # in [-pi/2, pi/2)
    qyaw = wrap_pi(pyaw + int(place[2]) * math.pi / cfg.place_rotations)
    return np.array([px, py, pyaw, qx, qy, qyaw], dtype=np.float32)


def shift_batch(rgb: torch.Tensor, height: torch.Tensor, goal: torch.Tensor, labels: torch.Tensor,
                shifts: torch.Tensor, maps: Sequence[torch.Tensor] = ()) -> tuple[torch.Tensor, ...]:
    """Translate each sample by integer ``shifts`` [B, 2] (du, dv) with zero fill, labels moved
    along (a shift that would push a label outside the image is reduced so it stays inside).
    ``maps``: further per-pixel tensors [B, C, H, W] (e.g. object label maps, 0 = none) moved the
    same way and returned after the labels."""
    b, _, h, w = rgb.shape
    srcs = (rgb, height, goal, *maps)
    out = [torch.zeros_like(t) for t in srcs]
    lab = labels.clone()
    for i in range(b):
        du, dv = int(shifts[i, 0]), int(shifts[i, 1])
        us, vs = labels[i, [0, 3]], labels[i, [1, 4]]
        du = max(min(du, int(w - 1 - us.max())), int(-us.min()))
        dv = max(min(dv, int(h - 1 - vs.max())), int(-vs.min()))
        for src, dst in zip(srcs, out):
            ys, yd = (slice(0, h - dv), slice(dv, h)) if dv >= 0 else (slice(-dv, h), slice(0, h + dv))
            xs, xd = (slice(0, w - du), slice(du, w)) if du >= 0 else (slice(-du, w), slice(0, w + du))
            dst[i, :, yd, xd] = src[i, :, ys, xs]
        lab[i, [0, 3]] += du
        lab[i, [1, 4]] += dv
    return out[0], out[1], out[2], lab, *out[3:]


def table_rotation_sign(cam: TopCamera) -> int:
    """+1 if a counter-clockwise rotation of pixel offsets (u right, v down) is a counter-clockwise
    rotation of the table (x, y), -1 if the camera mirrors it (this top camera: u = -y, v = -x)."""
    u0, v0 = cam.table_to_pixel(0.0, 0.0)
    ux, vx = cam.table_to_pixel(0.1, 0.0)
    uy, vy = cam.table_to_pixel(0.0, 0.1)
    det = (ux - u0) * (vy - v0) - (vx - v0) * (uy - u0)
    return 1 if det > 0 else -1


def turn_pixel(u: float, v: float, phi: float, centre: tuple[float, float]) -> tuple[int, int]:
    """The pixel that pixel (u, v) lands in when the image turns by ``phi`` about ``centre``
    (offsets rotate as ``du' = cos du - sin dv``, ``dv' = sin du + cos dv``)."""
    cu, cv = centre
    c, s = math.cos(phi), math.sin(phi)
    du, dv = u + 0.5 - cu, v + 0.5 - cv
    return int(math.floor(cu + c * du - s * dv)), int(math.floor(cv + s * du + c * dv))


def rotate_batch(rgb: torch.Tensor, height: torch.Tensor, goal: torch.Tensor, labels: torch.Tensor, turns: torch.Tensor,
                 n_pick: int, sign: int, maps: Sequence[torch.Tensor] = ()) -> tuple[torch.Tensor, ...]:
    """Transporter's SE(2) augmentation, rotation part: turn sample ``i`` by ``turns[i]`` pick-yaw bins
    (``turns * pi / n_pick``) about the image centre, zero fill; the pick and place pixels turn with
    the image and the pick yaw bin by ``sign * turns`` (``sign``: :func:`table_rotation_sign`); the
    place bin is relative to the pick yaw, so it is unchanged.  A turn that would carry a label
    outside the image is not applied (that sample stays as it is).  Images are rotated by nearest
    sampling of pixel centres, so a label pixel's content moves exactly with it up to rounding.
    ``maps``: further per-pixel tensors turned the same way, returned after the labels."""
    b, _, h, w = rgb.shape
    srcs = (rgb, height, goal, *maps)
    outs = [t.clone() for t in srcs]
    lab = labels.clone()
    cu, cv = w / 2.0, h / 2.0
    for i in range(b):
        k = int(turns[i])
        if k == 0:
            continue
        phi = k * math.pi / n_pick
        c, s = math.cos(phi), math.sin(phi)
        pu, pv = turn_pixel(float(labels[i, 0]), float(labels[i, 1]), phi, (cu, cv))
        qu, qv = turn_pixel(float(labels[i, 3]), float(labels[i, 4]), phi, (cu, cv))
        if not (0 <= pu < w and 0 <= pv < h and 0 <= qu < w and 0 <= qv < h):
            continue
        # output pixel centre p samples the input at R(-phi) (p - centre) + centre
        ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32) + 0.5 - cv, torch.arange(w, dtype=torch.float32) + 0.5 - cu,
                                indexing="ij")
        su = torch.floor(cu + c * xs + s * ys).long()
        sv = torch.floor(cv - s * xs + c * ys).long()
        ok = (su >= 0) & (su < w) & (sv >= 0) & (sv < h)
        su, sv = su.clamp(0, w - 1), sv.clamp(0, h - 1)
        for src, dst in zip(srcs, outs):
            dst[i] = torch.where(ok, src[i][:, sv, su], torch.zeros((), dtype=src.dtype))
        lab[i, 0], lab[i, 1], lab[i, 3], lab[i, 4] = pu, pv, qu, qv
        lab[i, 2] = (int(labels[i, 2]) + sign * k) % n_pick
    return outs[0], outs[1], outs[2], lab, *outs[3:]
