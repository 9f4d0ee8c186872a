"""The sweep oracle: pushes along the task's lanes, and clearing pushes when another block is in the way.

``plan_on`` plans on a state (block id -> (xy, yaw)), the live one (``state()``) or one the
layout check simulates (``tasks/vima/sweep.py``: a layout whose ideal plan has a blocked push is
redrawn).  Each task's lanes are its ``next_push`` (the bound and line are the env's fixtures).
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Point

from peria_envs import workspace
from peria_envs.executors.push import validate_push
from peria_envs.oracles.base import Oracle, OracleStep
from peria_envs.vima.sweep_geometry import (
    BLADE_HALF,
    BLADE_T2,
    EDGE,
    RADIUS,
    blade_sweep,
    block_footprint,
    mover_path,
    swept_hull,
)

APPROACH_GAP = 0.012  # blade lowered this far behind the block
CORRIDOR_MARGIN = 0.008
#: How the sub-instruction of a clearing push starts ("push the red small block out of the way, ...").
CLEARING_WORDS = "out of the way"


class SweepOracle(Oracle):
    """Pushes of the sweep tasks on the env's blocks (``env.blocks()``), bound and line."""

    def push_for(self, xy: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Blade start / end that push a block at ``xy`` to ``target`` (blade face stops at its face)."""
        d = np.asarray(target, dtype=np.float64) - xy
        d /= max(np.linalg.norm(d), 1e-9)
        start = xy - d * (RADIUS + BLADE_T2 + APPROACH_GAP)
        end = np.asarray(target, dtype=np.float64) - d * (EDGE / 2 + BLADE_T2)
        return start, end

    def corridor_free(self, obj_id: str, xy: np.ndarray, target: np.ndarray, state: dict, walls: bool = False) -> bool:
        """Whether the blade and the pushed block sweep past every other block with a margin.

        With ``walls`` the blade must also stay off the bound's walls on pushes that end outside
        the goal zone (the live oracle; a block off its lane after an off-plan push can have the
        bound's corner in its way).  Pushes into the zone enter through the opening by design;
        a block a few mm off its lane makes the blade graze a side wall there, which is harmless.
        """
        if walls and self.walls_in_the_way(xy, target):
            return False
        return not self.corridor_blockers(obj_id, xy, target, state)

    def blade_hits_walls(self, xy: np.ndarray, target: np.ndarray) -> bool:
        """Whether the blade, swept from its start to its end for this push, crosses a wall."""
        start, end = self.push_for(xy, target)
        return bool(blade_sweep(start, end).intersects(self.env.bound_walls()))

    def walls_in_the_way(self, xy: np.ndarray, target: np.ndarray) -> bool:
        """The wall rule of the live oracle: a push ending outside the goal zone crosses a wall."""
        return not self.env.zone().contains(Point(float(target[0]), float(target[1]))) and self.blade_hits_walls(xy, target)

    #: Room the live oracle keeps between a push (blade and pushed block) and the other blocks.
    EXACT_MARGIN = 0.005

    def exact_free(self, obj_id: str, xy: np.ndarray, target: np.ndarray, state: dict, walls: bool = False) -> bool:
        """``corridor_free`` on exact footprints: what the blade and the pushed block sweep misses
        every other block by ``EXACT_MARGIN`` (the layout check keeps the conservative corridor)."""
        if walls and self.walls_in_the_way(xy, target):
            return False
        start, end = self.push_for(xy, target)
        blade = blade_sweep(start, end)
        moved = swept_hull(block_footprint(xy, float(state[obj_id][1])), np.asarray(target, dtype=np.float64) - xy)
        for other, (oxy, oyaw) in state.items():
            if other == obj_id:
                continue
            fp = block_footprint(oxy, oyaw).buffer(self.EXACT_MARGIN)
            if fp.intersects(blade) or fp.intersects(moved):
                return False
        return True

    def corridor_blockers(self, obj_id: str, xy: np.ndarray, target: np.ndarray, state: dict) -> list[str]:
        """The other blocks in the corridor of the push of ``obj_id`` to ``target``, nearest first."""
        start, end = self.push_for(xy, target)
        d = end - start
        length = float(np.linalg.norm(d))
        d /= max(length, 1e-9)
        n = np.array([-d[1], d[0]])
        reach = RADIUS + CORRIDOR_MARGIN
        found = []
        for other, (oxy, _yaw) in state.items():
            if other == obj_id:
                continue
            rel = oxy - start
            along, perp = float(rel @ d), float(rel @ n)
            if -BLADE_T2 - reach <= along <= length + BLADE_T2 + EDGE + reach and abs(perp) <= BLADE_HALF + reach:
                found.append((along, other))
        return [o for _, o in sorted(found)]

    #: Directions (degrees), lengths (metres) and blade offsets (metres, along the blade; at most
    #: BLADE_HALF - 5 mm, so the blade's end stays 5 mm past the mover's centre) of the clearing
    #: pushes the oracle considers: centred pushes on a 30 degree grid, then blade-shifted ones on
    #: a 10 degree grid (a block touching the mover leaves only a narrow fan of directions, about
    #: 20 degrees wide for two faces in contact, in which the mover slides away and the blade's end
    #: stays clear of the neighbour).
    CLEAR_ANGLES = tuple(range(0, 360, 30))
    CLEAR_ANGLES_SHIFTED = tuple(range(0, 360, 10))
    CLEAR_LENGTHS = (0.05, 0.08, 0.11)
    CLEAR_OFFSETS = (0.0, 0.015, -0.015, 0.025, -0.025, 0.03, -0.03, 0.035, -0.035, 0.04, -0.04, 0.045, -0.045)
    #: Room kept between a clearing push's blade or block and the other blocks (exact footprints).
    CLEAR_MARGIN = 0.002

    def _clearing_push(self, blocker: str, obj_id: str, state: dict):
        """A push that moves ``blocker`` so that the oracle's next plan push has a free corridor.

        A one-step lookahead: centred pushes first (``CLEAR_ANGLES`` x ``CLEAR_LENGTHS``), with
        the plan's conservative corridor; then pushes with the blade shifted along its length
        (``CLEAR_ANGLES_SHIFTED`` x ``CLEAR_LENGTHS`` x ``CLEAR_OFFSETS``), tested on exact
        footprints with ``CLEAR_MARGIN``, which can push one of two blocks that touch while the
        other stays beyond the blade's end (the mover's path is where it goes beyond its own
        footprint and that margin: a neighbour touching it is in the way only if the mover moves
        into it, not when it slides away along their shared face).  Every push must keep the
        mover on the table, its path (a block's radius + 1 cm) off the goal zone and the
        constraint, the blade off the walls;
        the first after which ``_plan_on`` finds a free push wins.  None when none does.
        """
        for exact in (False, True):
            step = self._clearing_search(blocker, obj_id, state, exact)
            if step is not None:
                return step
        return None

    def _clearing_search(self, blocker: str, obj_id: str, state: dict, exact: bool):
        keep_out = self.env.zone().union(self.env.constraint_zone())
        walls = self.env.bound_walls()
        w, m = workspace.WORKSPACE, 0.03
        bxy = np.asarray(state[blocker][0], dtype=np.float64)
        fp = block_footprint(bxy, float(state[blocker][1]))
        others = [block_footprint(oxy, oyaw).buffer(self.CLEAR_MARGIN) for k, (oxy, oyaw) in state.items() if k != blocker]
        for length in self.CLEAR_LENGTHS:
            for deg in self.CLEAR_ANGLES_SHIFTED if exact else self.CLEAR_ANGLES:
                t = math.radians(deg)
                d = np.array([math.cos(t), math.sin(t)])
                n = np.array([-d[1], d[0]])
                dest = bxy + length * d
                if not (w.x_min + m <= dest[0] <= w.x_max - m and w.y_min + m <= dest[1] <= w.y_max - m):
                    continue
                if LineString([tuple(bxy), tuple(dest)]).buffer(RADIUS + 0.01).intersects(keep_out):
                    continue
                if exact:  # the mover's own path does not depend on where the blade sits
                    path = mover_path(fp, length * d, self.CLEAR_MARGIN)
                    if any(o.intersects(path) for o in others):
                        continue
                s0, s1 = self.push_for(bxy, dest)
                for off in self.CLEAR_OFFSETS if exact else (0.0,):
                    a0, a1 = s0 + off * n, s1 + off * n
                    if exact:
                        blade = blade_sweep(a0, a1)
                        if blade.intersects(walls) or any(o.intersects(blade) for o in others):
                            continue
                    elif not self.corridor_free(blocker, bxy, dest, state, walls=True):
                        continue
                    action = np.array([a0[0], a0[1], 0.0, a1[0], a1[1], 0.0], dtype=np.float64)
                    try:
                        validate_push(action)
                    except ValueError:
                        continue
                    after = dict(state)
                    after[blocker] = (dest, state[blocker][1])
                    nxt = self.plan_on(after, clear=True, walls=True, lookahead=False)
                    if nxt is None or not nxt[3]:
                        continue
                    if blocker == obj_id:
                        words = f"{CLEARING_WORDS}, to where it can be swept"
                    else:
                        words = f"{CLEARING_WORDS}, off the path of the {self._texture_of(obj_id)} small block"
                    return action, blocker, dest, True, state[blocker][1], words
        return None

    def _texture_of(self, obj_id: str) -> str:
        return next(o.attrs["texture"] for o in self.env.objects if o.id == obj_id)

    def plan_on(self, state: dict, clear: bool = False, walls: bool | None = None, lookahead: bool = True):
        """The next push on a (real or simulated) state: (action, id, target xy, free, yaw, words).

        With ``clear`` (the live oracle; not the layout check, which rejects blocked plans), a
        push whose corridor another block blocks is preceded by a push that moves the blocker
        out of the corridor (``_clearing_push``); a blocked push is made only when none fits.
        ``walls`` (default: as ``clear``) counts the bound's walls as blocking too.  The live
        oracle also counts a push as free when exact footprints clear it (``exact_free``);
        ``lookahead=False`` (inside the clearing search) plans without clearing.
        """
        walls = clear if walls is None else walls
        zone = self.env.zone()
        n_in = sum(1 for i, (xy, yaw) in state.items() if self.env.role_of(i) == "swept" and zone.contains(block_footprint(xy, yaw)))
        if n_in >= self.env.episode_spec["target_num"]:
            return None
        cands = []
        for obj_id, (xy, yaw) in state.items():
            if self.env.role_of(obj_id) != "swept" or zone.contains(block_footprint(xy, yaw)):
                continue
            nxt = self.next_push(xy, yaw, {k: v for k, v in state.items() if k != obj_id})
            if nxt is None:
                continue
            target, tyaw, phase, words = nxt
            free = self.corridor_free(obj_id, xy, target, state, walls=walls) or (
                clear and self.exact_free(obj_id, xy, target, state, walls=walls))
            # a block off the task's table region (only an off-plan push puts one there) comes last:
            # its later pushes may start beyond the arm's reach (tests/test_env_regressions.py)
            off_table = not workspace.WORKSPACE.contains(float(xy[0]), float(xy[1]))
            cands.append((off_table, not free, -phase, float(np.linalg.norm(np.asarray(target) - xy)),
                          obj_id, target, tyaw, words, free))
        if not cands:
            return None
        cands.sort(key=lambda c: c[:4])
        *_, obj_id, target, tyaw, words, free = cands[0]
        xy = state[obj_id][0]
        if clear and lookahead and not free:
            # move a blocker off the table region it blocks; blocks already swept into the zone
            # stay (a lane push that grazes one of them works, measured at L1-L3); the block itself
            # is moved only when the bound's walls are in its way
            movers = [b for b in self.corridor_blockers(obj_id, xy, target, state)
                      if not zone.contains(block_footprint(*state[b]))]
            if movers or self.walls_in_the_way(xy, target):
                movers.append(obj_id)  # the block itself last (a blocker touching it may not move alone)
            for mover in movers:
                step = self._clearing_push(mover, obj_id, state)
                if step is not None:
                    return step
        start, end = self.push_for(xy, target)
        action = np.array([start[0], start[1], 0.0, end[0], end[1], 0.0], dtype=np.float64)
        return action, obj_id, target, free, tyaw, words

    def state(self) -> dict:
        return {o.id: (o.xy(), o.yaw()) for o in self.env.blocks()}

    def next_step(self) -> OracleStep | None:
        """The next push from the current state; None when done, failed or unsolvable."""
        if not self.env.objects or self.env.failure_reason() is not None or bool(self.env.check_success()[0]):
            return None
        step = self.plan_on(self.state(), clear=True)
        if step is None:
            return None
        action, obj_id, _target, _free, _yaw, words = step
        try:
            validate_push(action)
        except ValueError:
            return None  # the block left the reachable table
        obj = next(o for o in self.env.objects if o.id == obj_id)
        target = "table" if words.startswith(CLEARING_WORDS) else "bound"
        return OracleStep(action.astype(np.float32), f"push the {obj.attrs['texture']} small block {words}", obj_id, target)

    def next_push(self, xy: np.ndarray, yaw: float, state: dict) -> tuple[np.ndarray, float, int, str] | None:
        """(block target xy, target yaw, phase, words) of a swept block's next push, or None."""
        raise NotImplementedError


class NoExceedOracle(SweepOracle):
    """Two lanes into the bound's opening, each block stopped short of the line."""

    def free_slot(self, state: dict, lane: float | None = None) -> np.ndarray | None:
        for slot in self.env.slots_xy:
            if lane is not None and abs(slot[1] - lane) > 1e-6:
                continue
            if all(np.linalg.norm(xy - slot) > 0.03 for xy, _ in state.values()):
                return slot
        return None

    def next_push(self, xy, yaw, state):
        x, y = float(xy[0]), float(xy[1])
        for lane in (self.env.LANE, -self.env.LANE):
            if abs(y - lane) < 0.015 and self.env.open_x - 0.04 < x < self.env.STAGE_X + 0.04:
                slot = self.free_slot(state, lane)
                if slot is not None:
                    return slot, 0.0, 2, f"into {self.env.bound_words()}, short of {self.env.line_words()}"
        slot = self.free_slot(state)
        if slot is None:
            return None
        return (np.array([self.env.STAGE_X, slot[1]]), 0.0, 1, f"in front of the opening of {self.env.bound_words()}")


class NoTouchOracle(SweepOracle):
    """Sideways past the line's free end, along the lane, into the sideways-open bound."""

    def free_slot(self, state: dict) -> np.ndarray | None:
        for slot in self.env.slots_xy:
            if all(np.linalg.norm(xy - slot) > 0.03 for xy, _ in state.values()):
                return slot
        return None

    def next_push(self, xy, yaw, state):
        s = self.env.side
        x, y = float(xy[0]), float(xy[1])
        v = s * y
        clear_of_line = v >= s * self.env.line_end + 0.045
        if abs(x - self.env.LANE_X) < 0.02 and v > s * self.env.open_y + 0.02:
            slot = self.free_slot(state)
            if slot is None:
                return None
            return slot, 0.0, 3, f"into {self.env.bound_words()}"
        if clear_of_line or (x < self.env.LINE_X - 0.03 and v > s * self.env.open_y + 0.03):
            return (np.array([self.env.LANE_X, y]), 0.0, 2,
                    f"past the end of {self.env.line_words()}, in front of the opening of {self.env.bound_words()}")
        if x > self.env.LINE_X + self.env.LINE.width / 2 + RADIUS + 0.005:
            return np.array([x, self.env.corridor_y]), 0.0, 1, f"sideways, beyond the end of {self.env.line_words()}"
        return None


__all__ = ["CLEARING_WORDS", "NoExceedOracle", "NoTouchOracle", "SweepOracle"]
