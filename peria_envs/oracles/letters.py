"""The Letters oracle: letter geometry (grasps, free poses), the row planner and one planner per family.

Footprints and finger zones are exact shapely geometry of the glyph outlines (``letters/glyphs.py``,
``letters/grasping.py``),
so that the oracle never places a letter where the open fingers would hit a neighbour.  Rows are
built on ``ROW_BASELINE_X`` (``letters/rows.py``); what counts as a row is the env's
``rows()``.  ``docs/letters.md`` explains both.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from shapely import affinity, prepared
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from peria_envs import workspace
from peria_envs.letters import glyphs, grasping
from peria_envs.letters.grasping import Grasp
from peria_envs.letters.rows import ROW_BASELINE_X, ROW_GAP, ROW_LENGTH, ROW_MAX_GAP, ROW_STRIP, LetterGeom
from peria_envs.oracles import geometry
from peria_envs.oracles.base import Oracle, OracleStep
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN, area_box
from peria_envs.workspace import Area

if TYPE_CHECKING:
    from peria_envs.scene_objects import SceneObject

#: Oracle placements keep ``geometry.PLACE_GAP`` / ``ZONE_MARGIN``; free spots are scanned on this grid.
FREE_STEP = 0.005


def letter_phrase(obj: SceneObject) -> str:
    """'the orange letter N': color + glyph single a letter out (scenes never repeat the pair)."""
    return f"the {obj.color} letter {obj.attrs['letter']}"


def move_instruction(obj: SceneObject, target_phrase: str) -> str:
    return f"move {letter_phrase(obj)} {target_phrase}"


class LettersOracle(Oracle):
    """Letter steps on the env's letters (``env.letters()``, ``env.geom(o)``, ``env.rows()``)."""

    def _obstacles(self, exclude: tuple[SceneObject, ...] = ()) -> list[LetterGeom]:
        ids = {o.id for o in exclude}
        return [self.env.geom(o) for o in self.env.letters() if o.id not in ids]

    def pick_grasps(self, obj: SceneObject) -> list[Grasp]:
        """Grasps of ``obj`` whose open fingers fit between the neighbours where it lies now."""
        others = [g.poly for g in self._obstacles((obj,))]
        union = prepared.prep(unary_union(others)) if others else None
        x, y = obj.xy()
        out = []
        for g in grasping.grasps(self.env.glyph(obj)):
            zones = grasping.world_zones(g, x, y, obj.yaw(), ZONE_MARGIN)
            if union is None or not any(union.intersects(z) for z in zones):
                out.append(g)
        return out

    def place_ok(self, obj: SceneObject, x: float, y: float, yaw: float, grasp_list: list[Grasp],
                 obstacles: list[LetterGeom] | None = None, keep_out: list[object] = ()) -> Grasp | None:
        """The first grasp of ``grasp_list`` that can put ``obj`` at (x, y, yaw), or None."""
        obstacles = self._obstacles((obj,)) if obstacles is None else obstacles
        poly = glyphs.letter_polygon(self.env.glyph(obj), x, y, yaw)
        for o in obstacles:
            if poly.distance(o.poly) < PLACE_GAP:
                return None
        if any(poly.intersects(k) for k in keep_out):
            return None
        for g in grasp_list:
            zones = grasping.world_zones(g, x, y, yaw, ZONE_MARGIN)
            if not any(z.intersects(o.poly) for z in zones for o in obstacles):
                return g
        return None

    def free_pose(
        self, obj: SceneObject, region: Area, keep_out: list[object] = (), protect: list[SceneObject] = (),
        yaw: float = 0.0,
    ) -> tuple[float, float, Grasp] | None:
        """A place for ``obj`` with its footprint inside ``region``: scanned in rows from the
        region's edge nearest the robot, each row from the left, so that successive letters line
        up instead of scattering.  ``protect``: letters that must stay graspable afterwards."""
        g0 = self.env.glyph(obj)
        fp = affinity.rotate(glyphs.footprint(g0), yaw, origin=(0, 0), use_radians=True)
        bx0, by0, bx1, by1 = fp.bounds
        m = 0.004
        lo_x = max(region.x_min, workspace.X_MIN) - bx0 + m
        hi_x = min(region.x_max, workspace.X_MAX) - bx1 - m
        lo_y = max(region.y_min, workspace.Y_MIN) - by0 + m
        hi_y = min(region.y_max, workspace.Y_MAX) - by1 - m
        if lo_x > hi_x or lo_y > hi_y:
            return None
        obstacles = self._obstacles((obj,))
        pick = self.pick_grasps(obj) or list(grasping.grasps(g0))
        union = unary_union([o.poly for o in obstacles]) if obstacles else None
        near = prepared.prep(union.buffer(PLACE_GAP)) if union is not None else None
        zone_hit = prepared.prep(union) if union is not None else None
        keep = prepared.prep(unary_union(list(keep_out))) if keep_out else None
        guard = [(p, self._protect_zones(p, obj)) for p in protect if p is not obj]
        for x in np.arange(lo_x, hi_x + 1e-9, FREE_STEP):
            for y in np.arange(hi_y, lo_y - 1e-9, -FREE_STEP):
                poly = affinity.translate(fp, float(x), float(y))
                if near is not None and near.intersects(poly):
                    continue
                if keep is not None and keep.intersects(poly):
                    continue
                if any(all(any(z.intersects(poly) for z in zs) for zs in zone_sets) for _, zone_sets in guard):
                    continue
                for g in pick:
                    zones = grasping.world_zones(g, float(x), float(y), yaw, ZONE_MARGIN)
                    if zone_hit is None or not any(zone_hit.intersects(z) for z in zones):
                        return float(x), float(y), g
        return None

    def _protect_zones(self, p: SceneObject, mover: SceneObject) -> list[list[Polygon]]:
        """Finger-zone sets of the grasps of ``p`` that are usable now (ignoring the mover)."""
        others = [g.poly for g in self._obstacles((p, mover))]
        x, y = p.xy()
        sets = []
        for g in grasping.grasps(self.env.glyph(p)):
            zones = grasping.world_zones(g, x, y, p.yaw(), ZONE_MARGIN)
            if not any(z.intersects(o) for z in zones for o in others):
                sets.append(zones)
        return sets or [[]]

    def step_letter(self, obj: SceneObject, x: float, y: float, yaw: float, grasp: Grasp, phrase: str,
                    target: str) -> OracleStep:
        """Pick ``obj`` with ``grasp`` and put it down at (x, y, yaw)."""
        ox, oy = obj.xy()
        px, py, pyaw = grasping.tcp_pose(grasp, ox, oy, obj.yaw())
        qx, qy, qyaw = grasping.tcp_pose(grasp, x, y, yaw)
        action = geometry.pick_place_action((px, py), pyaw, (qx, qy), qyaw)
        return OracleStep(action, move_instruction(obj, phrase), obj.id, target)

    def step_to_area(self, obj: SceneObject, region: Area, phrase: str | None = None,
                     keep_out: list[object] = (), protect: list[SceneObject] = ()) -> OracleStep | None:
        spot = self.free_pose(obj, region, keep_out=keep_out, protect=protect)
        if spot is None:
            return None
        x, y, g = spot
        return self.step_letter(obj, x, y, 0.0, g, phrase or f"to the {region.name}", region.name)

    def step_away(self, obj: SceneObject, keep_out: list[object] = (), protect: list[SceneObject] = ()) -> OracleStep | None:
        """Move ``obj`` out of the way: to free table space outside ``keep_out``."""
        spot = None
        for name in workspace.QUADRANTS:
            spot = self.free_pose(obj, workspace.AREAS[name], keep_out=keep_out, protect=protect)
            if spot is not None:
                break
        if spot is None:
            spot = self.free_pose(obj, workspace.WORKSPACE, keep_out=keep_out, protect=protect)
        if spot is None:
            return None
        x, y, g = spot
        area = workspace.quadrant_of(x, y)
        return self.step_letter(obj, x, y, 0.0, g, f"to the {area}", area)

    # ------------------------------------------------------------------ rows
    def _assign(self, keys: list[str], pool: list[SceneObject], fixed: list[SceneObject]) -> list[SceneObject] | None:
        """Letters for ``keys`` (the ``fixed`` prefix first), each letter used once, or None."""
        used = {o.id for o in fixed}
        out = list(fixed)
        for key in keys[len(fixed):]:
            cands = [o for o in pool if self.env.key(o) == key and o.id not in used]
            if not cands:
                return None
            pick = min(cands, key=lambda o: o.id)
            used.add(pick.id)
            out.append(pick)
        return out

    def row_cost(self, keys: list[str], eligible: list[SceneObject],
                 chains: list[list[SceneObject]] | None = None) -> tuple[int, list[SceneObject], int] | None:
        """(moves still needed, best chain, matched prefix length) for spelling ``keys``.

        Moves = letters still to place + letters to take out: those after the matched prefix and
        those lying where the rest of the row will go.  A fresh row (prefix 0) starts on the
        oracle's baseline; it wins ties, since keeping one stray letter as a prefix rarely pays.
        """
        ids = {o.id for o in eligible}
        geos = {o.id: self.env.geom(o) for o in self.env.letters()}
        fresh_plan = self._assign(keys, eligible, [])
        if fresh_plan is None:
            return None
        widths = [glyphs.extent(self.env.glyph(o))[1] for o in fresh_plan]
        total = sum(widths) + ROW_GAP * (len(widths) - 1)
        y_left = workspace.CENTER[1] + min(total, ROW_LENGTH) / 2
        x_mid = ROW_BASELINE_X + glyphs.CAP_HEIGHT / 2
        best = (len(keys) + self._band_blockers(geos, x_mid, y_left + 0.01, y_left - total, set()), [], 0)
        for chain in self.env.rows() if chains is None else chains:
            k = self.env.row_prefix(chain, keys, ids)
            if k == 0:
                continue
            plan = self._assign(keys, eligible, chain[:k])
            if plan is None:
                continue
            need = sum(glyphs.extent(self.env.glyph(o))[1] + ROW_GAP for o in plan[k:])
            y_from = geos[chain[k - 1].id].y_min
            if need > y_from - (workspace.Y_MIN + 0.003) + 1e-9:
                continue
            keep = {o.id for o in chain}
            x_row = float(np.mean([o.xy()[0] for o in chain[:k]]))
            cost = (len(keys) - k) + (len(chain) - k) + self._band_blockers(geos, x_row, y_from, y_from - need, keep)
            if cost < best[0]:
                best = (cost, chain, k)
        return best

    @staticmethod
    def _band_blockers(geos: dict[str, LetterGeom], x: float, y_from: float, y_to: float, keep: set[str]) -> int:
        """Letters (other than ``keep``) lying in the strip a row from y_from to y_to would fill."""
        band = box(x - 0.045, y_to, x + 0.045, y_from)
        return sum(1 for oid, g in geos.items() if oid not in keep and g.poly.intersects(band))

    def row_step(self, keys: list[str], eligible: list[SceneObject],
                 chains: list[list[SceneObject]] | None = None) -> OracleStep | None:
        """Next move towards one row reading ``keys`` left to right, built from ``eligible`` letters."""
        found = self.row_cost(keys, eligible, chains)
        if found is None:
            return None
        _cost, chain, k = found
        plan = self._assign(keys, eligible, chain[:k])
        if plan is None:
            return None
        # letters after the matched prefix are in the way: take the first one out of the row
        if k and len(chain) > k:
            keep = self._row_keep_out(plan, chain[:k])
            return self.step_away(chain[k], keep_out=keep, protect=plan[k:])
        if k >= len(keys):
            return None
        mover = plan[k]
        if k == 0:
            widths = [glyphs.extent(self.env.glyph(o))[1] for o in plan]
            total = sum(widths) + ROW_GAP * (len(plan) - 1)
            y_left = workspace.CENTER[1] + min(total, ROW_LENGTH) / 2
            x = ROW_BASELINE_X - glyphs.baseline(self.env.glyph(mover))
            y = y_left - widths[0] / 2
            phrase = f"to the {workspace.quadrant_of(x, y)}"
            target = workspace.quadrant_of(x, y)
        else:
            prev = chain[k - 1]
            base = np.mean([o.xy()[0] + glyphs.baseline(self.env.glyph(o)) * math.cos(o.yaw()) for o in chain[:k]])
            x = float(base - glyphs.baseline(self.env.glyph(mover)))
            y = self.env.geom(prev).y_min - ROW_GAP - glyphs.extent(self.env.glyph(mover))[1] / 2
            phrase = f"to the right of {letter_phrase(prev)}"
            target = prev.id
        obstacles = self._obstacles((mover,))
        pick = self.pick_grasps(mover)
        g = None
        # a grasp whose fingers need room beside the letter may widen the gap a little (a row
        # tolerates gaps up to ROW_MAX_GAP)
        shifts = np.arange(0.0, ROW_MAX_GAP - ROW_GAP - 0.01 + 1e-9, 0.002) if k else [0.0]
        for dy in shifts:
            g = self.place_ok(mover, x, y - dy, 0.0, pick or list(grasping.grasps(self.env.glyph(mover))), obstacles)
            if g is not None:
                y -= dy
                break
        if g is None:
            # something lies in the slot (or where the fingers go): move it away first
            blocker = self._blocker(mover, x, y, obstacles)
            if blocker is not None and blocker not in chain[:k]:
                keep = self._row_keep_out(plan, chain[:k])
                step = self.step_away(blocker, keep_out=keep, protect=[o for o in plan[k:] if o is not blocker])
                if step is not None:
                    return step
            g = (pick or list(grasping.grasps(self.env.glyph(mover))))[0]
        return self.step_letter(mover, x, y, 0.0, g, phrase, target)

    def _blocker(self, mover: SceneObject, x: float, y: float, obstacles: list[LetterGeom]) -> SceneObject | None:
        poly = glyphs.letter_polygon(self.env.glyph(mover), x, y, 0.0)
        near = [o for o in obstacles if poly.distance(o.poly) < PLACE_GAP]
        if near:
            return near[0].obj
        best = grasping.grasps(self.env.glyph(mover))[0]
        zones = grasping.world_zones(best, x, y, 0.0, ZONE_MARGIN)
        hit = [o for o in obstacles if any(z.intersects(o.poly) for z in zones)]
        return hit[0].obj if hit else None

    def _row_keep_out(self, plan: list[SceneObject], prefix: list[SceneObject]) -> list[object]:
        """Where the finished row will lie (plus finger room): letters moved away avoid it."""
        if prefix:
            g = self.env.geom(prefix[0])
            x = prefix[0].xy()[0]
            y_hi = g.y_max
        else:
            x = ROW_BASELINE_X + glyphs.CAP_HEIGHT / 2
            y_hi = workspace.Y_MAX
        return [box(x - 0.09, workspace.Y_MIN - 0.05, x + 0.09, y_hi + 0.02), area_box(ROW_STRIP)]


# ---------------------------------------------------------------------------------- families
class SortSymmetryOracle(LettersOracle):
    """Intruders out of ``env.region`` first, then the members of the symmetry class in."""

    def plan(self) -> OracleStep | None:
        env = self.env
        members = {o.id for o in env.members()}
        keep_out = [area_box(env.region).buffer(0.01)]
        intruders = [o for o in env.letters() if env.in_region(o, env.region) and o.id not in members]
        pending = sorted(
            (o for o in env.letters() if o.id in members and not env.in_region(o, env.region)),
            key=lambda o: -o.xy()[1],
        )
        for o in intruders:
            step = self.step_away(o, keep_out=keep_out, protect=pending)
            if step is not None:
                return step
        for o in pending:
            step = self.step_to_area(o, env.region, env.area_phrase(), protect=[p for p in pending if p is not o])
            if step is not None:
                return step
        for o in pending:  # nowhere to put it without blocking another: ignore the others
            step = self.step_to_area(o, env.region, env.area_phrase())
            if step is not None:
                return step
        return None


class OrderOracle(LettersOracle):
    """One row reading ``env.target_keys()`` from ``env.row_letters()``."""

    def plan(self) -> OracleStep | None:
        env = self.env
        return self.row_step(env.target_keys(), env.row_letters())


class SpellOracle(LettersOracle):
    """The cheapest row of a word the table can spell (the episode's word wins ties)."""

    def plan(self) -> OracleStep | None:
        env = self.env
        chains = env.rows()
        letters = env.letters()
        best = None
        for w in env.candidates():
            found = self.row_cost(list(w), letters, chains)
            if found is None:
                continue
            cost = (found[0], w != env.word, w)
            if best is None or cost < best[0]:
                best = (cost, w)
        if best is None:
            return None
        return self.row_step(list(best[1]), letters, chains)


__all__ = [
    "FREE_STEP", "LettersOracle", "OrderOracle", "SortSymmetryOracle", "SpellOracle", "letter_phrase",
    "move_instruction",
]
