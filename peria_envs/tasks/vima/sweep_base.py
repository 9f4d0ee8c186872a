"""VIMA-Bench's two sweep tasks (``sweep_without_exceeding`` / ``sweep_without_touching``).

One env step is one *push* of the spatula held by the real Panda (``peria_envs/executors/push.py``,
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
from peria_envs.executors.push import PushExecutor, build_spatula, validate_push
from peria_envs.scene_objects import SceneObject, yaw_quat
from peria_envs.tasks.common import LayoutError
from peria_envs.tasks.vima.base import VimaEnv, VimaObjectSpec, texture_color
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
        actor.set_pose(sapien.Pose(p=[float(xy[0]), float(xy[1]), z], q=yaw_quat(yaw)))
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

