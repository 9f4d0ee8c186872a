"""Did the actor pick the right *object* and place in the right *region*?  The offline score that
matches what the closed-loop success check accepts.

``offline_eval`` asks for the oracle's exact pixel (within 1 px).  The env accepts more: a pick
anywhere on the block it means, a place anywhere in the named area, on the named bowl or block.
From each test step's stored privileged annotation (object poses and extents at that keyframe):

* **pick object**: the predicted pick, decoded to the table on the observed height, lies on the
  footprint of the block the oracle picks, or of one the pick phrase cannot tell from it (same
  kind, colour and size, when the phrase names no position);
* **place region**: when the place phrase names a workspace area (``workspace.AREAS``: quadrants,
  sides, corners), the predicted place lies in it; otherwise on the footprint of the object the
  oracle places onto (the nearest other object to the oracle's place point: a bowl, a zone, a
  block); steps with no such object keep the 1-pixel test, and so do places named relative to an
  object (Letters' "to the right of the red letter b": the spot beside it, not its footprint, is
  what the success check asks for).

Used by ``error_analysis`` beside the pixel scores.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import torch

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.word_analysis import phrases, word_types
from peria_envs.camera import TopCamera
from peria_envs.workspace import AREAS

REGION_KEYS = ("pick_object", "place_region", "both_region")
#: an object whose centre is within this of the oracle's place point is its place target (metres)
TARGET_RADIUS = 0.06
#: place phrases that name a spot beside an object rather than the object or an area
RELATIVE_PLACES = ("right of", "left of", "next to")


def annotations(ds: CLIPortSteps) -> tuple[list[dict[str, Any]], list[np.ndarray]]:
    """The stored privileged annotation of every step's keyframe and the oracle's action (table
    frame), in the dataset's order (through the datasets' cached episode handles)."""
    from peria_data.torch_datasets import episode_handles

    out, actions = [], []
    for i in range(len(ds)):
        src, j = ds.steps.sources[i]
        h5, traj, t = src.index[j][:3]
        episode = episode_handles(src.root / h5, traj)
        raw = episode.group["annotations"][t]
        out.append(json.loads(raw.decode() if isinstance(raw, bytes) else raw))
        actions.append(episode.actions[t].astype(np.float64))
    return out, actions


def on_footprint(obj: dict[str, Any], x: float, y: float) -> bool:
    """Whether table point (x, y) lies on the object's footprint (its box, turned by its yaw)."""
    (cx, cy), (ex, ey) = obj["position"][:2], obj["extent"][:2]
    c, s = math.cos(obj.get("yaw", 0.0)), math.sin(obj.get("yaw", 0.0))
    dx, dy = x - cx, y - cy
    return abs(c * dx + s * dy) <= ex / 2 and abs(-s * dx + c * dy) <= ey / 2


def nearest(objects: list[dict[str, Any]], x: float, y: float, exclude: str | None = None) -> dict[str, Any] | None:
    cands = [o for o in objects if o["id"] != exclude]
    if not cands:
        return None
    return min(cands, key=lambda o: math.dist(o["position"][:2], (x, y)))


#: the fields of an object record that belong to one instance or to the task, not to its description
#: (VIMA's ``role`` and ``index`` say which part of the prompt an object plays, not what it looks like)
_INSTANCE_FIELDS = frozenset({"id", "position", "quaternion", "yaw", "extent", "pixel_box", "areas", "role", "index"})


def _same_description(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two objects fit the same words: equal on every descriptive field (kind, colour, size
    and the domain's own, such as a letter's glyph and case)."""
    keys = (set(a) | set(b)) - _INSTANCE_FIELDS
    return all(a.get(k) == b.get(k) for k in keys)


def step_regions(ann: dict[str, Any], sub: str, action: np.ndarray, pick_xy: tuple[float, float],
                 place_xy: tuple[float, float], pixel_place_ok: bool) -> tuple[float, float]:
    """(pick object right, place region right) of one step, 1.0 / 0.0."""
    objects = ann.get("objects", [])
    pick_phrase, place_phrase = phrases(sub.strip().rstrip("."))
    target = nearest(objects, float(action[0]), float(action[1]))
    pick_ok = False
    if target is not None:
        choices = [target]
        if "position" not in word_types(pick_phrase):
            choices += [o for o in objects if o is not target and _same_description(o, target)]
        pick_ok = any(on_footprint(o, *pick_xy) for o in choices)
    area = next((name for name in sorted(AREAS, key=len, reverse=True) if name in place_phrase), None)
    if any(r in place_phrase for r in RELATIVE_PLACES):
        place_ok = pixel_place_ok
    elif area is not None:
        place_ok = AREAS[area].contains(*place_xy)
    else:
        onto = nearest(objects, float(action[3]), float(action[4]), exclude=target["id"] if target else None)
        if onto is not None and math.dist(onto["position"][:2], action[3:5]) <= TARGET_RADIUS:
            place_ok = on_footprint(onto, *place_xy)
        else:
            place_ok = pixel_place_ok
    return float(pick_ok), float(place_ok)


def region_scores(ds: CLIPortSteps, preds: tuple[torch.Tensor, torch.Tensor], pixel_scores: list[list[float]],
                  stored: tuple[list[dict[str, Any]], list[np.ndarray]] | None = None) -> list[list[float]]:
    """For every step: 1.0 / 0.0 for each of :data:`REGION_KEYS`, from the actor's decisions
    (``offline_eval.predictions``) and its pixel scores (``offline_eval.step_scores``, for the
    fallback). ``stored``: :func:`annotations` of ``ds``, when the caller has read them already."""
    cam = TopCamera(*ds.cfg.image_size)
    anns, actions = stored if stored is not None else annotations(ds)
    pa, pt = preds
    out = []
    for i, ann in enumerate(anns):
        height = ds.height[i, 0].numpy() if ds.cfg.depth else None
        pick_xy = cam.table_of(int(pa[i, 0]), int(pa[i, 1]), height)
        place_xy = cam.table_of(int(pt[i, 0]), int(pt[i, 1]), height)
        pick, place = step_regions(ann, ds.subinstructions[i], actions[i], pick_xy, place_xy, bool(pixel_scores[i][1]))
        out.append([pick, place, float(pick and place)])
    return out
