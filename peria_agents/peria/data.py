"""PERIA's training examples, read from a PERIA dataset folder (``peria-bench collect``).

* Stage 1, perceive (paper §3.1, App. D): the ``peria_data.derived`` sets of a split, each an
  image-prefixed prompt and a target text: scene captions (one keyframe), action captions (the
  two keyframes around a primitive -> what the robot did, the paper's task (b)), demonstration
  captions (first and last keyframe -> the episode's summary; the paper feeds a few frames) and
  Table 6 VQA pairs (keyframe + question -> answer, with their question type).
* Stage 2, reason + imagine: one example per primitive: (keyframe_t, general instruction,
  sub-instructions before t) -> sub-instruction t, and keyframe_t+1 (the subgoal image).  A
  multimodal (VIMA) episode's instruction is its prompt's template, and its pictures follow the
  keyframe in ``images`` (one per ``{placeholder}``, :mod:`peria_agents.components.prompt_images`).

Keyframes are kept once, pooled to the vision encoder's 64x48 (uint8); examples index into them
(prompt pictures are appended after every episode's keyframes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from peria_agents.components import corpora, prompt_images
from peria_data import derived

PROMPTS = {
    "scene": "Describe the scene.",
    "action": "What did the robot do between the two images?",
    "demonstration": "Describe the demonstration from its first and last image.",
}
#: the vision encoder's input size (W, H); the editor pools it to its own 32x24
IMAGE_SIZE = (64, 48)


def _derived(kind: str, roots: str, split: str, **kw) -> list[dict]:
    return [d for r in str(roots).split(",") if r for d in derived.build(kind, r, split, **kw)]


@dataclass
class Example:
    images: list[int]  # keyframe indices, in prompt order (plan: the keyframe, then the prompt's pictures)
    prompt: str
    target: str
    kind: str  # scene | action | demonstration | vqa | plan
    category: str = ""  # VQA question type
    previous: list[str] = field(default_factory=list)  # plan: the sub-instructions before this step
    after: int = -1  # plan: the index of the next keyframe (the subgoal image)


@dataclass
class Split:
    images: torch.Tensor  # uint8 [N, 3, 48, 64]
    perceive: list[Example]
    plan: list[Example]


def load(roots: str, split: str, limit_episodes: int | None = None, vqa_per_frame: int = 2, seed: int = 0) -> Split:
    """Both stages' examples of ``split`` (``limit_episodes``: only the first N episodes)."""
    kf = corpora.keyframes(roots, split, IMAGE_SIZE, limit_episodes=limit_episodes)
    start = kf.start
    plan: list[Example] = []
    pictures: list[torch.Tensor] = []
    n = len(kf.images)
    for ep in kf.eps:
        s = start[(ep.env_id, ep.episode_id)]
        prompt = prompt_images.episode_prompt(ep)
        pics = prompt_images.images(prompt, IMAGE_SIZE)
        assets = list(range(n, n + len(pics)))
        if len(pics):
            pictures.append(pics)
            n += len(pics)
        text = prompt_images.template(prompt if len(pics) else None, ep.instruction)
        for t, sub in enumerate(ep.subinstructions):
            plan.append(Example([s + t, *assets], text, sub, "plan", previous=list(ep.subinstructions[:t]), after=s + t + 1))
    perceive: list[Example] = []
    key = lambda d: (d["env_id"], d["episode_id"])  # noqa: E731
    for d in _derived("scene", roots, split):
        if key(d) in start:
            perceive.append(Example([start[key(d)] + d["frame"]], PROMPTS["scene"], d["text"], "scene"))
    for d in _derived("action", roots, split):
        if key(d) in start:
            s = start[key(d)]
            perceive.append(Example([s + d["frame"], s + d["frame_after"]], PROMPTS["action"], d["text"], "action"))
    for d in _derived("demonstration", roots, split):
        if key(d) in start:
            s = start[key(d)]
            perceive.append(Example([s, s + d["frames"] - 1], PROMPTS["demonstration"], d["text"], "demonstration"))
    for d in _derived("vqa", roots, split, per_frame=vqa_per_frame, seed=seed):
        if key(d) in start:
            perceive.append(Example([start[key(d)] + d["frame"]], d["question"], d["answer"], "vqa", d["category"]))
    if not plan:
        raise ValueError(f"--data {roots}: no {split} primitives")
    return Split(torch.cat([kf.images, *pictures]) if pictures else kf.images, perceive, plan)
