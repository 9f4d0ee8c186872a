"""PeriaTabletopEnv: the ManiSkill3 scene every PERIA task shares.

A Panda at the near edge of a table, a workspace with named areas (``workspace.py``), pools of
objects built once in ``_load_scene`` and laid out per episode in ``_initialize_episode``
(``scene_objects.py``: ``SceneObject`` and ``ObjectPoolsMixin``).  This module holds the env's
life cycle: configuration, episode setup, stepping, evaluation, the task hooks and the oracle.

Default control mode ``"pick_place"``: one ``step`` is one SE(2) pick-and-place primitive, a flat
``Box(6)`` action ``(pick x, pick y, pick yaw, place x, place y, place yaw)`` in table metres and
radians, executed by the real arm (``executors/panda.py``).  ManiSkill's own low-level control modes
(``pd_joint_pos``, ``pd_ee_delta_pose`` ...) stay selectable for RL users.

Observations (pick_place mode) are a flat dict of images rendered once per step, never per
physics step: ``top_rgb`` from the top-down keyframe camera (arm hidden, as in Ravens), plus
``top_depth`` / ``top_segmentation`` when the obs mode asks for them, and ``front_<...>`` when
``views`` includes ``"front"`` (arm drawn).  ``env.render()`` returns the front view.  Cameras,
rendering and the pixel <-> table geometry live in ``views.py`` (``TabletopViewsMixin``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from peria_envs import assets, workspace
from peria_envs.executors.panda import Heightmap, PandaExecutor, PrimitiveResult
from peria_envs.scene_objects import FLOOR_Z, ObjectPoolsMixin, SceneObject
from peria_envs.views import TabletopViewsMixin

PRIMITIVE_MODES = ("pick_place", "push")


class PeriaTabletopEnv(ObjectPoolsMixin, TabletopViewsMixin, BaseEnv):
    """Base class of all PERIA tasks; subclasses fill the task hooks at the bottom."""

    SUPPORTED_ROBOTS = ["panda"]
    SUPPORTED_OBS_MODES = ("rgb", "rgbd", "rgb+segmentation", "rgb+depth+segmentation", "state_dict", "state", "none")
    SUPPORTED_REWARD_MODES = ("dense", "normalized_dense", "sparse", "none")
    #: What Gymnasium's checker opens, every one of them headless: ``render()`` gives the front view
    #: as an rgb array (``render_front``).  ManiSkill's ``human`` viewer is not offered (it needs a
    #: display); it still opens when asked for by name on a machine that has one.  One frame per
    #: primitive step, so videos play one primitive per second.
    metadata = {"render_modes": ("rgb_array",), "render_fps": 1}
    agent: Panda

    #: (min, max) oracle horizon this task samples; the step limit of an episode is horizon + 2.
    HORIZON = (1, 1)
    FAMILY = ""
    DOMAIN = ""
    #: The primitive control mode an env gets when ``control_mode`` is not given: every task is
    #: solved by SE(2) pick-and-place except the sweeps, which push with a spatula.
    PRIMITIVE = "pick_place"

    def __init__(
        self,
        *args,
        robot_uids: str = "panda",
        control_mode: str | None = None,
        obs_mode: str = "rgb",
        image_size: tuple[int, int] = (128, 96),
        views: tuple[str, ...] = ("top",),
        level: str = "train",
        **kwargs,
    ):
        from peria_envs import splits

        control_mode = control_mode or self.PRIMITIVE
        self.primitive_mode = control_mode in PRIMITIVE_MODES
        self.primitive_name = control_mode if self.primitive_mode else None
        self.image_width, self.image_height = check_image_size(image_size)
        bad_views = set(views) - {"top", "front"}
        if bad_views:
            raise ValueError(f"unknown views {sorted(bad_views)}; choose from 'top', 'front'")
        self.views = tuple(views)
        self.level = splits.check_level(level)
        self.objects: list[SceneObject] = []
        self.instruction = ""
        self.prompt = None  # a peria_envs.prompts.MultimodalPrompt after reset
        self.slots: dict[str, Any] = {}
        self.horizon = 1
        self.keyframes: list[dict[str, np.ndarray]] = []
        self.last_primitive: PrimitiveResult | None = None
        self._heightmap: Heightmap | None = None
        self._executor: PandaExecutor | None = None
        self._progress = 0.0
        # Rebuild the scene at every reset by default: PhysX keeps solver state across resets
        # that makes rollouts drift by ~1 mm depending on the previous episode; a fresh scene
        # (~0.2 s) makes (seed, actions) -> trajectory bitwise reproducible.  Pass
        # reconfiguration_freq=0 to trade that for speed.
        kwargs.setdefault("reconfiguration_freq", 1)
        # lavapipe machines have no CUDA: ask for the CPU renderer instead of a warning per env
        kwargs.setdefault("render_backend", "gpu" if torch.cuda.is_available() else "cpu")
        super().__init__(
            *args,
            robot_uids=robot_uids,
            control_mode="pd_joint_pos" if self.primitive_mode else control_mode,
            obs_mode=obs_mode,
            **kwargs,
        )
        if self.primitive_mode:
            if self.num_envs != 1 or self.gpu_sim_enabled:
                raise ValueError(
                    "the pick_place primitive runs one CPU-simulated env per process; use "
                    "gymnasium's AsyncVectorEnv for parallelism, or a low-level control mode on GPU"
                )
            low = np.array([workspace.REACH.x_min, workspace.REACH.y_min, -math.pi] * 2, dtype=np.float32)
            high = np.array([workspace.REACH.x_max, workspace.REACH.y_max, math.pi] * 2, dtype=np.float32)
            self.single_action_space = gym.spaces.Box(low, high, dtype=np.float32)
            self._orig_single_action_space = self.single_action_space
            self.action_space = gym.vector.utils.batch_space(self.single_action_space, n=1)

    # ------------------------------------------------------------------ configuration
    @property
    def _default_sim_config(self):
        # enhanced determinism: the same reset seed and actions give bitwise-identical episodes
        return SimConfig(sim_freq=100, control_freq=20, scene_config=SceneConfig(enable_enhanced_determinism=True))

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[workspace.ROBOT_BASE_X, 0, 0]))

    def _load_scene(self, options: dict):
        # a reconfiguration rebuilds the robot too: drop everything bound to the old one
        self._executor = None
        self.__dict__.pop("_robot_bodies_cache", None)
        self.table = assets.build_table(self.scene)
        floor = self.scene.create_actor_builder()
        floor.add_plane_collision(pose=sapien.Pose(p=[0, 0, FLOOR_Z], q=[0.7071068, 0, -0.7071068, 0]))
        floor.set_initial_pose(sapien.Pose())
        self.floor = floor.build_static(name="floor")
        self._load_pools()
        self._load_task_scene(options)

    def _load_task_scene(self, options: dict) -> None:
        """Hook for tasks needing objects beyond the standard pools."""

    # ------------------------------------------------------------------ episode setup
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        from peria_envs import splits

        rng = np.random.default_rng(splits.layout_seed(self.level, self._episode_seed_value()))
        self._park_all()
        # one step with every object apart in the air drops all contact pairs, so that PhysX's
        # contact caches from the previous episode cannot leak into this one (determinism)
        self.scene.px.step()
        qpos = self.agent.keyframes["rest"].qpos
        if self.primitive_mode:
            if self._executor is None:
                self._executor = self._make_executor()
            qpos = self._executor.home_qpos(qpos)
        self.agent.robot.set_qpos(torch.as_tensor(qpos, dtype=torch.float32)[None])
        self.agent.robot.set_qvel(torch.zeros((1, len(qpos))))
        self.agent.robot.set_pose(sapien.Pose(p=[workspace.ROBOT_BASE_X, 0, 0]))
        self.objects = []
        self.keyframes = []
        self.last_primitive = None
        self._heightmap = None
        self._progress = 0.0
        self.prompt = None
        self._reset_task(rng, options or {})
        if self.prompt is None:
            from peria_envs.prompts import text_prompt

            self.prompt = text_prompt(self.instruction)
        if self.primitive_mode:
            robot = self.agent.robot._objs[0]
            robot.set_qacc(np.zeros(robot.dof))
            robot.set_qf(np.zeros(robot.dof))
            for joint, q in zip(robot.get_active_joints(), qpos):
                joint.set_drive_target(float(q))
                joint.set_drive_velocity_target(0.0)
            self._executor.sync()
            self._wake_all()
            self._settle_objects()

    def _episode_seed_value(self) -> int:
        seed = self._episode_seed
        if isinstance(seed, (list, tuple, np.ndarray)):
            seed = seed[0]
        return int(seed) % splits_limit() if seed is not None else 0

    def _wake_all(self) -> None:
        """Reset every body's sleep counter, which otherwise carries over from the last episode."""
        for entity in self.scene.sub_scenes[0].entities:
            for comp in entity.components:
                if isinstance(
                    comp, (sapien.physx.PhysxRigidDynamicComponent, sapien.physx.PhysxArticulationLinkComponent)
                ):
                    if isinstance(comp, sapien.physx.PhysxRigidDynamicComponent) and comp.kinematic:
                        continue
                    comp.wake_up()

    def _settle_objects(self, steps: int = 30) -> None:
        for _ in range(steps):
            self.scene.px.step()

    # ------------------------------------------------------------------ stepping
    def _settle_annotation(self) -> None:
        """Compute the pending oracle entries of the last annotation before the state changes."""
        if "_pending_annotation" in self.__dict__:
            from peria_envs import annotations

            annotations.settle_pending(self)

    def reset(self, seed=None, options=None):
        self._settle_annotation()
        if seed is not None and not isinstance(seed, (list, tuple, np.ndarray)):
            if not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be a non-negative int, got {seed!r}")
            # Gymnasium's RNG contract (env.np_random seeded by reset); layouts use their own stream
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(int(seed))
        obs, info = super().reset(seed=seed, options=options)
        if self.primitive_mode and self.objects:
            info["prompt"] = self.prompt  # the task's (multimodal) prompt, given once per episode
        return obs, info

    def get_prompt_and_assets(self) -> tuple[str, dict]:
        """VIMA-Bench's accessor: the prompt template and its assets in VIMA's layout."""
        if self.prompt is None:
            raise RuntimeError("reset the env before asking for its prompt")
        return self.prompt.to_vima()

    def _make_executor(self) -> PandaExecutor:
        """Hook: the executor of the primitive mode (tasks with a push primitive override it)."""
        return PandaExecutor(self.agent.robot._objs[0], self.scene.px, self.sim_freq)

    def _step_push(self, action):
        """Hook: execute one push primitive (implemented by tasks that hold a spatula)."""
        raise NotImplementedError(f"{type(self).__name__} has no push primitive")

    def _step_action(self, action):
        if not self.primitive_mode:
            return super()._step_action(action)
        if self.primitive_name == "push":
            return self._step_push(action)
        a = validate_action(action)
        if self._heightmap is None:
            self._render_top()
        self.last_primitive = self._executor.pick_place(a[:3], a[3:], self._heightmap)
        self._heightmap = None  # the scene changed: next observation re-senses it
        return torch.as_tensor(a[None])

    def step(self, action):
        self._settle_annotation()
        prev = self._progress
        obs, reward, terminated, truncated, info = super().step(action)
        if self.primitive_mode:
            truncated = torch.tensor([self.elapsed_steps >= self.step_limit and not bool(terminated[0])])
        if self.reward_mode in ("dense", "normalized_dense"):
            reward = torch.tensor([float(info["progress"][0]) - prev], dtype=torch.float32)
        return obs, reward, terminated, truncated, info

    @property
    def step_limit(self) -> int:
        return self.horizon + 2

    @property
    def elapsed_steps(self) -> int:
        steps = self._elapsed_steps
        return int(steps[0]) if isinstance(steps, torch.Tensor) else int(steps)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> dict:
        if not self.objects:
            return {"success": torch.tensor([False]), "progress": torch.tensor([0.0])}
        success, progress = self._check_success()
        self._progress = float(progress)
        return {"success": torch.tensor([bool(success)]), "progress": torch.tensor([float(progress)])}

    def compute_dense_reward(self, obs, action, info):
        return info["progress"].float()

    def compute_normalized_dense_reward(self, obs, action, info):
        return info["progress"].float()

    def get_info(self) -> dict:
        info = super().get_info()
        if self.primitive_mode and self.objects:
            from peria_envs import annotations

            info["instruction"] = self.instruction
            info["annotations"] = annotations.scene_annotation(self)
            if self.last_primitive is not None:
                info["primitive"] = {
                    "grasped": self.last_primitive.grasped,
                    "ik_failed": self.last_primitive.ik_failed,
                    "sim_steps": self.last_primitive.sim_steps,
                }
        return info

    # ------------------------------------------------------------------ task hooks
    def _reset_task(self, rng: np.random.Generator, options: dict) -> None:
        raise NotImplementedError

    def _check_success(self) -> tuple[bool, float]:
        raise NotImplementedError

    def task_relations(self) -> list[tuple[str, str, str]]:
        """Hook: relations of the annotations beyond blocks, bowls, zones and areas (VIMA's)."""
        return []

    def check_success(self) -> tuple[bool, float]:
        """(success, progress in [0, 1]) of the current state, without touching the episode."""
        return self._check_success()

    # ------------------------------------------------------------------ the oracle
    #: The task's scripted solver: an ``peria_envs.oracles`` class, built once per env on it.
    ORACLE: type | None = None

    @property
    def oracle(self) -> Any:
        """This env's oracle (``ORACLE(self)``, built on first use)."""
        oracle = self.__dict__.get("_oracle")
        if oracle is None:
            if self.ORACLE is None:
                raise NotImplementedError(f"{type(self).__name__} names no ORACLE")
            oracle = self.__dict__["_oracle"] = self.ORACLE(self)
        return oracle

    def plan_next(self) -> Any:
        """Oracle: the next primitive from the current state (an ``OracleStep``), or None."""
        return self.oracle.next_step()


def check_image_size(image_size) -> tuple[int, int]:
    """(width, height) as two positive integers, or a ``ValueError`` saying what is wrong."""
    try:
        w, h = (int(v) for v in image_size)
    except (TypeError, ValueError):
        raise ValueError(f"image_size must be (width, height), two positive integers; got {image_size!r}") from None
    if w < 1 or h < 1 or (w, h) != tuple(image_size):
        raise ValueError(f"image_size must be (width, height), two positive integers; got {tuple(image_size)!r}")
    return w, h


def validate_action(action) -> np.ndarray:
    """Check a pick-place action; raise ValueError (never corrupt the simulation) when it is bad."""
    return workspace.validate_pose_pair(action, "pick_place", ("pick", "place"))


def splits_limit() -> int:
    from peria_envs import splits

    return splits.TRAIN_SEED_LIMIT
