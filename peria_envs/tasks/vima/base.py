"""Shared machinery of the VIMA-BENCH tasks: per-episode objects, multimodal prompts, oracle steps.

Unlike Blocks&Bowls (fixed pools re-colored per episode), a VIMA episode's objects differ in shape,
so each episode builds exactly the objects it needs: ``_load_task_scene`` samples the episode's
object specs from the episode seed (ManiSkill's recommended way for heterogeneous scenes) and
builds them; ``_sample`` then lays them out.  VIMA envs therefore always rebuild the scene at
reset (``reconfiguration_freq=1``, the PERIA default).

Prompts follow VIMA-Bench: image placeholders stay as ``{name}`` tokens, text placeholders
(``{quantity}``) are substituted, and ``env.prompt.assets`` holds the rendered views of every image
placeholder (``peria_envs.prompts``): objects alone in a separate scene (``prompt_render.py``),
goal scenes rendered from this env's cameras before the start layout.  ``env.instruction`` keeps
the paper's wording and placeholder names (``{object}``, ``{base}``, ``{frame_1}`` ...), as does
``self.prompt_assets``; ``env.prompt`` uses VIMA-Bench's (``{dragged_obj}``, ``{base_obj}``,
``{frame_0}`` ...: :attr:`VimaEnv.VIMA_NAMES`, ``docs/prompts.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import sapien
from shapely import affinity, prepared
from shapely.ops import unary_union

from peria_envs import prompt_render, splits, workspace
from peria_envs.executors.letter import LetterExecutor
from peria_envs.letters import grasping
from peria_envs.oracles.geometry import area_box
from peria_envs.prompts import MultimodalPrompt, PromptAsset, vima_placeholder
from peria_envs.scene_objects import SceneObject, yaw_quat
from peria_envs.tasks.common import LayoutError, TabletopTask
from peria_envs.vima import objects, shapes, textures
from peria_envs.workspace import Area

#: Initial layouts keep this much room between footprints (the oracle's placements keep
#: ``geometry.PLACE_GAP``, as the Letters tasks do).
LAYOUT_GAP = 0.03
#: Placement attempts per episode before reset gives up.  Rejection sampling can need many: the
#: sweeps reject every layout whose simulated plan has a blocked push, and some layouts take more
#: than 50 tries (``tests/test_env_regressions.py`` keeps one).
LAYOUT_ATTEMPTS = 400


@dataclass(frozen=True)
class VimaObjectSpec:
    """What one object of the episode is: its role in the task, shape and texture."""

    role: str  # e.g. "dragged", "base", "distractor", "swept", "bound", "constraint"
    shape: str
    texture: str

    @property
    def in_library(self) -> bool:
        """Whether the shape is a VIMA library object (``peria_envs.vima.shapes``)."""
        return self.shape in shapes.DRAGGED_SHAPES or self.shape in shapes.BASE_SHAPES

    @property
    def is_base(self) -> bool:
        return self.shape in shapes.BASE_SHAPES


def texture_color(texture: str) -> str:
    """The palette color name nearest a texture (what captions/VQA call its color)."""
    spec = textures.TEXTURES.get(texture)
    return spec.dominant_color if spec is not None else texture


class VimaEnv(TabletopTask):
    """Base of the VIMA-BENCH tasks (the ``"pick_place"`` ones and, with ``"push"``, the sweeps).

    What every VIMA reset shares (each task's docstring says what it draws itself):

    - the episode's objects (role, shape, texture) are drawn from stream ``SPEC_STREAM`` of the
      layout seed (:meth:`episode_object_specs`), their placement from the layout seed itself; a
      failed placement is retried up to ``LAYOUT_ATTEMPTS`` times on one stream
    - shapes and textures come from the level's lists (``splits.yaml``, domain ``vima``): the
      training shapes and textures at train and L1; at L2 the held-out shapes (dragged: letter R,
      diamond, hexagon, round, star; bases: pallet, pan) and textures (held-out ones first, plus
      training ones); at L3 the training shapes with the dragged and base texture sets swapped
    - :meth:`sample_pose` places an object uniformly with its footprint 5 mm inside the region (the
      workspace unless the task names one) and ``LAYOUT_GAP`` from the other footprints; yaw uniform
      in [-pi, pi], bases at yaw 0
    - L1 draws from the training distribution with other layout seeds; L3 also draws the instruction
      from held-out paraphrases; the step limit is the horizon + 2
    """

    DOMAIN = "vima"
    TEMPLATE = ""
    #: The paper's placeholder name -> VIMA-Bench's, where they differ (frames are renumbered from
    #: 0 for every task, ``prompts.vima_placeholder``), and ``(paper, VIMA-Bench)`` wording: both
    #: apply to ``env.prompt`` only, never to ``env.instruction``.
    VIMA_NAMES: dict[str, str] = {}
    VIMA_WORDING: tuple[tuple[str, str], ...] = ()
    #: which stream of the layout seed the episode's objects are drawn from
    SPEC_STREAM = 1
    LAYOUT_ATTEMPTS = LAYOUT_ATTEMPTS

    def __init__(self, *args, **kwargs):
        if kwargs.get("reconfiguration_freq", 1) != 1:
            raise ValueError("VIMA envs build each episode's objects at reset: reconfiguration_freq must be 1")
        super().__init__(*args, **kwargs)

    def _make_executor(self):
        """Pick-and-place keeps the commanded wrist turn exactly (``LetterExecutor``).

        Why: VIMA shapes are not symmetric like cubes, and many grasps hold them off their centre;
        the base executor may turn the wrist by an extra half turn, which rotates the object about
        the TCP and puts its centre 2 x (grasp offset) away from the plan: an object held 2 cm off
        centre lands 4 cm off its spot, on a bowl's wall (``tests/test_vima_grasps.py``).
        """
        if self.primitive_name != "pick_place":
            return super()._make_executor()
        return LetterExecutor(self.agent.robot._objs[0], self.scene.px, self.sim_freq)

    # ------------------------------------------------------------------ attributes of the level
    def vima_attributes(self) -> dict[str, tuple[str, ...]]:
        """Shapes and textures this level draws from (``peria_envs/data/splits.yaml``)."""
        return splits.attributes("vima", self.level)

    # ------------------------------------------------------------------ scene
    @property
    def _default_sensor_configs(self):
        cfgs = list(super()._default_sensor_configs)
        if "front" not in self.views:  # prompt assets always carry a front view
            cfgs.append(self._front_camera_config("front", self.image_width, self.image_height))
        return cfgs + prompt_render.stage_sensor_configs(self)

    def _load_task_scene(self, options: dict) -> None:
        self.object_specs: list[VimaObjectSpec] = self.episode_object_specs(
            self.level, self._episode_seed_value(), env=self
        )
        self.vima_actors: list[Any] = []
        self.pool["vima"] = []
        for i, spec in enumerate(self.object_specs):
            if not spec.in_library:  # e.g. the sweep tasks' small blocks: built by the task
                self.vima_actors.append(None)
                continue
            actor = objects.build_object(self.scene, f"{spec.role}_{i}", spec.shape, spec.texture)
            self.vima_actors.append(actor)
            self.pool["vima"].append(actor)
        self.prompt_stage = prompt_render.build_stage(self.scene)
        self._load_extra_scene(options)

    @classmethod
    def episode_object_specs(cls, level: str, seed: int, env: VimaEnv | None = None) -> list[VimaObjectSpec]:
        """The objects of the episode with reset ``seed`` at ``level``, without building a scene.

        Used by the env itself at reconfiguration and by ``tests/test_vima_splits.py`` to check
        thousands of episodes against the held-out sets in milliseconds.
        """
        if env is None:
            env = cls.__new__(cls)  # a bare instance: sampling reads only the level
            env.level = splits.check_level(level)
        rng = np.random.default_rng([splits.layout_seed(level, seed), cls.SPEC_STREAM])  # layouts keep theirs
        return list(env._sample_objects(rng))

    def _load_extra_scene(self, options: dict) -> None:
        """Hook for task objects that are not VIMA objects (the sweep tasks' spatula, lines)."""

    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        """The episode's objects, in a fixed order the layout refers to by index."""
        raise NotImplementedError

    def put(self, index: int, x: float, y: float, yaw: float = 0.0) -> SceneObject:
        """Put the episode's object ``index`` on the table at (x, y, yaw) and register it."""
        spec = self.object_specs[index]
        actor = self.vima_actors[index]
        actor.set_pose(sapien.Pose(p=[float(x), float(y), 0.0005], q=yaw_quat(yaw)))
        if any(o.actor is actor for o in self.objects):
            return next(o for o in self.objects if o.actor is actor)
        name = f"{spec.texture}_{spec.shape}_{index}".replace(" ", "_")
        kind = "base" if spec.is_base else "object"
        obj = SceneObject(
            name, kind, texture_color(spec.texture), None, actor, tuple(shapes.object_extent(spec.shape)),
            attrs={"shape": spec.shape, "texture": spec.texture, "role": spec.role, "index": index},
        )
        self.objects.append(obj)
        return obj

    def spec_of(self, obj: SceneObject) -> VimaObjectSpec:
        return self.object_specs[obj.attrs["index"]]

    def dragged(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "object"]

    def bases(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "base"]

    # ------------------------------------------------------------------ geometry
    def footprint(self, obj: SceneObject, x: float | None = None, y: float | None = None, yaw: float | None = None):
        ox, oy = obj.xy()
        return shapes.footprint(
            obj.attrs["shape"], ox if x is None else x, oy if y is None else y, obj.yaw() if yaw is None else yaw
        )

    def inside(self, obj: SceneObject, base: SceneObject) -> bool:
        """Whether ``obj``'s centre lies in ``base``'s inner region (VIMA's containment test)."""
        return bool(shapes.contains(base.attrs["shape"], base.xy(), base.yaw(), obj.xy()))

    def sample_pose(
        self, rng: np.random.Generator, shape: str, region: Area = workspace.WORKSPACE, gap: float = LAYOUT_GAP,
        keep_out: list[Any] = (),
    ) -> tuple[float, float, float]:
        """A random (x, y, yaw) whose footprint lies in ``region`` and ``gap`` away from the others."""
        others = [self.footprint(o) for o in self.objects]
        union = prepared.prep(unary_union(others).buffer(gap)) if others else None
        keep = prepared.prep(unary_union(list(keep_out))) if keep_out else None
        region_box = area_box(region)
        for _ in range(400):
            yaw = float(rng.uniform(-math.pi, math.pi)) if shape not in shapes.BASE_SHAPES else 0.0
            fp0 = shapes.footprint(shape, 0.0, 0.0, yaw)
            bx0, by0, bx1, by1 = fp0.bounds
            lo_x, hi_x = region.x_min - bx0 + 0.005, region.x_max - bx1 - 0.005
            lo_y, hi_y = region.y_min - by0 + 0.005, region.y_max - by1 - 0.005
            if lo_x > hi_x or lo_y > hi_y:
                break
            x, y = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))
            fp = affinity.translate(fp0, x, y)
            if not region_box.contains(fp):
                continue
            if union is not None and union.intersects(fp):
                continue
            if keep is not None and keep.intersects(fp):
                continue
            return x, y, yaw
        raise LayoutError(f"no free pose for a {shape}")

    # ------------------------------------------------------------------ missed grasps (the oracle avoids them)
    def _step_action(self, action):
        if self.primitive_name != "pick_place":
            return super()._step_action(action)
        before = {o.id: (*o.xy(), o.yaw()) for o in self.objects if o.kind == "object"}
        out = super()._step_action(action)
        if not self.last_primitive.grasped:
            self._record_miss(np.asarray(out[0].cpu(), dtype=np.float64), before)
        return out

    def _record_miss(self, a: np.ndarray, before: dict[str, tuple[float, float, float]]) -> None:
        """Remember which (object, grasp) a pick that closed on nothing was (TCP within 3 mm)."""
        for obj in self.objects:
            if obj.id not in before or obj.attrs.get("shape") not in shapes.DRAGGED_SHAPES:
                continue
            ox, oy, oyaw = before[obj.id]
            for g in shapes.grasps(obj.attrs["shape"]):
                tx, ty, tyaw = grasping.tcp_pose(g, ox, oy, oyaw)
                d_yaw = (tyaw - a[2] + math.pi / 2) % math.pi - math.pi / 2  # the gripper is symmetric
                if math.hypot(tx - a[0], ty - a[1]) < 0.003 and abs(d_yaw) < 0.02:
                    self.missed_grasps.append((obj.id, g, ox, oy, oyaw))

    # ------------------------------------------------------------------ words
    def describe(self, obj: SceneObject) -> str:
        """Words for an object: 'the red and yellow stripe heart' (texture, then shape)."""
        shape = obj.attrs["shape"]
        spec = shapes.DRAGGED_SHAPES.get(shape) or shapes.BASE_SHAPES.get(shape)
        return f"the {obj.attrs['texture']} {spec.display if spec is not None else shape}"

    # ------------------------------------------------------------------ prompts
    def _reset_task(self, rng: np.random.Generator, options: dict) -> None:
        self.missed_grasps: list[tuple[str, Any, float, float, float]] = []
        # the objects are fixed by the layout seed (episode_object_specs); only their placement is
        # retried (TabletopTask's loop, LAYOUT_ATTEMPTS times), and the retries continue one stream,
        # so raising the bound changes no layout that an earlier bound already found
        super()._reset_task(rng, options)

    def _start_layout(self) -> None:
        self.prompt_assets: dict[str, PromptAsset] = {}

    def _layout_accepted(self) -> bool:
        return True  # the level's held-out shapes and textures come with the objects (episode_object_specs)

    def _no_layout_message(self) -> str:
        return (f"{type(self).__name__}: no layout in {self.LAYOUT_ATTEMPTS} attempts for the "
                f"objects {getattr(self, 'episode_spec', None)}")

    def _finish_reset(self, rng: np.random.Generator) -> None:
        template = splits.instruction_template(self.TASK_NAME, self.level, rng, default=self.TEMPLATE)
        text_slots = {k: v for k, v in self.slots.items() if isinstance(v, str)}
        image_slots = {k: "{" + k + "}" for k in self.prompt_assets}
        self.instruction = template.format(**text_slots, **image_slots)
        self.prompt = self.vima_prompt(MultimodalPrompt(self.instruction, dict(self.prompt_assets)))

    def task_relations(self) -> list[tuple[str, str, str]]:
        """Objects in bases and objects resting on objects (``annotations.vima_relations``)."""
        from peria_envs import annotations

        return annotations.vima_relations(self)

    @classmethod
    def vima_prompt(cls, prompt: MultimodalPrompt) -> MultimodalPrompt:
        """``prompt`` in the paper's names (those of ``instruction``) with VIMA-Bench's names and wording."""
        return prompt.renamed({p: vima_placeholder(p, cls.VIMA_NAMES) for p in prompt.placeholders()}, cls.VIMA_WORDING)

    def object_asset(self, obj: SceneObject) -> PromptAsset:
        """An object placeholder: ``obj`` rendered alone in a separate scene (VIMA's SceneRenderEnv)."""
        return prompt_render.render_object(self, obj)

    def scene_asset(self) -> PromptAsset:
        """A scene placeholder: the current scene from the top and front cameras, arm hidden."""
        return prompt_render.render_scene(self)

    def set_pose_now(self, obj: SceneObject, x: float, y: float, yaw: float, z: float = 0.0005) -> None:
        """Teleport ``obj`` (layout and goal-scene rendering only, never during an episode)."""
        self._settle_annotation()
        obj.actor.set_pose(sapien.Pose(p=[float(x), float(y), float(z)], q=yaw_quat(yaw)))


__all__ = ["VimaEnv", "VimaObjectSpec", "texture_color", "LAYOUT_GAP"]
