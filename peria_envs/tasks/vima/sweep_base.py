"""VIMA-Bench's two sweep tasks (``sweep_without_exceeding`` / ``sweep_without_touching``).

One env step is one *push* of the spatula held by the real Panda (``peria_envs/push_executor.py``,
control mode ``"push"``).  The scene (VIMA-Bench's ``SweepObjectsToZoneBase``): a pile of N small
blocks of the swept texture, N distractor blocks of another texture, a three-sided rectangle (the
bound) and a flat constraint line; N is 1-3 with VIMA's "easy" probabilities (1: 0.5, 2: 0.25,
3: 0.25).  The prompt's ``{quantity}`` (any / one / two / three / all, VIMA's ``det_to_integer``)
fixes the target number.

Rules (VIMA's ``check_success``): success iff exactly the target number of swept blocks lie
entirely inside the goal zone, no distractor has any part in it, and the constraint was never
violated; sweeping more than the target number is a failure, as is any block falling off the
table.  The constraint is checked *during* every push, every ``CHECK_EVERY`` physics steps
(VIMA: every 50 steps at 240 Hz = 0.21 s; here every 5 at 100 Hz = 0.05 s), and once more on the
settled state.  A violation ends the episode as failed (``info["failure"]``, ManiSkill's ``fail``).

- SweepNoExceedCons: the bound opens away from the robot and the line crosses it; the goal zone is
  the part of the bound between the line and the opening.  Violation: any part of any block on or
  beyond the line (VIMA's constraint zone is the line itself; here also everything past it, so a
  block that jumped the line between two checks still counts).
- SweepNoTouchCons: the bound opens sideways, and the line lies between the pile and the bound,
  reaching past the bound's opening, so blocks must go around its free end.  Violation: any part of
  any block inside the line's footprint (VIMA's ``is_touching_zone``).  The spatula may pass over
  the line (VIMA checks objects only).

The geometry is mirrored left/right at random (``side``).  Layouts are rejection-sampled until the
oracle's whole plan, simulated on the layout, has a free corridor for every push.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import sapien
import torch
from shapely import affinity
from shapely.geometry import Polygon
from shapely.ops import unary_union

from peria_envs import splits
from peria_envs.base_env import SceneObject, _yaw_quat
from peria_envs.oracles import sweep as oracle
from peria_envs.push_executor import PushExecutor, build_spatula, validate_push
from peria_envs.registration import peria_env
from peria_envs.tasks.common import LayoutError
from peria_envs.tasks.vima_common import VimaEnv, VimaObjectSpec, texture_color
from peria_envs.vima import sweep_assets
from peria_envs.vima.sweep_assets import BoundGeometry, LineGeometry
from peria_envs.vima.sweep_geometry import EDGE, actor_footprint, block_footprint, rect

DET_TO_INTEGER = {"any": 1, "one": 1, "two": 2, "three": 3}
#: VIMA's "easy" distribution of the number of swept blocks.
SWEPT_COUNT_PROBS = {1: 0.5, 2: 0.25, 3: 0.25}
#: Constraint checks during a push, in physics steps (100 Hz).
CHECK_EVERY = 5
class _SweepEnv(VimaEnv):
    """Shared scene, rules and oracle of the two sweep tasks."""

    FAMILY = "constraint"
    TEMPLATE = ""
    VIMA_NAMES = {"object": "swept_obj"}  # {bounds} and {constraint} are VIMA-Bench's names too
    VERB = ""  # "exceeding" / "touching"
    PUSHES_PER_BLOCK = 2
    BOUND = BoundGeometry(depth=0.16, width=0.20)
    LINE = LineGeometry(length=0.26)

    PRIMITIVE = "push"

    def __init__(self, *args, control_mode: str | None = None, **kwargs):
        if control_mode == "pick_place":
            raise ValueError(f"{type(self).__name__} is a sweep task: use control_mode='push'")
        super().__init__(*args, control_mode=control_mode, **kwargs)

    # ------------------------------------------------------------------ scene
    #: the episode's objects are sampled from this stream of the layout seed (kept from the first
    #: version of these tasks, so that their committed results stay valid)
    SPEC_STREAM = 2

    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        """Swept and distractor small blocks, the bound and the line (not VIMA library shapes:
        ``_load_extra_scene`` builds them); also fills ``self.episode_spec``."""
        attrs = self.vima_attributes()
        dragged, bases = list(attrs["dragged_textures"]), list(attrs["base_textures"])
        counts = sorted(SWEPT_COUNT_PROBS)
        n = int(counts[rng.choice(len(counts), p=[SWEPT_COUNT_PROBS[c] for c in counts])])
        swept_choices = dragged
        if self.level == "L2":  # novel objects: the swept blocks always wear a held-out texture
            held = set(splits.heldout_attributes("vima")["dragged_textures"])
            swept_choices = [t for t in dragged if t in held] or dragged
        swept_tex = str(rng.choice(swept_choices))
        distractor_tex = str(rng.choice([t for t in dragged if t != swept_tex]))
        bound_tex = str(rng.choice(bases))
        line_tex = str(rng.choice([t for t in bases if t != bound_tex]))
        dets = [k for k, v in DET_TO_INTEGER.items() if v <= n] + ["all"]
        det = str(rng.choice(dets))
        self.episode_spec: dict[str, Any] = {
            "n_swept": n, "swept_texture": swept_tex, "distractor_texture": distractor_tex,
            "bound_texture": bound_tex, "line_texture": line_tex, "quantity": det,
            "target_num": DET_TO_INTEGER.get(det, n),
        }
        return (
            [VimaObjectSpec("swept", "small_block", swept_tex)] * n
            + [VimaObjectSpec("distractor", "small_block", distractor_tex)] * n
            + [VimaObjectSpec("bound", "three_sided_rectangle", bound_tex), VimaObjectSpec("constraint", "line", line_tex)]
        )

    def _load_extra_scene(self, options: dict) -> None:
        spec = self.episode_spec
        n = spec["n_swept"]
        swept_tex, distractor_tex = spec["swept_texture"], spec["distractor_texture"]
        bound_tex, line_tex = spec["bound_texture"], spec["line_texture"]
        self.spatula = build_spatula(self.scene)
        self.sweep_blocks = [sweep_assets.build_small_block(self.scene, f"swept_block_{i}", swept_tex) for i in range(n)]
        self.distractor_blocks = [
            sweep_assets.build_small_block(self.scene, f"distractor_block_{i}", distractor_tex) for i in range(n)
        ]
        self.bound_actor = sweep_assets.build_three_sided_rectangle(self.scene, "bound", bound_tex, self.BOUND)
        self.line_actor = sweep_assets.build_line(self.scene, "line", line_tex, self.LINE)
        self.pool["sweep"] = [*self.sweep_blocks, *self.distractor_blocks, self.bound_actor, self.line_actor]

    def _make_executor(self) -> PushExecutor:
        return PushExecutor(self.agent.robot._objs[0], self.scene.px, self.sim_freq, self.spatula,
                            monitor=self._monitor, monitor_every=CHECK_EVERY)

    def _robot_render_bodies(self):
        bodies = super()._robot_render_bodies()
        rb = self.spatula._objs[0].find_component_by_type(sapien.render.RenderBodyComponent)
        if rb is not None and rb not in bodies:
            bodies.append(rb)  # the spatula belongs to the arm: hidden in top views, like the hand
        return bodies

    def _settle_objects(self, steps: int = 30) -> None:
        for _ in range(steps):
            self._executor.track_spatula()
            self.scene.px.step()

    # ------------------------------------------------------------------ layout
    def _reset_task(self, rng: np.random.Generator, options: dict) -> None:
        self.violated = False
        self.violation: str | None = None
        super()._reset_task(rng, options)
        self._executor.place_spatula(self._executor.home_qpos(self.agent.keyframes["rest"].qpos))

    def _add(self, actor, kind: str, texture: str, extent, xy, yaw: float, role: str, shape: str, z: float = 0.0):
        actor.set_pose(sapien.Pose(p=[float(xy[0]), float(xy[1]), z], q=_yaw_quat(yaw)))
        name = f"{texture}_{shape}_{sum(1 for o in self.objects if o.kind == kind)}".replace(" ", "_")
        obj = SceneObject(name, kind, texture_color(texture), "small" if kind == "small_block" else None, actor,
                          tuple(float(v) for v in extent), attrs={"shape": shape, "texture": texture, "role": role})
        self.objects.append(obj)
        return obj

    def _sample(self, rng: np.random.Generator) -> None:
        spec = self.episode_spec
        self.side = 1 if rng.random() < 0.5 else -1
        self._sample_fixtures(rng)
        self.objects = []
        g, lg = self.BOUND, self.LINE
        self.bound = self._add(self.bound_actor, "bound", spec["bound_texture"], (*g.outer, g.wall_height),
                               self.bound_xy, self.bound_yaw, "bound", "three-sided rectangle")
        self.line = self._add(self.line_actor, "line", spec["line_texture"], (lg.width, lg.length, lg.thickness),
                              self.line_xy, 0.0, "constraint", "line")
        pile, dpile = self._pile_regions()
        placed: list[np.ndarray] = []
        for actor, region, role, tex in (
            *[(a, pile, "swept", spec["swept_texture"]) for a in self.sweep_blocks],
            *[(a, dpile, "distractor", spec["distractor_texture"]) for a in self.distractor_blocks],
        ):
            xy = self._free_xy(rng, region, placed)
            placed.append(xy)
            self._add(actor, "small_block", tex, (EDGE, EDGE, EDGE), xy, float(rng.uniform(-math.pi, math.pi)),
                      role, "small block", z=EDGE / 2)
        self.horizon = self.PUSHES_PER_BLOCK * spec["target_num"]
        self._check_layout()
        self.slots = {
            "quantity": spec["quantity"],
            "object_texture": spec["swept_texture"],
            "bounds_texture": spec["bound_texture"],
            "constraint_texture": spec["line_texture"],
        }
        swept = [o for o in self.objects if o.attrs["role"] == "swept"]
        self.prompt_assets = {
            "object": self.object_asset(swept[0]),
            "bounds": self.object_asset(self.bound),
            "constraint": self.object_asset(self.line),
        }

    @staticmethod
    def _free_xy(rng, region, placed, gap: float = 0.055) -> np.ndarray:
        x0, x1, y0, y1 = region
        for _ in range(200):
            xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            if all(np.linalg.norm(xy - p) >= gap for p in placed):
                return xy
        raise LayoutError("no free spot in the pile")

    def _check_layout(self) -> None:
        """Simulate the oracle's plan on ideal block motions; reject layouts where it gets stuck."""
        state = {o.id: (o.xy().copy(), o.yaw()) for o in self.blocks()}
        for _ in range(self.horizon):
            step = self.oracle.plan_on(state)
            if step is None or not step[3]:
                raise LayoutError("the oracle's plan has a blocked push")
            obj_id, target = step[1], step[2]
            state[obj_id] = (np.asarray(target, dtype=np.float64), step[4])
        if self._n_in_zone(state) != self.episode_spec["target_num"]:
            raise LayoutError("the oracle's plan does not reach the goal in horizon pushes")

    # ------------------------------------------------------------------ task geometry (subclasses)
    def _sample_fixtures(self, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _pile_regions(self) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float]]:
        raise NotImplementedError

    def zone(self) -> Polygon:
        """The goal zone (table frame)."""
        raise NotImplementedError

    def constraint_zone(self) -> Polygon:
        """Where no part of a block may ever be."""
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def blocks(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "small_block"]

    def swept(self) -> list[SceneObject]:
        return [o for o in self.blocks() if o.attrs["role"] == "swept"]

    def distractors(self) -> list[SceneObject]:
        return [o for o in self.blocks() if o.attrs["role"] == "distractor"]

    def role_of(self, obj_id: str) -> str:
        return next(o.attrs["role"] for o in self.objects if o.id == obj_id)

    def _n_in_zone(self, state: dict) -> int:
        zone = self.zone()
        return sum(1 for i, (xy, yaw) in state.items() if self.role_of(i) == "swept" and zone.contains(block_footprint(xy, yaw)))

    def in_zone(self, obj: SceneObject) -> bool:
        return bool(self.zone().contains(actor_footprint(obj)))

    def touches_zone(self, obj: SceneObject) -> bool:
        return bool(self.zone().intersects(actor_footprint(obj)))

    def violates(self, obj: SceneObject) -> bool:
        return bool(self.constraint_zone().intersects(actor_footprint(obj)))

    def _monitor(self) -> None:
        """Called by the executor every CHECK_EVERY physics steps during a push."""
        if self.violated:
            return
        for o in self.blocks():
            if self.violates(o):
                self.violated = True
                self.violation = f"{o.id} {self.VERB} the line"
                return

    def failure_reason(self) -> str | None:
        """Why the episode has failed (VIMA's ``failure``), or None."""
        self._monitor()
        if self.violated:
            return self.violation
        if any(self.touches_zone(o) for o in self.distractors()):
            return "a distractor is in the bound"
        n = sum(self.in_zone(o) for o in self.swept())
        if n > self.episode_spec["target_num"]:
            return f"{n} blocks in the bound, {self.episode_spec['target_num']} asked"
        if any(o.z() < -0.02 for o in self.blocks()):
            return "a block fell off the table"
        return None

    def _check_success(self) -> tuple[bool, float]:
        if self.failure_reason() is not None:
            return False, 0.0
        n = sum(self.in_zone(o) for o in self.swept())
        target = self.episode_spec["target_num"]
        return n == target, min(n, target) / target

    def evaluate(self) -> dict:
        out = super().evaluate()
        fail = bool(self.objects) and self.failure_reason() is not None
        out["fail"] = torch.tensor([fail])
        out["failure"] = torch.tensor([fail])
        return out

    def get_info(self) -> dict:
        info = super().get_info()
        if self.objects:
            info["failure_reason"] = self.failure_reason()
            if self.last_primitive is not None and "primitive" in info:
                info["primitive"]["pushed"] = getattr(self.last_primitive, "pushed", 0.0)
        return info

    # ------------------------------------------------------------------ stepping
    def _step_push(self, action):
        a = validate_push(action)
        self.last_primitive = self._executor.push(a[0:2], a[3:5])
        self._heightmap = None
        return torch.as_tensor(a[None])

    # ------------------------------------------------------------------ fixtures and words (the oracle reads them)
    def bound_walls(self):
        """The bound's three walls on the table (world frame), from ``BOUND`` and its pose."""
        g = self.BOUND
        d, w, t = g.depth / 2, g.width / 2, g.wall_thickness
        local = unary_union([rect(-d - t, -d, -w - t, w + t), rect(-d - t, d, w, w + t), rect(-d - t, d, -w - t, -w)])
        rotated = affinity.rotate(local, self.bound_yaw, origin=(0, 0), use_radians=True)
        return affinity.translate(rotated, float(self.bound_xy[0]), float(self.bound_xy[1]))

    # words
    def bound_words(self) -> str:
        return f"the {self.episode_spec['bound_texture']} three-sided rectangle"

    def line_words(self) -> str:
        return f"the {self.episode_spec['line_texture']} line"


# ====================================================================== without exceeding
@peria_env("SweepNoExceedCons")
class SweepNoExceedCons(_SweepEnv):
    """Sweep blocks into the part of a bound in front of a line that crosses it, never past the line.

    **Task Description:**
    "Sweep {quantity} {object} into {bounds} without exceeding {constraint}." (VIMA-Bench
    ``sweep_without_exceeding``), with the spatula's push primitive: exactly the asked number of
    swept blocks must end in the goal zone, the part of the three-sided bound between the line and
    its opening.  Horizon: 2 pushes per block asked (2, 4 or 6).

    **Randomizations:**
    - N = 1, 2 or 3 swept small blocks (probabilities ``SWEPT_COUNT_PROBS``: 0.5, 0.25, 0.25) of one
      dragged texture (at L2 a held-out one) and N distractor blocks of another; the bound and the
      line in two different base textures
    - the quantity: any, one, two or three (at most N) or all, equally likely (``DET_TO_INTEGER``;
      "all" asks for N)
    - the bound (``BOUND``, 16 x 20 cm) centred at ``BOUND_CENTER``, open away from the robot; the
      line (``LINE``, 26 cm) across it at a fraction of its depth from the back wall uniform in
      ``LINE_RANGE`` (0.15-0.32)
    - mirrored left/right with probability 0.5; at the table's far end the swept blocks on one
      side, the distractors on the other, centres 5.5 cm apart, yaw uniform in [-pi, pi]
    - a layout is drawn again until the oracle's plan, simulated on ideal block motions, has a free
      corridor for every push and reaches the goal in horizon pushes
    - textures and levels: :class:`~peria_envs.tasks.vima_common.VimaEnv`

    **Success Conditions:**
    - exactly the asked number of swept blocks lie entirely in the goal zone (the hull of each
      block's 8 corners), and nothing failed
    - fails (``info["failure"]``): any part of a block on or beyond the line, checked every
      ``CHECK_EVERY`` physics steps during a push and on the settled state, and latched; a
      distractor touching the zone; more swept blocks in the zone than asked; a block fallen off
      the table (below z = -2 cm)
    - progress: min(swept blocks in the zone, asked) / asked, 0 after a failure
    """

    ORACLE = oracle.NoExceedOracle

    TEMPLATE = "Sweep {quantity} {object} into {bounds} without exceeding {constraint}."
    VERB = "exceeded"
    HORIZON = (2, 6)
    PUSHES_PER_BLOCK = 2
    BOUND = BoundGeometry(depth=0.16, width=0.20)
    LINE = LineGeometry(length=0.26)
    BOUND_CENTER = (-0.22, 0.0)
    #: VIMA's constraint_range: the line's position as a fraction of the bound's depth (from the back)
    LINE_RANGE = (0.15, 0.32)
    STAGE_X = -0.085
    LANE = 0.045

    def _sample_fixtures(self, rng):
        bx, by = self.BOUND_CENTER
        self.bound_xy, self.bound_yaw = np.array([bx, by]), 0.0
        r = float(rng.uniform(*self.LINE_RANGE))
        self.line_x = bx + (r - 0.5) * self.BOUND.depth
        self.line_xy = np.array([self.line_x, by])
        self.open_x = bx + self.BOUND.depth / 2
        deep = self.line_x + self.LINE.width / 2 + 0.035
        s = self.side
        self.slots_xy = [np.array([deep, s * self.LANE]), np.array([deep, -s * self.LANE]),
                         np.array([deep + 0.045, s * self.LANE])]

    def _pile_regions(self):
        s = self.side
        pile = (-0.04, 0.07, *sorted((s * 0.03, s * 0.25)))
        dpile = (-0.04, 0.07, *sorted((-s * 0.11, -s * 0.26)))
        return pile, dpile

    def zone(self) -> Polygon:
        bx, by = self.BOUND_CENTER
        return rect(self.line_x + self.LINE.width / 2, self.open_x, by - self.BOUND.width / 2, by + self.BOUND.width / 2)

    def constraint_zone(self) -> Polygon:
        by = self.BOUND_CENTER[1]
        return rect(-1.0, self.line_x + self.LINE.width / 2, by - self.LINE.length / 2, by + self.LINE.length / 2)


# ====================================================================== without touching
@peria_env("SweepNoTouchCons")
class SweepNoTouchCons(_SweepEnv):
    """Sweep blocks around the free end of a line into a sideways-open bound, never touching the line.

    **Task Description:**
    "Sweep {quantity} {object} into {bounds} without touching {constraint}." (VIMA-Bench
    ``sweep_without_touching``), with the spatula's push primitive: the line lies between the
    blocks and the bound, so the blocks go around its free end; exactly the asked number of swept
    blocks must end in the bound.  Horizon: 3 pushes per block asked (3, 6 or 9).

    **Randomizations:**
    - blocks, textures and the quantity as in :class:`SweepNoExceedCons`
    - the bound (``BOUND``, 18 cm deep x 14 cm wide) at x = ``LANE_X``, opening sideways; the line
      (``LINE``, 32 cm) along y at x = ``LINE_X``, its free end at a distance from the table's centre
      line uniform in ``LINE_END`` (2-5 cm), on the bound's open side
    - mirrored left/right with probability 0.5; beyond the line (seen from the bound) the swept
      blocks within 15 cm of its free end, the distractors farther along it, centres 5.5 cm apart,
      yaw uniform in [-pi, pi]
    - layouts are drawn again as in :class:`SweepNoExceedCons`
    - textures and levels: :class:`~peria_envs.tasks.vima_common.VimaEnv`

    **Success Conditions:**
    - exactly the asked number of swept blocks lie entirely in the bound's inner rectangle, and
      nothing failed
    - fails (``info["failure"]``): any part of a block inside the line's footprint, checked as in
      :class:`SweepNoExceedCons`; the other failures as there
    - progress: min(swept blocks in the bound, asked) / asked, 0 after a failure
    """

    ORACLE = oracle.NoTouchOracle

    TEMPLATE = "Sweep {quantity} {object} into {bounds} without touching {constraint}."
    VERB = "touched"
    HORIZON = (3, 9)
    PUSHES_PER_BLOCK = 3
    BOUND = BoundGeometry(depth=0.18, width=0.14)
    LINE = LineGeometry(length=0.32)
    LANE_X = -0.23
    LINE_X = -0.10
    LINE_END = (0.02, 0.05)  # the line's free end, |y| (on the bound's open side)
    CORRIDOR = 0.065  # corridor centre past the line's end

    def _sample_fixtures(self, rng):
        s = self.side
        inner_c = -s * 0.07  # bound inner centre y; open side at s * 0.02
        self.bound_xy, self.bound_yaw = np.array([self.LANE_X, inner_c]), s * math.pi / 2
        self.open_y = inner_c + s * self.BOUND.depth / 2
        self.back_y = inner_c - s * self.BOUND.depth / 2
        self.line_end = s * float(rng.uniform(*self.LINE_END))
        self.line_xy = np.array([self.LINE_X, self.line_end - s * self.LINE.length / 2])
        self.corridor_y = self.line_end + s * self.CORRIDOR
        self.slots_xy = [np.array([self.LANE_X, self.back_y + s * d]) for d in (0.03, 0.08, 0.13)]

    def _pile_regions(self):
        s = self.side
        e = s * self.line_end  # >= 0
        pile = (-0.035, 0.075, *sorted((s * (e - 0.15), s * (e - 0.01))))
        dpile = (-0.035, 0.075, *sorted((-s * 0.26, s * (e - 0.175))))
        return pile, dpile

    def zone(self) -> Polygon:
        g = self.BOUND
        return rect(self.LANE_X - g.width / 2, self.LANE_X + g.width / 2, self.back_y, self.open_y)

    def constraint_zone(self) -> Polygon:
        lx, ly = self.line_xy
        w, L = self.LINE.width, self.LINE.length
        return rect(lx - w / 2, lx + w / 2, ly - L / 2, ly + L / 2)


__all__ = ["SweepNoExceedCons", "SweepNoTouchCons", "DET_TO_INTEGER", "CHECK_EVERY"]
