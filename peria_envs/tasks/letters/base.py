"""The base of the Letters tasks (``LettersEnv``: the letter pool, layouts, rows) and ``_RowEnv``,
the base of the Orders and Spell families (one row of letters reading a target sequence).

Rows ("read left to right in the top-down view") are defined by :meth:`LettersEnv.rows`; the
tolerances are the ``ROW_*`` constants of ``peria_envs/letters/rows.py`` and ``docs/letters.md``
explains them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import sapien
from shapely import affinity
from shapely.geometry import Polygon

from peria_envs import splits, workspace
from peria_envs.executors.letter import LetterExecutor
from peria_envs.letters import glyphs, grasping, meshes
from peria_envs.letters.rows import (
    FLAT_TILT,
    FLAT_Z,
    ROW_GAP,
    ROW_LENGTH,
    ROW_MAX_GAP,
    ROW_MAX_YAW,
    ROW_MIN_GAP,
    ROW_STRIP,
    ROW_X_TOL,
    LetterGeom,
)
from peria_envs.oracles import geometry
from peria_envs.oracles.geometry import ZONE_MARGIN, area_box
from peria_envs.scene_objects import SceneObject, set_color
from peria_envs.tasks.common import LayoutError, TabletopTask
from peria_envs.workspace import Area

#: Initial layouts: footprints at least LAYOUT_GAP apart, yaw within SPAWN_YAW of upright (so every
#: letter is readable), and one grasp per letter whose finger zones are kept free.
LAYOUT_GAP = 0.02
SPAWN_YAW = 0.3


def _body(actor) -> sapien.physx.PhysxRigidDynamicComponent:
    return actor._objs[0].find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)


class LettersEnv(TabletopTask):
    """Shared machinery of the Letters tasks: the letter pool, layouts, rows and oracle steps.

    What every Letters reset shares (each task's docstring says what it draws itself):

    - glyphs come from the level's glyph set (``splits.yaml``): at train, L1 and L3 every glyph but
      the held-out ones (upper-case J Q X Z, lower-case f k w y); at L2 all 51, and the episode shows
      at least one held-out glyph (:meth:`choose_glyphs`) and a held-out color
    - colors come from the level's palette, which has no gray (blue, red, green, yellow, brown, cyan;
      at L2 orange, purple, pink, white, blue, red, green); a (color, glyph) pair never repeats
    - letters lie flat, yaw uniform in [-``SPAWN_YAW``, ``SPAWN_YAW``], footprints ``LAYOUT_GAP``
      apart and 3 mm inside the region, outside the task's ``avoid`` areas, each with one grasp whose
      finger zones no other letter covers (:meth:`spawn_letters`); a layout that already satisfies
      the instruction is redrawn
    - L1 draws from the training distribution with other layout seeds; L3 draws a held-out
      paraphrase (and, in two Spell tasks, a held-out target word)
    """

    DOMAIN = "letters"
    #: Actors per glyph in the pool (Spell tasks need repeated letters).
    LETTER_COPIES = 1

    # ------------------------------------------------------------------ scene
    def _load_task_scene(self, options: dict) -> None:
        self.letter_pool: dict[str, list] = {}
        self.pool["letter"] = []
        for g in self.letter_pool_glyphs():
            actors = []
            for k in range(self.LETTER_COPIES):
                stem = f"{'U' if g.isupper() else 'L'}{g.lower()}"
                actor = meshes.build_letter(self.scene, f"letter_{stem}_{k}", g)
                actors.append(actor)
                self.pool["letter"].append(actor)
            self.letter_pool[g] = actors

    def _dry_task_pools(self, make: Callable[[], Any]) -> None:
        """Stand-ins for the letter pool (:func:`~peria_envs.tasks.common.sample_episode`)."""
        self.letter_pool = {g: [make() for _ in range(self.LETTER_COPIES)] for g in self.letter_pool_glyphs()}
        self.pool["letter"] = [a for actors in self.letter_pool.values() for a in actors]

    def _park_all(self) -> None:
        """Park as the base does, but let the parked letters float (gravity off) instead of lying
        on the floor: ~100 resting letters of up to 26 convex pieces each would otherwise cost the
        solver more than the whole task."""
        super()._park_all()
        for actor in self.pool.get("letter", []):
            _body(actor).disable_gravity = True

    def add_letter(self, glyph: str, color: str, x: float, y: float, yaw: float = 0.0) -> SceneObject:
        """Put the next free pool actor of ``glyph`` on the table, flat, at (x, y, yaw)."""
        used = sum(1 for o in self.objects if o.kind == "letter" and o.attrs["letter"] == glyph)
        pool = self.letter_pool[glyph]
        if used >= len(pool):
            raise LayoutError(f"pool of letter {glyph!r} exhausted ({len(pool)})")
        actor = pool[used]
        set_color(actor, color)
        _body(actor).disable_gravity = False
        actor.set_pose(sapien.Pose(p=[float(x), float(y), 0.0005], q=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]))
        k = len(self.objects)
        obj = SceneObject(
            f"{color}_letter_{glyph}_{k}",
            "letter",
            color,
            None,
            actor,
            glyphs.extent(glyph),
            attrs={"letter": glyph, "case": glyphs.case_of(glyph)},
        )
        self.objects.append(obj)
        return obj

    # ------------------------------------------------------------------ state queries
    def letters(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "letter"]

    @staticmethod
    def glyph(obj: SceneObject) -> str:
        return obj.attrs["letter"]

    @staticmethod
    def key(obj: SceneObject) -> str:
        """Case-insensitive letter identity, for orders and spelling."""
        return obj.attrs["letter"].lower()

    def geom(self, obj: SceneObject) -> LetterGeom:
        poly = glyphs.letter_polygon(self.glyph(obj), *obj.xy(), obj.yaw())
        return LetterGeom(obj, poly, *poly.bounds)

    @staticmethod
    def is_flat(obj: SceneObject) -> bool:
        rot = obj.pose().to_transformation_matrix()[:3, :3]
        tilt = math.acos(float(np.clip(rot[2, 2], -1.0, 1.0)))
        return abs(obj.z()) <= FLAT_Z and tilt <= FLAT_TILT

    def in_region(self, obj: SceneObject, region: Area) -> bool:
        return region.contains(*obj.xy())

    # ------------------------------------------------------------------ rows
    def rows(self, letters: list[SceneObject] | None = None) -> list[list[SceneObject]]:
        """Chains of row-adjacent letters, each read left to right (decreasing y).

        Two letters are adjacent when both rest flat and upright, their centres are within
        ROW_X_TOL of each other in x and the gap between their bounding boxes along y lies in
        [ROW_MIN_GAP, ROW_MAX_GAP]; each letter links to its nearest such right neighbour.
        """
        items = [o for o in (self.letters() if letters is None else letters) if self.is_flat(o)]
        items = [o for o in items if abs(geometry.wrap_angle(o.yaw())) <= ROW_MAX_YAW]
        geo = {o.id: self.geom(o) for o in items}
        right: dict[str, tuple[float, SceneObject]] = {}
        for a in items:
            ga = geo[a.id]
            best = None
            for b in items:
                if b is a:
                    continue
                gb = geo[b.id]
                if b.xy()[1] >= a.xy()[1] or abs(b.xy()[0] - a.xy()[0]) > ROW_X_TOL:
                    continue
                gap = ga.y_min - gb.y_max
                if ROW_MIN_GAP <= gap <= ROW_MAX_GAP and (best is None or gap < best[0]):
                    best = (gap, b)
            if best is not None:
                right[a.id] = best
        # a letter claimed by two left neighbours keeps the nearer one
        claimed: dict[str, tuple[float, str]] = {}
        for aid, (gap, b) in right.items():
            if b.id not in claimed or gap < claimed[b.id][0]:
                claimed[b.id] = (gap, aid)
        links = {aid: b for aid, (gap, b) in right.items() if claimed[b.id][1] == aid}
        heads = [o for o in items if o.id not in {b.id for b in links.values()}]
        chains = []
        for h in sorted(heads, key=lambda o: -o.xy()[1]):
            chain = [h]
            while chain[-1].id in links and len(chain) <= len(items):
                chain.append(links[chain[-1].id])
            chains.append(chain)
        return chains

    @staticmethod
    def row_aligned(chain: list[SceneObject]) -> bool:
        xs = np.array([o.xy()[0] for o in chain])
        return bool(np.all(np.abs(xs - np.median(xs)) <= ROW_X_TOL))

    def row_text(self, chain: list[SceneObject]) -> str:
        return "".join(self.key(o) for o in chain)

    # ------------------------------------------------------------------ layout sampling
    @staticmethod
    def letter_pool_glyphs() -> tuple[str, ...]:
        """Glyphs with actors in the pool: those of any level (``splits.yaml``), in GLYPHS order."""
        used = {g for level in splits.LEVELS for g in splits.attributes("letters", level)["letters"]}
        return tuple(g for g in glyphs.GLYPHS if g in used)

    def glyph_set(self) -> tuple[str, ...]:
        """The glyphs scenes of this level draw from (``splits.yaml``): at train/L1/L3 every glyph
        but the held-out ones (one case of J Q X Z f k w y), at L2 all of them."""
        return splits.attributes("letters", self.level)["letters"]

    def heldout_glyphs(self) -> tuple[str, ...]:
        """The held-out glyphs an episode of this level must show: those of ``splits.yaml`` at L2,
        none at other levels (where the glyph set has none)."""
        if self.level != "L2":
            return ()
        held = set(splits.heldout_attributes("letters").get("letters", ()))
        return tuple(g for g in self.glyph_set() if g in held)

    def _uses_heldout_object(self) -> bool:
        """An L2 scene holds a held-out color (as in Blocks&Bowls) and a held-out glyph; the
        samplers plant the glyph (:meth:`choose_glyphs`), the color is resampled for."""
        held = set(splits.heldout_attributes("letters").get("letters", ()))
        has_glyph = not held or any(self.glyph(o) in held for o in self.letters())
        return super()._uses_heldout_object() and has_glyph

    def choose_glyphs(self, rng: np.random.Generator, pool: list[str] | tuple[str, ...], n: int,
                      plant: bool = True) -> list[str]:
        """``n`` distinct glyphs of ``pool``.  At L2 (with ``plant``) the first one is a held-out
        glyph of ``pool`` when it has one, so that the episode shows a novel letter-case; at other
        levels this is exactly ``rng.choice(pool, size=n, replace=False)``."""
        held = [g for g in self.heldout_glyphs() if g in pool] if plant else []
        if not held:
            return [str(g) for g in rng.choice(list(pool), size=n, replace=False)]
        first = str(rng.choice(held))
        rest = [g for g in pool if g != first]
        return [first, *(str(g) for g in rng.choice(rest, size=n - 1, replace=False))]

    def palette(self) -> tuple[str, ...]:
        """The level's palette (``splits.yaml``); it has no gray: thin gray strokes barely stand out."""
        return splits.attributes("letters", self.level)["colors"]

    def letter_colors(self, rng: np.random.Generator, glyph_list: list[str]) -> list[str]:
        """A palette color per letter; a (color, glyph) pair never repeats in a scene."""
        colors = list(self.palette())
        out: list[str] = []
        for g in glyph_list:
            taken = {c for c, h in zip(out, glyph_list) if h == g}
            free = [c for c in colors if c not in taken]
            out.append(str(rng.choice(free)))
        return out

    def spawn_letters(
        self, rng: np.random.Generator, glyph_list: list[str], region: Area = workspace.WORKSPACE,
        avoid: tuple[Area, ...] = (), regions: list[Area] | None = None,
    ) -> list[SceneObject]:
        """Scatter letters (shuffled) in ``region``, clear of ``avoid`` areas and of each other.

        Each letter keeps one grasp whose finger zones no other letter may cover, so that every
        initial letter can be picked.
        """
        order = list(rng.permutation(len(glyph_list)))
        colors = self.letter_colors(rng, glyph_list)
        placed: list[tuple[object, list[Polygon]]] = []
        out: dict[int, SceneObject] = {}
        avoid_boxes = [area_box(a) for a in avoid]
        for i in order:
            g = glyph_list[i]
            reg = regions[i] if regions is not None else region
            pose = self._sample_pose(rng, g, reg, avoid_boxes, placed)
            if pose is None:
                raise LayoutError("no free spot for a letter")
            x, y, yaw, poly, zones = pose
            placed.append((poly, zones))
            out[i] = self.add_letter(g, colors[i], x, y, yaw)
        return [out[i] for i in range(len(glyph_list))]

    def _sample_pose(self, rng, glyph, region: Area, avoid_boxes, placed):
        fp = glyphs.footprint(glyph)
        lo_x, lo_y = max(region.x_min, workspace.X_MIN), max(region.y_min, workspace.Y_MIN)
        hi_x, hi_y = min(region.x_max, workspace.X_MAX), min(region.y_max, workspace.Y_MAX)
        for _ in range(200):
            yaw = float(rng.uniform(-SPAWN_YAW, SPAWN_YAW))
            rot = affinity.rotate(fp, yaw, origin=(0, 0), use_radians=True)
            bx0, by0, bx1, by1 = rot.bounds
            if hi_x - bx1 - 0.003 <= lo_x - bx0 + 0.003 or hi_y - by1 - 0.003 <= lo_y - by0 + 0.003:
                return None
            x = float(rng.uniform(lo_x - bx0 + 0.003, hi_x - bx1 - 0.003))
            y = float(rng.uniform(lo_y - by0 + 0.003, hi_y - by1 - 0.003))
            poly = affinity.translate(rot, x, y)
            if any(poly.intersects(b) for b in avoid_boxes):
                continue
            if any(poly.distance(p) < LAYOUT_GAP or any(poly.intersects(z) for z in zs) for p, zs in placed):
                continue
            for g in grasping.grasps(glyph):
                zones = grasping.world_zones(g, x, y, yaw, ZONE_MARGIN)
                if not any(z.intersects(p) for z in zones for p, _ in placed):
                    return x, y, yaw, poly, zones
        return None

    def _make_executor(self) -> LetterExecutor:
        """The executor that turns the wrist by exactly the commanded turn (a d must not become a p).

        Without the retract home after each primitive: the Letters envs have always run so (their
        executor used to be swapped in after the home pose was computed on a base executor, which
        left its home unset), and every committed Letters episode was made so.
        """
        return LetterExecutor(self.agent.robot._objs[0], self.scene.px, self.sim_freq, retract=False)

    def _reset_task(self, rng: np.random.Generator, options: dict) -> None:
        super()._reset_task(rng, options)
        if bool(self._check_success()[0]):  # pragma: no cover - _sample rejects such layouts
            raise RuntimeError(f"{type(self).__name__}: sampled an already solved layout")

    def _finish_sample(self) -> None:
        """Reject layouts that already satisfy the instruction (e.g. letters that happen to spell)."""
        if bool(self._check_success()[0]):
            raise LayoutError("layout already solved")

    # ------------------------------------------------------------------ row reading
    def row_prefix(self, chain: list[SceneObject], keys: list[str], eligible: set[str]) -> int:
        """How many letters of ``chain`` from its start read ``keys`` (eligible, in line)."""
        k = 0
        x0 = chain[0].xy()[0] if chain else 0.0
        while k < len(chain) and k < len(keys):
            o = chain[k]
            if self.key(o) != keys[k] or o.id not in eligible or abs(o.xy()[0] - x0) > ROW_X_TOL:
                break
            k += 1
        return k


class _RowEnv(LettersEnv):
    """Tasks whose goal is one row of letters reading a target sequence."""

    def _fits(self, glyph_list: list[str]) -> bool:
        return sum(glyphs.extent(g)[1] for g in glyph_list) + ROW_GAP * (len(glyph_list) - 1) <= ROW_LENGTH

    def _spawn_row_scene(self, rng, chosen: list[str]) -> None:
        self.spawn_letters(rng, chosen, avoid=(ROW_STRIP,))
        self._finish_sample()

