"""VIMA prompts a VIMA client accepts (issue 22 item 6): VIMA-Bench's placeholder names in
``env.prompt`` / ``get_prompt_and_assets()``, the paper's in ``info["instruction"]``.

Every placeholder a VIMA task can write (every phrasing of every level, every frame count) is
checked against VIMA's tokenizer list; one reset per task checks the real envs.
"""

from __future__ import annotations

import numpy as np
import pytest

from peria_envs import registration, splits
from peria_envs.prompts import PLACEHOLDER, MultimodalPrompt, PromptAsset, rename_placeholders

# Copied from vimalabs/VIMA, scripts/example.py: the ``_kwargs["additional_special_tokens"]`` of
# the tokenizer setup (``PLACEHOLDER_TOKENS``), the only placeholder tokens VIMA's policy knows.
VIMA_PLACEHOLDERS = [
    "{base_obj}", "{base_obj_1}", "{base_obj_2}", "{dragged_obj}", "{dragged_obj_1}", "{dragged_obj_2}",
    "{dragged_obj_3}", "{dragged_obj_4}", "{dragged_obj_5}", "{swept_obj}", "{bounds}", "{constraint}", "{scene}",
    "{demo_blicker_obj_1}", "{demo_less_blicker_obj_1}", "{demo_blicker_obj_2}", "{demo_less_blicker_obj_2}",
    "{demo_blicker_obj_3}", "{demo_less_blicker_obj_3}", "{start_scene}", "{end_scene}", "{before_twist_1}",
    "{after_twist_1}", "{before_twist_2}", "{after_twist_2}", "{before_twist_3}", "{after_twist_3}", "{frame_0}",
    "{frame_1}", "{frame_2}", "{frame_3}", "{frame_4}", "{frame_5}", "{frame_6}", "{ring}", "{hanoi_stand}",
    "{start_scene_1}", "{end_scene_1}", "{start_scene_2}", "{end_scene_2}", "{start_scene_3}", "{end_scene_3}",
]
KNOWN = {t.strip("{}") for t in VIMA_PLACEHOLDERS}
#: VIMA's tokenizer stops at {frame_6}; the follow tasks show up to 8 frames (docs/prompts.md).
MAX_VIMA_FRAMES = 7

#: task -> (the paper's placeholder names -> VIMA-Bench's), frames aside; the table of docs/prompts.md
MAPPING = {
    "RearrangeObjtoGoal": {"scene": "scene"},
    "RearrangeObjtoGoalthenRestore": {"scene": "scene"},
    "FollowMotionObj": {"object": "dragged_obj"},
    "StackObjFollow": {},
    "PutSameTextfromGoal": {"base": "base_obj"},
    "PutSameShapefromGoal": {"base": "base_obj"},
    "SweepNoExceedCons": {"object": "swept_obj", "bounds": "bounds", "constraint": "constraint"},
    "SweepNoTouchCons": {"object": "swept_obj", "bounds": "bounds", "constraint": "constraint"},
}
FRAMED = ("FollowMotionObj", "StackObjFollow")
VIMA_IDS = [e.env_id for e in registration.CATALOG if e.domain == "vima"]


def _asset() -> PromptAsset:
    img, seg = np.zeros((4, 6, 3), np.uint8), np.zeros((4, 6), np.int32)
    return PromptAsset("object", {"top": img, "front": img}, {"top": seg, "front": seg},
                       {"obj_id": 1, "obj_name": "heart", "obj_color": "red"})


def _instructions(task: str, level: str, n_frames: int, text: dict[str, str] | None = None) -> list[str]:
    """Every instruction the task can write at ``level`` with ``n_frames`` frames (paper's names)."""
    image = {name: "{" + name + "}" for name in MAPPING[task]}
    text = text or {"quantity": "two", "frames": " ".join(f"{{frame_{i + 1}}}" for i in range(n_frames))}
    return [t.format(**text, **image) for t in splits.phrasings(task, level)]


def test_the_mapping_covers_the_vima_tasks():
    assert sorted(MAPPING) == sorted(registration.TASKS.entry(i).name for i in VIMA_IDS) and len(MAPPING) == 8
    for mapped in MAPPING.values():
        assert set(mapped.values()) <= KNOWN


@pytest.mark.parametrize("env_id", VIMA_IDS)
@pytest.mark.parametrize("level", ["train", "L1", "L2", "L3"])
def test_every_phrasing_gets_vima_names(env_id, level):
    cls = registration.TASKS[env_id]
    task = cls.TASK_NAME
    counts = range(cls.HORIZON[0], cls.HORIZON[1] + 1) if task in FRAMED else [0]
    for n in counts:
        for instruction in _instructions(task, level, n):
            paper = MultimodalPrompt(instruction, {p: _asset() for p in PLACEHOLDER.findall(instruction)})
            vima = cls.vima_prompt(paper)
            names = vima.placeholders()
            expected = {**MAPPING[task], **{f"frame_{i + 1}": f"frame_{i}" for i in range(n)}}  # VIMA counts from 0
            assert names == [expected[p] for p in paper.placeholders()]
            # every name is one of VIMA's tokens; only frames past {frame_6} are not (8-frame episodes)
            unknown = [p for p in names if p not in KNOWN]
            assert unknown == [f"frame_{i}" for i in range(MAX_VIMA_FRAMES, n)], (instruction, unknown)
            assert set(vima.assets) == set(names)
            # the text is the paper's but for the placeholders (and same_profile's wording)
            inverse = {v: k for k, v in zip(paper.placeholders(), names)}
            text = rename_placeholders(vima.template, inverse).replace("same profile as", "same shape as")
            assert text == instruction


def test_only_same_profile_changes_words():
    shape, text = (registration.TASKS[f"PERIA/{t}-v0"] for t in ("PutSameShapefromGoal", "PutSameTextfromGoal"))
    p = shape.vima_prompt(MultimodalPrompt(shape.TEMPLATE, {"base": _asset()}))
    assert p.template == "Put all objects with the same profile as {base_obj} into it."
    p = text.vima_prompt(MultimodalPrompt(text.TEMPLATE, {"base": _asset()}))
    assert p.template == "Put all objects with the same texture as {base_obj} into it."
    for t in splits.phrasings("PutSameShapefromGoal", "L3"):  # paraphrases keep their words
        p = shape.vima_prompt(MultimodalPrompt(t, {"base": _asset()}))
        assert p.template == t.replace("{base}", "{base_obj}")


def test_renaming_never_merges_placeholders():
    with pytest.raises(ValueError, match="merges"):
        MultimodalPrompt("{a} and {b}", {"a": _asset(), "b": _asset()}).renamed({"a": "b"})


@pytest.mark.parametrize("env_id", VIMA_IDS)
def test_envs_give_vima_names_and_keep_the_paper_instruction(envs, env_id):
    env = envs.get(env_id, level="L1")
    _, info = env.reset(seed=1)
    u = env.unwrapped
    prompt, (template, assets) = info["prompt"], u.get_prompt_and_assets()
    assert template == prompt.template and list(assets) == list(prompt.assets) == prompt.placeholders()
    n = u.horizon if u.TASK_NAME in FRAMED else 0
    assert [p for p in prompt.placeholders() if p not in KNOWN] == [f"frame_{i}" for i in range(MAX_VIMA_FRAMES, n)]
    assert info["instruction"] == u.instruction
    text = {k: v for k, v in u.slots.items() if isinstance(v, str)}
    assert info["instruction"] in _instructions(u.TASK_NAME, "L1", n, text)
    paper = set(PLACEHOLDER.findall(info["instruction"]))
    assert paper == set(MAPPING[u.TASK_NAME]) | {f"frame_{i + 1}" for i in range(n)}
