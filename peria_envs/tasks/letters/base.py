"""The 9 Letters tasks (PERIA Appendix A.2 + Table 4): Shape, Orders and Spell, text prompts.

Letters are extruded DejaVu Sans Bold glyphs of both cases (``peria_envs/letters/glyphs.py``), one
actor per glyph in a pool built once per env, colored per episode.  Every task follows the
Blocks&Bowls contract (``tasks/common.py``): ``_sample`` draws slots and a layout, ``_check_success``
returns (success, progress in [0, 1]) from simulator poses, and ``ORACLE`` names the oracle
(``peria_envs/oracles/letters.py``), which plans from the current state.  Geometry (footprints,
finger zones) is exact shapely geometry of the glyph outline.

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
from peria_envs.base_env import SceneObject, _set_color
from peria_envs.letter_executor import LetterExecutor
from peria_envs.letters import glyphs, words
from peria_envs.letters.rows import (  # noqa: F401 - re-exported: the row tolerances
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
from peria_envs.oracles import letters as oracle
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN, area_box
from peria_envs.registration import peria_env
from peria_envs.tasks.common import LayoutError, TabletopTask, sample_count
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
                actor = glyphs.build_letter(self.scene, f"letter_{stem}_{k}", g)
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
        _set_color(actor, color)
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
            for g in glyphs.grasps(glyph):
                zones = glyphs.world_zones(g, x, y, yaw, ZONE_MARGIN)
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


# ====================================================================== Shape family
class _SortSymmetryEnv(LettersEnv):
    """Move exactly the letters of one symmetry class into a target area."""

    FAMILY = "shape"
    ORACLE = oracle.SortSymmetryOracle
    SYMMETRY_KIND = ""
    N_DISTRACTORS = (2, 4)
    region: Area

    def members(self) -> list[SceneObject]:
        return [o for o in self.letters() if glyphs.has_symmetry(self.glyph(o), self.SYMMETRY_KIND)]

    def _check_success(self):
        members = {o.id for o in self.members()}
        inside = [o for o in self.letters() if self.in_region(o, self.region)]
        good = sum(1 for o in inside if o.id in members)
        bad = len(inside) - good
        ok = good == len(members) and bad == 0
        return ok, float(max(good - bad, 0) / max(len(members), 1))

    def _sample_glyphs(self, rng) -> list[str]:
        pool = self.glyph_set()
        members = sorted(g for g in glyphs.SYMMETRY[self.SYMMETRY_KIND] if g in pool)
        others = [g for g in pool if g not in glyphs.SYMMETRY[self.SYMMETRY_KIND]]
        n = sample_count(rng, *self.HORIZON)
        d = sample_count(rng, *self.N_DISTRACTORS)
        # L2: a held-out glyph of this symmetry class among the members (every class has one)
        chosen = self.choose_glyphs(rng, members, n)
        chosen += self.choose_glyphs(rng, others, d, plant=False)
        self.horizon = n
        return chosen

    def area_phrase(self) -> str:
        return f"to the {self.region.name}"


@peria_env("SortVerticalSymmBlockstoArea")
class SortVerticalSymmBlockstoArea(_SortSymmetryEnv):
    """Move exactly the letters with a vertical mirror axis into the bottom side strip.

    **Task Description:**
    "Sort the vertically symmetrical letters to the bottom side.": the letters of the ``vertical``
    class of ``glyphs.SYMMETRY`` go into the bottom side (``workspace.AREAS["bottom side"]``), the
    others stay out.  Horizon: the members (2-7).

    **Randomizations:**
    - 2-7 different member glyphs of the level's set (at L2 the first is a held-out one: X or w) and
      2-4 different non-member glyphs, redrawn until the members fit in one line of the strip
      (their widths + ``PLACE_GAP`` each within ``ROW_LENGTH``)
    - every letter starts outside the strip
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - the letters whose centre lies in the strip are exactly the members
    - progress: max(members inside - other letters inside, 0) / members
    """

    TEMPLATE = "Sort the vertically symmetrical letters to the bottom side."
    SYMMETRY_KIND = "vertical"
    HORIZON = (2, 7)

    def _sample(self, rng):
        self.slots = {"area": "bottom side"}
        self.region = workspace.AREAS["bottom side"]
        chosen = self._sample_glyphs(rng)
        widths = sum(glyphs.extent(g)[1] + PLACE_GAP for g in chosen[: self.horizon])
        if widths > ROW_LENGTH:
            raise LayoutError("members do not fit in one row of the bottom side")
        self.spawn_letters(rng, chosen, avoid=(self.region,))
        self._finish_sample()


@peria_env("SortHorizontalSymmBlockstoArea")
class SortHorizontalSymmBlockstoArea(_SortSymmetryEnv):
    """Move exactly the letters with a horizontal mirror axis into the quadrant that starts empty.

    **Task Description:**
    "Sort the horizontally symmetrical letters to the blank space.": the letters of the
    ``horizontal`` class of ``glyphs.SYMMETRY`` go into the quadrant left blank, the others stay out.
    Horizon: the members (2-6).

    **Randomizations:**
    - the blank quadrant: one of the four (``slots["area"]``; the instruction does not name it)
    - 2-6 different member glyphs of the level's set (at L2 the first is a held-out one: X) and 2-4
      different non-member glyphs, all outside the blank quadrant
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - the letters whose centre lies in the quadrant are exactly the members
    - progress: max(members inside - other letters inside, 0) / members
    """

    TEMPLATE = "Sort the horizontally symmetrical letters to the blank space."
    SYMMETRY_KIND = "horizontal"
    HORIZON = (2, 6)

    def _sample(self, rng):
        blank = str(rng.choice(workspace.QUADRANTS))
        self.slots = {"area": blank}
        self.region = workspace.AREAS[blank]
        chosen = self._sample_glyphs(rng)
        self.spawn_letters(rng, chosen, avoid=(self.region,))
        self._finish_sample()

    def area_phrase(self) -> str:
        return f"to the {self.region.name}"


@peria_env("SortCentralSymmBlockstoArea")
class SortCentralSymmBlockstoArea(_SortSymmetryEnv):
    """Move exactly the point-symmetric letters into a corner square.

    **Task Description:**
    "Sort the centrally symmetrical letters to the {corner} corner.": the letters of the ``central``
    class of ``glyphs.SYMMETRY`` (unchanged by a half turn) go into the corner square, the others
    stay out.  Horizon: the members (2-4).

    **Randomizations:**
    - the corner: one of the four (``workspace.DIRECTIONS``)
    - 2-4 different member glyphs of the level's set (at L2 the first is a held-out one: X or Z) and
      2-4 different non-member glyphs, all outside the corner square
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - the letters whose centre lies in the corner square are exactly the members
    - progress: max(members inside - other letters inside, 0) / members
    """

    TEMPLATE = "Sort the centrally symmetrical letters to the {corner} corner."
    SYMMETRY_KIND = "central"
    HORIZON = (2, 4)

    def _sample(self, rng):
        corner = str(rng.choice(workspace.DIRECTIONS))
        self.slots = {"corner": corner}
        self.region = workspace.AREAS[f"{corner} corner"]
        chosen = self._sample_glyphs(rng)
        self.spawn_letters(rng, chosen, avoid=(self.region,))
        self._finish_sample()


# ====================================================================== Orders family
class _RowEnv(LettersEnv):
    """Tasks whose goal is one row of letters reading a target sequence."""

    def _fits(self, glyph_list: list[str]) -> bool:
        return sum(glyphs.extent(g)[1] for g in glyph_list) + ROW_GAP * (len(glyph_list) - 1) <= ROW_LENGTH

    def _spawn_row_scene(self, rng, chosen: list[str]) -> None:
        self.spawn_letters(rng, chosen, avoid=(ROW_STRIP,))
        self._finish_sample()


class _OrderEnv(_RowEnv):
    FAMILY = "orders"
    ORACLE = oracle.OrderOracle
    REVERSE = False
    HORIZON = (3, 8)

    def row_letters(self) -> list[SceneObject]:
        return self.letters()

    def target_keys(self) -> list[str]:
        return sorted((self.key(o) for o in self.row_letters()), reverse=self.REVERSE)

    def _others_ok(self, chain: list[SceneObject]) -> bool:
        return True

    def _check_success(self):
        keys = self.target_keys()
        ids = {o.id for o in self.row_letters()}
        best = 0
        ok = False
        for chain in self.rows():
            k = self.row_prefix(chain, keys, ids)
            if k == len(chain):
                best = max(best, k)
            if k == len(keys) == len(chain) and self.row_aligned(chain):
                ok = True
        return ok, float(best / max(len(keys), 1))

    def _sample(self, rng):
        self.slots = {}
        for _ in range(20):
            chosen = self._sample_glyphs(rng)
            if self._fits([g for g in chosen if self._in_row(g)]):
                break
        else:
            raise LayoutError("row too long")
        self._spawn_row_scene(rng, chosen)

    def _in_row(self, glyph: str) -> bool:
        return True

    def _sample_glyphs(self, rng) -> list[str]:
        n = sample_count(rng, *self.HORIZON)
        self.horizon = n
        return self.choose_glyphs(rng, self.glyph_set(), n)



@peria_env("PutLettersAlphabeticalOrder")
class PutLettersAlphabeticalOrder(_OrderEnv):
    """Line up every letter in one row, in alphabetical order.

    **Task Description:**
    "Put the letters on the table in alphabetical order.": one row, read left to right in the
    top-down image, of all the letters sorted case-insensitively.  Horizon: the letters (3-8).

    **Randomizations:**
    - 3-8 different glyphs of the level's set (at L2 the first is a held-out one), redrawn (20
      tries) until they fit in one row across the table (``ROW_LENGTH``, ``ROW_GAP`` apart)
    - every letter starts outside ``ROW_STRIP``, the strip along the near edge where the oracle
      builds the row
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (:meth:`LettersEnv.rows`: letters resting flat within ``FLAT_Z`` / ``FLAT_TILT``,
      within ``ROW_MAX_YAW`` of upright, neighbours' centres within ``ROW_X_TOL`` in x and their
      bounding boxes ``ROW_MIN_GAP`` to ``ROW_MAX_GAP`` apart in y) holds every letter in sorted
      order (a letter's two cases in either order), all centres within ``ROW_X_TOL`` of the row's
      median x
    - progress: the longest row that reads the start of the order / the letters
    """

    TEMPLATE = "Put the letters on the table in alphabetical order."


@peria_env("PutLettersRevAlphabeticalOrder")
class PutLettersRevAlphabeticalOrder(_OrderEnv):
    """Line up every letter in one row, in reverse alphabetical order.

    **Task Description:**
    "Put the letters on the table in reverse alphabetical order.": as
    :class:`PutLettersAlphabeticalOrder`, sorted from Z to A.  Horizon: the letters (3-8).

    **Randomizations:**
    - as :class:`PutLettersAlphabeticalOrder`

    **Success Conditions:**
    - as :class:`PutLettersAlphabeticalOrder`, the row reading the letters in reverse order
    """

    TEMPLATE = "Put the letters on the table in reverse alphabetical order."
    REVERSE = True


@peria_env("SortConsLettersOrder")
class SortConsLettersOrder(_OrderEnv):
    """Line up the consonants in one alphabetical row, without the vowels.

    **Task Description:**
    "Sort the consonants from all letters in order.": the consonants (``glyphs.VOWELS`` are a e i o
    u, so y counts as a consonant) form one row in alphabetical order; no vowel is part of that row.
    Horizon: the consonants (2-8).

    **Randomizations:**
    - 2-8 different consonant glyphs of the level's set (at L2 the first is a held-out one; all of
      them are consonants) and 1-3 different vowel glyphs, redrawn (20 tries) until the consonants
      fit in one row across the table
    - every letter starts outside ``ROW_STRIP``
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) holds exactly the consonants, in
      alphabetical order, all centres within ``ROW_X_TOL`` of its median x; vowels may lie anywhere
      else
    - progress: the longest row that reads the start of that order / the consonants
    """

    TEMPLATE = "Sort the consonants from all letters in order."
    HORIZON = (2, 8)
    N_VOWELS = (1, 3)

    def row_letters(self) -> list[SceneObject]:
        return [o for o in self.letters() if self.key(o) not in glyphs.VOWELS]

    def _in_row(self, glyph: str) -> bool:
        return glyph.lower() not in glyphs.VOWELS

    def _sample_glyphs(self, rng) -> list[str]:
        n = sample_count(rng, *self.HORIZON)
        v = sample_count(rng, *self.N_VOWELS)
        cons = [g for g in self.glyph_set() if g.lower() not in glyphs.VOWELS]
        vows = [g for g in self.glyph_set() if g.lower() in glyphs.VOWELS]
        self.horizon = n
        # L2: the held-out glyph goes among the consonants (all held-out letters are consonants)
        return self.choose_glyphs(rng, cons, n) + self.choose_glyphs(rng, vows, v, plant=False)


# ====================================================================== Spell family
class _SpellEnv(_RowEnv):
    """Spell one word of a shipped list (any case) as a row; the other letters are distractors."""

    FAMILY = "spell"
    ORACLE = oracle.SpellOracle
    WORD_LIST = ""
    LETTER_COPIES = 2
    N_DISTRACTORS = (2, 3)
    HORIZON = (4, 8)

    def accepted(self, text: str) -> bool:
        return text in words.word_set(self.WORD_LIST) and len(text) >= self.min_len()

    def min_len(self) -> int:
        return 1

    def candidates(self) -> list[str]:
        """Words the letters on the table can spell that this task accepts."""
        found = words.spellable_words((self.glyph(o) for o in self.letters()), self.WORD_LIST)
        return [w for w in found if self.accepted(w)]

    def _check_success(self):
        best = 0.0
        for chain in self.rows():
            text = self.row_text(chain)
            if self.accepted(text) and self.row_aligned(chain):
                return True, 1.0
            # partial credit: the longest prefix of an acceptable word this row starts
            for w in self._progress_words():
                k = 0
                while k < min(len(text), len(w)) and text[k] == w[k]:
                    k += 1
                if k == len(text):
                    best = max(best, k / len(w))
        return False, float(best)

    def _progress_words(self) -> list[str]:
        return [self.word]

    # sampling ---------------------------------------------------------------------
    def word_choices(self) -> list[str]:
        lo, hi = self.HORIZON
        # L3: the held-out target words of splits.yaml (accepted but never the target in training)
        return self.slot_values("word", [w for w in words.load(self.WORD_LIST) if lo <= len(w) <= hi])

    def _glyphs_for(self, rng, word: str) -> list[str] | None:
        """A glyph (either case) per letter of ``word``.  L2: one letter whose held-out case
        exists (drawn among them) takes that case, e.g. the ``k`` of KDD-like words."""
        held = set(self.heldout_glyphs())
        plant = [i for i, c in enumerate(word) if held & {c.upper(), c}]
        forced = int(rng.choice(plant)) if plant else -1  # no draw outside L2: training unchanged
        out: list[str] = []
        for i, c in enumerate(word):
            opts = [g for g in (c.upper(), c) if g in self.glyph_set()]
            if i == forced:
                opts = [g for g in opts if g in held]
            opts = [g for g in dict.fromkeys(opts) if out.count(g) < self.LETTER_COPIES]
            if not opts:
                return None
            out.append(str(rng.choice(opts)))
        return out

    def _sample(self, rng):
        self.slots = {}
        choices = self.word_choices()
        for _ in range(50):
            word = str(rng.choice(choices))
            chosen = self._glyphs_for(rng, word)
            if chosen is None or not self._fits(chosen):
                continue
            n_d = sample_count(rng, *self.N_DISTRACTORS)
            pool = [g for g in self.glyph_set() if chosen.count(g) < self.LETTER_COPIES]
            # L2, a word without a letter of held-out case: a held-out distractor instead
            extra = self.choose_glyphs(rng, pool, n_d, plant=not set(chosen) & set(self.heldout_glyphs()))
            if self._scene_ok(word, [*chosen, *extra]):
                break
        else:
            raise LayoutError("no word scene")
        self.word = word
        self.slots = {"word": word}
        self.horizon = len(word)
        self._spawn_row_scene(rng, [*chosen, *extra])

    def _scene_ok(self, word: str, letters: list[str]) -> bool:
        """No shorter accepted word is spellable (so spelling ``word`` is the oracle's shortest)."""
        found = [w for w in words.spellable_words(letters, self.WORD_LIST) if self.accepted(w)]
        return all(len(w) >= len(word) for w in found)


@peria_env("SpellLongWords")
class SpellLongWords(_SpellEnv):
    """Spell, in one row, a word as long as the letters on the table allow.

    **Task Description:**
    "Spell a word that is as long as possible.": any word of ``data/words/english.txt`` of the
    longest length that the letters on the table can spell counts.  Horizon: that length (4-8).

    **Randomizations:**
    - a word of the list with 4-8 letters; each of its letters as a glyph of either case that the
      level has (at L2 one letter with a held-out case takes it), at most ``LETTER_COPIES`` of a glyph
    - 2-3 different distractor glyphs (at L2 a held-out one if the word has none)
    - redrawn (50 tries) until the word's letters fit in one row and the longest listed word all
      the letters spell has the word's length (``max_len``)
    - every letter starts outside ``ROW_STRIP``; layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) reads, case-insensitively, a listed word
      of ``max_len`` letters, all centres within ``ROW_X_TOL`` of its median x
    - progress: the longest row that reads the start of the planted word / its length
    """

    TEMPLATE = "Spell a word that is as long as possible."
    WORD_LIST = "english"

    def _reset_task(self, rng, options):
        self.max_len = 0
        super()._reset_task(rng, options)

    def min_len(self) -> int:
        return self.max_len

    def accepted(self, text: str) -> bool:
        return text in words.word_set(self.WORD_LIST) and len(text) == self.max_len

    def _scene_ok(self, word: str, letters: list[str]) -> bool:
        if words.longest_spellable(letters, self.WORD_LIST) != len(word):
            return False
        self.max_len = len(word)
        return True

    def _progress_words(self) -> list[str]:
        return [self.word]


@peria_env("SpellCSConfName")
class SpellCSConfName(_SpellEnv):
    """Spell, in one row, the name of a top CS conference.

    **Task Description:**
    "Spell out the name of a top CS conference.": any name of ``data/words/cs_conferences.txt``
    counts.  Horizon: the planted name's length (4-8; 3 at L3).

    **Randomizations:**
    - a name of the list with 4-8 letters; at L3 one of the held-out three-letter names of
      ``splits.yaml`` (``L3_pairs``; www never, as the pool outside L2 has two W's); its letters and
      2-3 distractors drawn as in :class:`SpellLongWords`
    - redrawn (50 tries) until the name's letters fit in one row and no shorter listed name is
      spellable
    - every letter starts outside ``ROW_STRIP``; layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) reads, case-insensitively, a listed name,
      all centres within ``ROW_X_TOL`` of its median x
    - progress: the longest row that reads the start of the planted name / its length
    """

    TEMPLATE = "Spell out the name of a top CS conference."
    WORD_LIST = "cs_conferences"
    HORIZON = (4, 8)


@peria_env("SpellTransName")
class SpellTransName(_SpellEnv):
    """Spell, in one row, the name of a common means of transportation.

    **Task Description:**
    "Spell out the name of a common transportation.": any word of
    ``data/words/transportation.txt`` counts.  Horizon: the planted word's length (4-8; 3 at L3).

    **Randomizations:**
    - a word of the list with 4-8 letters; at L3 one of the held-out three-letter words of
      ``splits.yaml`` (car, bus, van, cab, jet); its letters and 2-3 distractors drawn as in
      :class:`SpellLongWords`
    - redrawn (50 tries) until the word's letters fit in one row and no shorter listed word is
      spellable
    - every letter starts outside ``ROW_STRIP``; layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) reads, case-insensitively, a listed word,
      all centres within ``ROW_X_TOL`` of its median x
    - progress: the longest row that reads the start of the planted word / its length
    """

    TEMPLATE = "Spell out the name of a common transportation."
    WORD_LIST = "transportation"
    HORIZON = (4, 8)


ALL_TASKS = [
    SortVerticalSymmBlockstoArea,
    SortHorizontalSymmBlockstoArea,
    SortCentralSymmBlockstoArea,
    PutLettersAlphabeticalOrder,
    PutLettersRevAlphabeticalOrder,
    SortConsLettersOrder,
    SpellLongWords,
    SpellCSConfName,
    SpellTransName,
]

__all__ = [t.__name__ for t in ALL_TASKS] + ["ALL_TASKS", "LettersEnv", "ROW_X_TOL", "ROW_MAX_GAP"]
