"""Privileged per-step annotations: everything the simulator knows about the episode.

Never shown to non-oracle agents (the harness strips ``info["annotations"]``); used to build
captions, VQA and the datasets.  The schema is documented in ``docs/annotations.md``.  The oracle's
entries (``next_subinstruction``, ``next_action``) are computed when first read
(:class:`SceneAnnotation`), not on every step.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from peria_envs import relations, workspace


def pixel_box(env, obj) -> list[int]:
    """[u_min, v_min, u_max, v_max] of the object's bounding box in the top-down image."""
    pose = obj.pose()
    ex, ey, ez = obj.extent
    rot = pose.to_transformation_matrix()[:3, :3]
    corners = []
    for sx in (-0.5, 0.5):
        for sy in (-0.5, 0.5):
            for sz in (-0.5, 0.5) if obj.kind == "block" else (0.0, 1.0):
                local = np.array([sx * ex, sy * ey, sz * ez])
                corners.append(np.asarray(pose.p) + rot @ local)
    uv = np.array([env.table_to_pixel(*c) for c in corners])
    u0, v0 = np.floor(uv.min(axis=0)).astype(int)
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int)
    w, h = env.image_width, env.image_height
    return [int(np.clip(u0, 0, w)), int(np.clip(v0, 0, h)), int(np.clip(u1, 0, w)), int(np.clip(v1, 0, h))]


def object_record(env, obj) -> dict[str, Any]:
    pose = obj.pose()
    rec: dict[str, Any] = {
        "id": obj.id,
        "kind": obj.kind,
        "color": obj.color,
        "size": obj.size,
        "position": [round(float(v), 5) for v in pose.p],
        "quaternion": [round(float(v), 5) for v in pose.q],
        "yaw": round(obj.yaw(), 5),
        "extent": list(obj.extent),
        "pixel_box": pixel_box(env, obj),
        "areas": workspace.areas_containing(*obj.xy()),
    }
    rec.update(obj.attrs)
    return rec


def scene_relations(env) -> list[tuple[str, str, str]]:
    """(relation, subject id, object id or area name) triples."""
    out = []
    blocks = [o for o in env.objects if o.kind == "block"]
    for b in blocks:
        for o in env.objects:
            if o is b:
                continue
            if o.kind == "block" and relations.is_on(b, o):
                out.append(("on", b.id, o.id))
            elif o.kind == "bowl" and relations.in_bowl(b, o):
                out.append(("in_bowl", b.id, o.id))
            elif o.kind == "zone" and relations.in_zone(b, o):
                out.append(("in_zone", b.id, o.id))
    out += env.task_relations()  # VIMA scenes: objects in bases, objects resting on objects
    for o in env.objects:
        for name in workspace.areas_containing(*o.xy()):
            out.append(("in_area", o.id, name))
    return out


#: A VIMA object rests on another when its bottom is 1.5-4.5 cm above the other's and their
#: footprints overlap (objects are 3 cm slabs).
VIMA_ON_DZ = (0.015, 0.045)


def vima_relations(env) -> list[tuple[str, str, str]]:
    """("in_base", object, base) by VIMA's containment test and ("on", upper, lower) for piles."""
    out = []
    dragged = [o for o in env.objects if o.kind == "object"]
    bases = [o for o in env.objects if o.kind == "base"]
    for o in dragged:
        for b in bases:
            if env.inside(o, b):
                out.append(("in_base", o.id, b.id))
    for o in dragged:
        below = [
            p for p in dragged
            if p is not o and VIMA_ON_DZ[0] < o.z() - p.z() < VIMA_ON_DZ[1]
            and env.footprint(o).intersects(env.footprint(p))
        ]
        if below:
            out.append(("on", o.id, max(below, key=lambda p: p.z()).id))
    return out


#: The annotation entries that come from the oracle (computed when first read).
PLAN_KEYS = ("next_subinstruction", "next_action")


def _forcing(name: str) -> Any:
    method = getattr(dict, name)

    def wrapper(self: SceneAnnotation, *args: Any, **kwargs: Any) -> Any:
        self.force()
        return method(self, *args, **kwargs)

    wrapper.__name__ = name
    wrapper.__doc__ = method.__doc__
    return wrapper


class SceneAnnotation(dict):
    """``info["annotations"]``: a dict whose oracle entries (:data:`PLAN_KEYS`) are computed on first read.

    Reading ``next_subinstruction`` or ``next_action``, or the dict as a whole (iterating, ``len``,
    ``items()``, ``==``, ``repr``, ``json.dumps``, pickling ...), calls ``env.plan_next()`` once and
    stores both entries (last, as before); until then the oracle has not run.  The env settles a
    pending annotation just before its next ``step`` or ``reset`` (while anything still holds it),
    so the entries always describe the state the annotation was made in.  Pickled or copied, it
    becomes a plain dict.
    """

    __slots__ = ("_env", "__weakref__")

    def __init__(self, env: Any, fields: dict[str, Any]):
        super().__init__(fields)
        self._env = env

    @property
    def pending(self) -> bool:
        """Whether the oracle entries are still to be computed."""
        return self._env is not None

    def force(self) -> SceneAnnotation:
        """Compute the oracle entries now (once)."""
        env = self._env
        if env is not None:
            step = env.plan_next()
            dict.__setitem__(self, "next_subinstruction", None if step is None else step.subinstruction)
            dict.__setitem__(self, "next_action", None if step is None else [round(float(v), 5) for v in step.action])
            self._env = None
        return self

    def __getitem__(self, key: Any) -> Any:
        if key in PLAN_KEYS:
            self.force()
        return dict.__getitem__(self, key)

    def get(self, key: Any, default: Any = None) -> Any:
        if key in PLAN_KEYS:
            self.force()
        return dict.get(self, key, default)

    def __contains__(self, key: object) -> bool:
        return key in PLAN_KEYS or dict.__contains__(self, key)

    def __eq__(self, other: object) -> bool:
        self.force()
        if isinstance(other, SceneAnnotation):
            other.force()
        return dict.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        return not self.__eq__(other)

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[type, tuple[dict[str, Any]]]:
        return dict, (dict(self.items()),)

    def copy(self) -> dict[str, Any]:
        return dict(self.items())


for _name in ("__iter__", "__len__", "__repr__", "__reversed__", "__or__", "__ror__", "__ior__", "__setitem__",
              "__delitem__", "keys", "items", "values", "pop", "popitem", "setdefault", "update", "clear"):
    setattr(SceneAnnotation, _name, _forcing(_name))
del _name


def scene_annotation(env) -> SceneAnnotation:
    """The privileged annotation of the current state; the oracle's entries come when first read."""
    ann = SceneAnnotation(env, {
        "task": type(env).__name__,
        "instruction": env.instruction,
        "slots": dict(env.slots),
        "horizon": env.horizon,
        "objects": [object_record(env, o) for o in env.objects],
        "relations": [list(r) for r in scene_relations(env)],
    })
    env._pending_annotation = weakref.ref(ann)
    return ann


def settle_pending(env) -> None:
    """Compute the oracle entries of ``env``'s last annotation if anything still holds it (before the
    state changes); called by the env before each ``step`` and ``reset``."""
    ref = env.__dict__.pop("_pending_annotation", None)
    ann = ref() if ref is not None else None
    if ann is not None:
        ann.force()
