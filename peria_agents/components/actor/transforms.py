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
                shifts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Translate each sample by integer ``shifts`` [B, 2] (du, dv) with zero fill, labels moved
    along (a shift that would push a label outside the image is reduced so it stays inside)."""
    b, _, h, w = rgb.shape
    out = [torch.zeros_like(rgb), torch.zeros_like(height), torch.zeros_like(goal)]
    lab = labels.clone()
    for i in range(b):
        du, dv = int(shifts[i, 0]), int(shifts[i, 1])
        us, vs = labels[i, [0, 3]], labels[i, [1, 4]]
        du = max(min(du, int(w - 1 - us.max())), int(-us.min()))
        dv = max(min(dv, int(h - 1 - vs.max())), int(-vs.min()))
        for src, dst in zip((rgb, height, goal), out):
            ys, yd = (slice(0, h - dv), slice(dv, h)) if dv >= 0 else (slice(-dv, h), slice(0, h + dv))
            xs, xd = (slice(0, w - du), slice(du, w)) if du >= 0 else (slice(-du, w), slice(0, w + du))
            dst[i, :, yd, xd] = src[i, :, ys, xs]
        lab[i, [0, 3]] += du
        lab[i, [1, 4]] += dv
    return out[0], out[1], out[2], lab
