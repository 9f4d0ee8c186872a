"""VIMA-BENCH "same texture" / "same shape" tasks: put every object that matches a base into it.

``PutSameTextfromGoal`` follows VIMA's ``same_texture`` (``SameColor``): the referenced base has a
base texture T and the matching dragged objects wear T (any shape); distractors wear other dragged
textures.  ``PutSameShapefromGoal`` follows VIMA's ``same_profile`` (``SameProfile``): "the same
shape as {base}" means the same *profile class* (``ShapeSpec.profile``: a container, frame or
pallet is ``square_like``, a bowl or pan ``circle_like``), so the matching objects are the dragged
shapes of the base's profile (block / ring / round) and distractors have any other profile.  This
is VIMA's rule; a base and a dragged object never share a shape name, so matching names is not an
option.

Both: 1-2 bases (the second has another texture and, for the shape task, preferably the other
profile), 2-8 matching objects with one base and 2-3 with two (two 21 cm bases leave too little
table for more), 1-3 distractors, at most 9 dragged objects, nothing starts inside a base (VIMA
rejects such layouts).  Success iff exactly the matching objects have their centre inside the
referenced base (VIMA's containment test, ``VimaEnv.inside``); a distractor inside fails it, and
the oracle takes it out again.  The oracle packs objects flat inside the base where they fit with
the open fingers clear of walls and neighbours, and piles them (3 high at most, 2 in a bowl) on a
matching object already inside where nothing fits flat; the episode sampler packs the same shapes
beforehand and lowers the count to what the base holds, so every sampled
episode is solvable.  Horizon = number of matching objects: 2-8, the catalog's range (a 21 cm
container or frame holds 8 of most shapes, 3 flat with piles on them; a bowl far fewer).
"""

from __future__ import annotations

import numpy as np

from peria_envs import assets, workspace
from peria_envs.oracles import vima_same as oracle
from peria_envs.oracles.packing import capacity
from peria_envs.registration import peria_env
from peria_envs.scene_objects import SceneObject
from peria_envs.tasks.common import LayoutError
from peria_envs.tasks.vima.base import VimaEnv, VimaObjectSpec
from peria_envs.vima import shapes

#: Matching objects an episode samples before the base's capacity lowers the count.
MATCH_RANGE = (2, 8)
DISTRACTOR_RANGE = (1, 3)
#: At most this many dragged objects on the table (the layout keeps 3 cm between footprints).
MAX_DRAGGED = 9
#: With a second base on the table (two 21 cm bases cover half of it) the scene keeps at most
#: TWO_BASES_MATCH matching and TWO_BASES_DRAGGED dragged objects, so that a layout exists.
TWO_BASES_MATCH = 3
TWO_BASES_DRAGGED = 4
#: An object counts as resting on the base floor below this height above it (else it is stacked).
FLAT_Z = 0.015


class _PutSameEnv(VimaEnv):
    """Shared sampling, success check and oracle of the two tasks; subclasses pick the attribute."""

    ATTRIBUTE = ""  # "texture" or "shape"
    ORACLE = oracle.PutSameOracle
    HORIZON = MATCH_RANGE
    FAMILY = "constraint"  # the paper's VIMA "Constraints" category holds them with the sweeps
    VIMA_NAMES = {"base": "base_obj"}

    # ------------------------------------------------------------------ sampling
    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        attrs = self.vima_attributes()
        for _ in range(100):
            specs = self._draw_specs(rng, attrs)
            if specs is not None:
                return specs
        raise RuntimeError(f"{type(self).__name__}: no packable object set at level {self.level}")  # pragma: no cover

    def _draw_specs(self, rng: np.random.Generator, attrs: dict) -> list[VimaObjectSpec] | None:
        raise NotImplementedError

    @staticmethod
    def _fit(base_shape: str, match_shapes: list[str]) -> list[str] | None:
        """The longest packable prefix of ``match_shapes`` if it has 2 or more objects."""
        n = capacity(base_shape, match_shapes)
        return match_shapes[:n] if n >= MATCH_RANGE[0] else None

    def _sample(self, rng: np.random.Generator) -> None:
        order = sorted(range(len(self.object_specs)), key=lambda i: (not self.object_specs[i].is_base, i))
        for i in order:
            spec = self.object_specs[i]
            if spec.is_base:
                x, y, yaw = self.sample_pose(rng, spec.shape, gap=0.03)
            else:
                x, y, yaw = self.sample_pose(rng, spec.shape)
            self.put(i, x, y, yaw)
            if spec.shape not in shapes.BASE_SHAPES and any(self.inside(self._obj(i), b) for b in self.bases()):
                raise LayoutError("a dragged object starts inside a base")  # pragma: no cover
        if not all(self.oracle.graspable(o) for o in self.matching()):
            raise LayoutError("a matching object starts where no grasp clears its neighbours and the base walls")
        base = self.target_base()
        self.prompt_assets["base"] = self.object_asset(base)
        match = self.matching()
        self.horizon = len(match)
        self.slots = {
            "base_id": base.id,
            "base_texture": base.attrs["texture"],
            "base_shape": base.attrs["shape"],
            "matching": ", ".join(o.id for o in match),
        }

    def _obj(self, index: int) -> SceneObject:
        return next(o for o in self.objects if o.attrs["index"] == index)

    # ------------------------------------------------------------------ roles
    def target_base(self) -> SceneObject:
        """The base the prompt shows (role "base")."""
        return next(o for o in self.objects if o.attrs["role"] == "base")

    def matching(self) -> list[SceneObject]:
        """The dragged objects that belong in the target base (role "dragged"), by index."""
        return [o for o in self.objects if o.attrs["role"] == "dragged"]

    # ------------------------------------------------------------------ success
    def _check_success(self) -> tuple[bool, float]:
        base = self.target_base()
        want = {o.id for o in self.matching()}
        inside = {o.id for o in self.dragged() if self.inside(o, base)}
        success = inside == want
        good, bad = len(inside & want), len(inside - want)
        progress = 1.0 if success else max(0.0, min(0.99, (good - bad) / max(len(want), 1)))
        return success, progress

    # ------------------------------------------------------------------ words and piles (the oracle reads them)
    def name_of(self, obj: SceneObject) -> str:
        """``describe`` plus the quadrant when another object has the same texture and shape."""
        text = self.describe(obj)
        twins = [o for o in self.objects if o is not obj and self.describe(o) == text]
        if twins:
            quad = next((q for q in workspace.QUADRANTS if workspace.AREAS[q].contains(*obj.xy())), None)
            if quad is not None and not any(workspace.AREAS[quad].contains(*o.xy()) for o in twins):
                text += f" in the {quad}"
        return text

    def describe_ref(self, obj: SceneObject) -> str:
        return self.name_of(obj)

    def _floor_z(self, base: SceneObject) -> float:
        return float(base.z()) + _FLOOR.get(base.attrs["shape"], 0.0)

    def above(self, obj: SceneObject) -> list[SceneObject]:
        """Dragged objects resting on ``obj`` (higher, footprints overlapping)."""
        fp = self.footprint(obj)
        return [o for o in self.dragged() if o is not obj and o.z() > obj.z() + FLAT_Z and self.footprint(o).intersects(fp)]

    def layer(self, obj: SceneObject, base: SceneObject) -> int:
        """1 for an object on the base floor, 2 on top of one, ... (from its height)."""
        return 1 + max(0, int(round((obj.z() - self._floor_z(base)) / shapes.THICKNESS)))


#: Height of each base's floor above its origin (where a flat object's bottom rests).
_FLOOR: dict[str, float] = {
    "container": shapes.CONTAINER_FLOOR,
    "frame": 0.0,
    "pallet": shapes.PALLET_THICKNESS,
    "pan": shapes.PAN_FLOOR,
    "bowl": assets.BOWL_BOTTOM,
}


def _match_count(rng: np.random.Generator, n_bases: int) -> int:
    """Matching objects to draw (before the base's capacity lowers the count)."""
    hi = MATCH_RANGE[1] if n_bases == 1 else TWO_BASES_MATCH
    return int(rng.integers(MATCH_RANGE[0], hi + 1))


def _distractor_count(rng: np.random.Generator, n_bases: int, n_match: int) -> int:
    """Distractors to draw: 1-3, fewer where the table would be too full."""
    room = (MAX_DRAGGED if n_bases == 1 else TWO_BASES_DRAGGED) - n_match
    return int(rng.integers(DISTRACTOR_RANGE[0], max(DISTRACTOR_RANGE[0], min(DISTRACTOR_RANGE[1], room)) + 1))


def _choice(rng: np.random.Generator, values, n: int | None = None, replace: bool = True):
    vals = list(values)
    if n is None:
        return vals[int(rng.integers(len(vals)))]
    idx = rng.choice(len(vals), size=n, replace=replace)
    return [vals[int(i)] for i in idx]


@peria_env("PutSameTextfromGoal")
class PutSameTextfromGoal(_PutSameEnv):
    """Put every object that wears the texture of the shown base into that base.

    **Task Description:**
    "Put all objects with the same texture as {base} into it." (VIMA-Bench ``same_texture``):
    ``{base}`` shows the referenced base alone; the dragged objects wearing its texture go into it,
    the others stay out.  Horizon: the matching objects (2-8).

    **Randomizations:**
    - 1 or 2 bases (equally likely) of different base shapes where the level has enough, with
      different base textures; the first is the referenced one
    - matching objects: 2-8 with one base, 2-``TWO_BASES_MATCH`` (3) with two, of any dragged shapes
      (drawn with replacement), all in the referenced base's texture, cut to the longest prefix the
      base holds (:func:`capacity`; fewer than 2: the objects are drawn again)
    - 1-3 distractors of any dragged shapes in dragged textures (never the referenced base's),
      fewer where the table would hold more than ``MAX_DRAGGED`` (9) dragged objects,
      ``TWO_BASES_DRAGGED`` (4) with two bases; with two bases, in half the episodes one distractor
      wears the other base's texture
    - bases placed first, then the dragged objects (:meth:`~VimaEnv.sample_pose`), none inside a
      base, and the layout is drawn again until every matching object has a grasp whose fingers clear
      its neighbours and the base walls (:meth:`graspable`)
    - shapes, textures and levels: :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - the dragged objects whose centre lies in the referenced base's inner region
      (:meth:`~VimaEnv.inside`) are exactly the matching ones
    - progress: (matching inside - others inside) / matching, within [0, 0.99] until success
    """

    ATTRIBUTE = "texture"
    TEMPLATE = "Put all objects with the same texture as {base} into it."

    def _draw_specs(self, rng: np.random.Generator, attrs: dict) -> list[VimaObjectSpec] | None:
        n_bases = int(rng.integers(1, 3))
        base_shapes = _choice(rng, attrs["base_shapes"], n_bases, replace=len(attrs["base_shapes"]) < n_bases)
        base_tex = _choice(rng, attrs["base_textures"], n_bases, replace=False)
        n_match = _match_count(rng, n_bases)
        match_shapes = self._fit(base_shapes[0], _choice(rng, attrs["dragged_shapes"], n_match))
        if match_shapes is None:
            return None
        n_dis = _distractor_count(rng, n_bases, len(match_shapes))
        others = [t for t in attrs["dragged_textures"] if t != base_tex[0]]
        dis_tex = _choice(rng, others, n_dis)
        if n_bases == 2 and rng.random() < 0.5:
            dis_tex[0] = base_tex[1]  # a distractor matching the other base: the image decides
        dis_shapes = _choice(rng, attrs["dragged_shapes"], n_dis)
        specs = [VimaObjectSpec("base", base_shapes[0], base_tex[0])]
        if n_bases == 2:
            specs.append(VimaObjectSpec("other_base", base_shapes[1], base_tex[1]))
        specs += [VimaObjectSpec("dragged", s, base_tex[0]) for s in match_shapes]
        specs += [VimaObjectSpec("distractor", s, t) for s, t in zip(dis_shapes, dis_tex)]
        return specs


@peria_env("PutSameShapefromGoal")
class PutSameShapefromGoal(_PutSameEnv):
    """Put every object of the shown base's profile class into that base.

    **Task Description:**
    "Put all objects with the same shape as {base} into it." (VIMA-Bench ``same_profile``; the
    prompt says "same profile as"): the dragged objects whose profile class
    (``ShapeSpec.profile``: square_like or circle_like) is the referenced base's go into it, the
    others stay out.  Horizon: the matching objects (2-8).

    **Randomizations:**
    - the referenced base: a base shape of the level that has a dragged shape of its profile of
      which it holds two (so no bowl at train, L1 and L3, whose only match, the ring, is never
      piled), in a base texture; with probability 0.5 a second base, of the other profile where the
      level has one, in another base texture
    - matching objects: 2-8 with one base, 2-3 with two, of the dragged shapes of the base's profile
      (with replacement), each in a random dragged texture, cut to what the base holds as in
      :class:`PutSameTextfromGoal`
    - 1-3 distractors (as many as in :class:`PutSameTextfromGoal`) of dragged shapes of other
      profiles, in random dragged textures
    - layout as in :class:`PutSameTextfromGoal`; shapes, textures and levels:
      :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - as :class:`PutSameTextfromGoal`: the dragged objects inside the referenced base are exactly
      the matching ones
    """

    ATTRIBUTE = "shape"
    TEMPLATE = "Put all objects with the same shape as {base} into it."
    VIMA_WORDING = (("same shape as", "same profile as"),)  # VIMA-Bench's same_profile prompt

    def _draw_specs(self, rng: np.random.Generator, attrs: dict) -> list[VimaObjectSpec] | None:
        def profile(name: str) -> str:
            return shapes.spec(name).profile

        dragged = list(attrs["dragged_shapes"])
        usable = [
            b for b in attrs["base_shapes"]
            if any(profile(s) == profile(b) and capacity(b, [s, s]) >= MATCH_RANGE[0] for s in dragged)
        ]
        if not usable:
            raise RuntimeError(f"level {self.level}: no base shares a profile with a dragged shape")
        ref = _choice(rng, usable)
        prof = profile(ref)
        n_bases = int(rng.integers(1, 3))
        base_shapes = [ref]
        if n_bases == 2:
            rest = [b for b in attrs["base_shapes"] if b != ref]
            other_profile = [b for b in rest if profile(b) != prof]
            base_shapes.append(_choice(rng, other_profile or rest or [ref]))
        base_tex = _choice(rng, attrs["base_textures"], n_bases, replace=False)
        n_match = _match_count(rng, n_bases)
        match_shapes = self._fit(ref, _choice(rng, [s for s in dragged if profile(s) == prof], n_match))
        if match_shapes is None:
            return None
        n_dis = _distractor_count(rng, n_bases, len(match_shapes))
        dis_shapes = _choice(rng, [s for s in dragged if profile(s) != prof], n_dis)
        specs = [VimaObjectSpec("base", ref, base_tex[0])]
        if n_bases == 2:
            specs.append(VimaObjectSpec("other_base", base_shapes[1], base_tex[1]))
        specs += [VimaObjectSpec("dragged", s, _choice(rng, attrs["dragged_textures"])) for s in match_shapes]
        specs += [VimaObjectSpec("distractor", s, _choice(rng, attrs["dragged_textures"])) for s in dis_shapes]
        return specs


__all__ = ["PutSameShapefromGoal", "PutSameTextfromGoal"]
