"""One oracle demonstration: reset, ``plan_next`` / ``step`` until done, every keyframe kept
(:func:`rollout`, what each collection unit runs per episode; ``peria_data.collect``)."""

from __future__ import annotations

import os

import numpy as np

from peria_data import format as fmt

#: Test hook: ``raise:N`` raises inside the worker, ``exit:N`` kills it (``os._exit``), when it
#: is about to start its (N+1)-th episode.  Used by the resume tests; unset in normal use.
FAULT_ENV = "PERIA_COLLECT_FAULT"


_EPISODES_STARTED = 0


def _fault_hook() -> None:
    global _EPISODES_STARTED
    spec = os.environ.get(FAULT_ENV)
    if spec:
        kind, _, n = spec.partition(":")
        if _EPISODES_STARTED >= int(n):
            if kind == "exit":
                os._exit(75)
            raise RuntimeError(f"{FAULT_ENV}={spec}: injected failure before episode {_EPISODES_STARTED + 1}")
    _EPISODES_STARTED += 1


def expected_obs_keys(obs_mode: str, views: tuple[str, ...]) -> list[str]:
    """The keyframe keys an obs mode promises (``rgbd`` means rgb + depth, as in ManiSkill)."""
    keys = []
    for v in views:
        keys.append(f"{v}_rgb")
        if "depth" in obs_mode or obs_mode == "rgbd":
            keys.append(f"{v}_depth")
        if "segmentation" in obs_mode:
            keys.append(f"{v}_segmentation")
    return keys


def rollout(env, env_id: str, episode_id: int, seed: int, level: str) -> fmt.EpisodeData | fmt.FailedEpisode:
    """One oracle episode: ``plan_next`` / ``step`` until done; keyframes before and after each primitive."""
    from peria_envs import splits

    _fault_hook()
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    missing = [k for k in expected_obs_keys(base.obs_mode, base.views) if k not in obs]
    if missing:  # a configuration problem, not a failed episode: stop the run
        raise RuntimeError(
            f"{env_id} with obs_mode={base.obs_mode!r} returned no {', '.join(missing)} (got {', '.join(obs)}); "
            "choose another --obs-mode (e.g. rgb+depth+segmentation)"
        )
    frames = {k: [np.asarray(v)] for k, v in obs.items()}
    anns = [info["annotations"]]
    actions, subs, term, trunc, succ, prog, rews = [], [], [], [], [], [], []
    prim: dict[str, list] = {"grasped": [], "ik_failed": [], "sim_steps": []}
    reason = None
    try:
        while True:
            step = base.plan_next()
            if step is None:
                break
            sub = info["annotations"]["next_subinstruction"]
            if sub != step.subinstruction:
                raise RuntimeError(f"annotation sub-instruction {sub!r} != oracle's {step.subinstruction!r}")
            obs, reward, terminated, truncated, info = env.step(step.action)
            actions.append(np.asarray(step.action, np.float32))
            subs.append(sub)
            for k, v in obs.items():
                frames[k].append(np.asarray(v))
            anns.append(info["annotations"])
            term.append(bool(terminated))
            trunc.append(bool(truncated))
            succ.append(bool(info["success"]))
            prog.append(float(info["progress"]))
            rews.append(float(reward))
            p = info.get("primitive", {})
            prim["grasped"].append(bool(p.get("grasped", False)))
            prim["ik_failed"].append(bool(p.get("ik_failed", False)))
            prim["sim_steps"].append(int(p.get("sim_steps", 0)))
            if terminated or truncated:
                break
    except Exception as exc:  # a crashing episode is a failed demonstration, never a dead run
        reason = f"{type(exc).__name__}: {exc}"
    success = bool(info.get("success", False)) and reason is None
    if not success:
        if reason is None:
            reason = "truncated" if (trunc and trunc[-1]) else "oracle stopped before success"
        return fmt.FailedEpisode(
            env_id, episode_id, seed, reason, len(actions), float(info.get("progress", 0.0)), int(base.horizon), subs
        )
    layout_seed = splits.layout_seed(level, seed)
    return fmt.EpisodeData(
        env_id=env_id,
        episode_id=episode_id,
        seed=seed,
        layout_seed=layout_seed,
        instruction=base.instruction,
        slots=dict(base.slots),
        actions=np.stack(actions) if actions else np.zeros((0, 6), np.float32),
        frames={k: _frames_array(k, v) for k, v in frames.items()},
        subinstructions=subs,
        annotations=anns,
        terminated=np.array(term, bool),
        truncated=np.array(trunc, bool),
        success=np.array(succ, bool),
        progress=np.array(prog, np.float32),
        rewards=np.array(rews, np.float32),
        primitive={
            "grasped": np.array(prim["grasped"], bool),
            "ik_failed": np.array(prim["ik_failed"], bool),
            "sim_steps": np.array(prim["sim_steps"], np.int32),
        },
        horizon=int(base.horizon),
        step_limit=int(base.step_limit),
        split=fmt.split_of(layout_seed),
        **fmt.prompt_fields(base.prompt),
    )


def _frames_array(key: str, frames: list[np.ndarray]) -> np.ndarray:
    arr = np.stack(frames)
    if key.endswith("_depth"):  # metres -> uint16 millimetres, ManiSkill's depth convention
        return np.clip(np.round(arr * 1000.0), 0, 65535).astype(np.uint16)
    return arr
