"""Captions and VQA generators: exact answers on handcrafted annotations, and agreement with the
oracle on a real episode (one shared env, ~5 s)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from peria_envs import captions, vqa, workspace

TABLE6 = [
    ("object recognition", "Can you identify all the objects on the table?", "open"),
    ("object recognition", "Are there any objects that are movable on the table?", "yes/no"),
    ("object recognition", "How many different types of objects are on the table?", "open"),
    ("object recognition", "Does the letter appear on the table?", "yes/no"),
    ("color recognition", "What are the colors of the blocks?", "open"),
    ("color recognition", "Is the robot manipulating any of the red blocks?", "yes/no"),
    ("color recognition", "How many colors are there in blocks on the table?", "open"),
    ("color recognition", "Are the colors of the blocks on the desktop duplicated?", "yes/no"),
    ("size identification", "Can you tell the size of all the blocks on the table?", "open"),
    ("size identification", "Are the blocks the same size?", "yes/no"),
    ("size identification", "How many different-sized blocks?", "open"),
    ("size identification", "Are the blocks relocated by the robot identical in size?", "yes/no"),
    ("number counting", "How many blocks are on the table?", "open"),
    ("number counting", "Which item has the highest number of different objects?", "open"),
    ("number counting", "Can you identify the number of blocks in bowls?", "open"),
    ("number counting", "How many objects were moved in total in a demonstration?", "open"),
    ("spatial relationship", "Which corners of the table have no objects?", "open"),
    ("spatial relationship", "Are there objects stacked on top of each other?", "yes/no"),
    ("spatial relationship", "Which area of the table has the most objects?", "open"),
    ("spatial relationship", "How many layers is the highest stack of objects?", "open"),
]
HISTORY_QUESTIONS = {TABLE6[5][1], TABLE6[11][1], TABLE6[15][1]}


# ====================================================================== handcrafted scenes
def obj(oid, kind, color, x, y, z=0.02, size="small", **attrs):
    edge = {"small": 0.04, "big": 0.06}.get(size, 0.12)
    return {
        "id": oid,
        "kind": kind,
        "color": color,
        "size": size if kind == "block" else None,
        "position": [x, y, z],
        "quaternion": [1.0, 0.0, 0.0, 0.0],
        "yaw": 0.0,
        "extent": [edge, edge, edge],
        "pixel_box": [0, 0, 1, 1],
        "areas": workspace.areas_containing(x, y),
        **attrs,
    }


def scene(objects, relations=(), instruction="Do something.", next_sub=None):
    rels = [list(r) for r in relations]
    rels += [["in_area", o["id"], a] for o in objects for a in o["areas"]]
    return {
        "task": "Handmade",
        "instruction": instruction,
        "slots": {},
        "horizon": 1,
        "objects": objects,
        "relations": rels,
        "next_subinstruction": next_sub,
        "next_action": None,
    }


@pytest.fixture
def tower_scene():
    """3-layer tower in the top left corner, a block in a bowl, an empty top right corner."""
    objects = [
        obj("blue_big", "block", "blue", 0.05, 0.20, 0.03, "big"),
        obj("red_small", "block", "red", 0.05, 0.20, 0.08),
        obj("green_top", "block", "green", 0.05, 0.20, 0.12),
        obj("red_bowl", "bowl", "red", -0.25, -0.20, 0.0, None),
        obj("yellow_small", "block", "yellow", -0.25, -0.20, 0.02),
        obj("blue_bowl", "bowl", "blue", -0.25, 0.15, 0.0, None),
        obj("green_right", "block", "green", 0.0, -0.04),
    ]
    rels = [("on", "red_small", "blue_big"), ("on", "green_top", "red_small"), ("in_bowl", "yellow_small", "red_bowl")]
    return scene(objects, rels)


@pytest.fixture
def flat_scene():
    """Three small red blocks near the centre: no bowls, no stacks, every corner empty."""
    objects = [
        obj("r0", "block", "red", -0.05, 0.03),
        obj("r1", "block", "red", -0.15, -0.03),
        obj("r2", "block", "red", -0.05, -0.03),
    ]
    return scene(objects)


def answers(ann, history=None):
    return {q["question"]: q for q in vqa.generate(ann, history)}


def test_templates_are_table6_verbatim(tower_scene):
    items = vqa.generate(tower_scene, history=[])
    assert [(q["category"], q["question"], q["answer_type"]) for q in items] == TABLE6
    for q in items:
        assert set(q) >= {"category", "question", "answer", "answer_type"}
        assert q["answer"]
        if q["answer_type"] == "yes/no":
            assert q["answer"].startswith("Yes" if q["value"] else "No")
    no_history = vqa.generate(tower_scene)
    assert {q["question"] for q in no_history} == {t[1] for t in TABLE6} - HISTORY_QUESTIONS


def test_tower_scene_answers(tower_scene):
    a = answers(tower_scene, history=[])
    v = {k: q["value"] for k, q in a.items()}
    assert v["How many blocks are on the table?"] == 5
    assert a["How many blocks are on the table?"]["answer"] == "There are 5 blocks on the table."
    assert v["How many different types of objects are on the table?"] == 2
    assert v["Are there any objects that are movable on the table?"] is True
    assert v["Does the letter appear on the table?"] is False
    assert v["What are the colors of the blocks?"] == ["blue", "red", "green", "yellow"]
    assert v["How many colors are there in blocks on the table?"] == 4
    assert v["Are the colors of the blocks on the desktop duplicated?"] is True  # two green blocks
    assert v["Are the blocks the same size?"] is False
    assert v["How many different-sized blocks?"] == 2
    assert v["Can you tell the size of all the blocks on the table?"] == {"big": 1, "small": 4}
    assert v["Which item has the highest number of different objects?"] == ["block"]
    assert v["Can you identify the number of blocks in bowls?"] == 1
    assert "1 in the red bowl" in a["Can you identify the number of blocks in bowls?"]["answer"]
    assert v["Which corners of the table have no objects?"] == ["top right corner"]
    assert a["Which corners of the table have no objects?"]["answer"] == "The top right corner has no objects."
    assert v["Are there objects stacked on top of each other?"] is True
    assert "the small green block in the top left area on the red block on the blue block" in a["Are there objects stacked on top of each other?"]["answer"]
    assert v["Which area of the table has the most objects?"] == ["top left area"]
    assert v["How many layers is the highest stack of objects?"] == 3
    # first frame of a demonstration: nothing done yet
    assert v["How many objects were moved in total in a demonstration?"] == 0
    assert v["Is the robot manipulating any of the red blocks?"] is False
    assert v["Are the blocks relocated by the robot identical in size?"] is False


def test_flat_scene_answers(flat_scene):
    a = answers(flat_scene)
    v = {k: q["value"] for k, q in a.items()}
    assert v["Can you identify the number of blocks in bowls?"] == 0
    assert "no bowls" in a["Can you identify the number of blocks in bowls?"]["answer"]
    assert v["Are there objects stacked on top of each other?"] is False
    assert v["How many layers is the highest stack of objects?"] == 1
    assert v["Which corners of the table have no objects?"] == list(workspace.CORNERS)
    assert v["Which area of the table has the most objects?"] == ["top left area", "top right area", "bottom right area"]
    assert v["Are the blocks the same size?"] is True
    assert v["How many different-sized blocks?"] == 1
    assert v["Are the colors of the blocks on the desktop duplicated?"] is True
    assert v["How many colors are there in blocks on the table?"] == 1
    assert a["Can you identify all the objects on the table?"]["answer"] == "The objects on the table are 3 small red blocks."


def test_letters_and_vima_attributes():
    objects = [
        obj("n", "letter", "orange", -0.05, 0.1, size=None, letter="N", case="upper"),
        obj("star", "object", "red", -0.2, -0.1, size=None, shape="star", texture="stripes"),
        obj("bowl", "bowl", "blue", 0.0, -0.2, size=None),
    ]
    ann = scene(objects)
    assert captions.name(objects[0], objects) == "the orange letter N"
    assert captions.name(objects[1], objects) == "the red star with stripes"
    a = answers(ann)
    assert a["Does the letter appear on the table?"]["value"] is True
    assert "letter N" in a["Does the letter appear on the table?"]["answer"]
    assert a["How many blocks are on the table?"]["value"] == 0
    assert a["What are the colors of the blocks?"]["answer"] == "There are no blocks on the table."
    assert a["How many different types of objects are on the table?"]["value"] == 3
    text = captions.describe_scene(ann)
    assert text.startswith("There is 1 bowl, 1 letter and 1 star on the table.")
    assert "An orange letter N is in the top left area, in the top left corner." in text
    assert "A red star with stripes is in the bottom right area" in text
    assert "A blue bowl is in the top right area, in the top right corner." in text
    assert "The bottom left corner is empty." in text


def test_describe_scene(tower_scene):
    text = captions.describe_scene(tower_scene)
    assert text.startswith("There are 5 blocks and 2 bowls on the table.")
    assert "The blocks are 1 blue, 1 red, 2 green and 1 yellow." in text
    assert "Of the blocks, 4 are small and 1 is big." in text
    assert "A small red block is in the top left area, in the top left corner, on the blue block." in text
    assert "A small yellow block is in the bottom right area, in the bottom right corner, in the red bowl." in text
    assert "The highest stack has 3 layers." in text
    assert "The top right corner is empty." in text
    assert "The top left area has the most objects (3)." in text
    assert captions.describe_scene(copy.deepcopy(tower_scene)) == text  # deterministic


def _moved(ann, oid, x, y, z, relations=()):
    after = copy.deepcopy(ann)
    o = captions.by_id(after)[oid]
    o["position"] = [x, y, z]
    o["areas"] = workspace.areas_containing(x, y)
    after["relations"] = [r for r in after["relations"] if r[1] != oid] + [list(r) for r in relations]
    after["relations"] += [["in_area", oid, a] for a in o["areas"]]
    return after


def test_describe_action(flat_scene, tower_scene):
    assert captions.describe_action(flat_scene, copy.deepcopy(flat_scene)) == "the robot did not move any object"
    # stack r1 on r0: all three are small red blocks, so the quadrant tells them apart
    after = _moved(flat_scene, "r1", -0.05, 0.03, 0.06, [("on", "r1", "r0")])
    assert captions.describe_action(flat_scene, after) == (
        "pick up the small red block in the bottom right area and place it on the small red block in the top left area"
    )
    # into a bowl
    after = _moved(tower_scene, "green_right", -0.25, 0.15, 0.02, [("in_bowl", "green_right", "blue_bowl")])
    assert captions.describe_action(tower_scene, after) == (
        "pick up the small green block in the top right area and place it in the blue bowl"
    )
    # to an area the instruction names
    ann = copy.deepcopy(flat_scene)
    ann["instruction"] = "Move all the blocks to the bottom left corner."
    after = _moved(ann, "r2", -0.25, 0.2, 0.02)
    assert captions.describe_action(ann, after) == (
        "pick up the small red block in the top right area and place it in the bottom left corner"
    )
    # a tower falls: the carried block is the one that ended on something, the rest also moved
    after = _moved(tower_scene, "green_top", 0.0, -0.04, 0.06, [("on", "green_top", "green_right")])
    after = _moved(after, "red_small", 0.0, 0.12, 0.02)
    text = captions.describe_action(tower_scene, after)
    assert text == (
        "pick up the small green block in the top left area and place it on the small green block in the "
        "top right area; the red block also moved"
    )


def test_history_questions(tower_scene):
    after = _moved(tower_scene, "green_top", 0.0, -0.04, 0.06, [("on", "green_top", "green_right")])
    a = answers(after, history=[tower_scene])
    assert a["How many objects were moved in total in a demonstration?"]["value"] == 1
    assert a["Is the robot manipulating any of the red blocks?"]["value"] is False
    assert "green block" in a["Is the robot manipulating any of the red blocks?"]["answer"]
    assert a["Are the blocks relocated by the robot identical in size?"]["value"] is True
    later = _moved(after, "blue_big", -0.2, 0.1, 0.03)
    relocated = answers(later, history=[tower_scene, after])["Are the blocks relocated by the robot identical in size?"]
    assert relocated["value"] is False
    assert relocated["answer"] == "No, the robot relocated 1 small block and 1 big block."
    rng = np.random.default_rng(0)
    picked = vqa.sample(after, 4, rng, history=[tower_scene], categories=("spatial relationship",))
    assert len(picked) == 4 and all(q["category"] == "spatial relationship" for q in picked)
    asked = {vqa.generate(after, [tower_scene], np.random.default_rng(s))[5]["question"] for s in range(20)}
    assert "Is the robot manipulating any of the green blocks?" in asked
    for s in range(20):
        q = vqa.generate(after, [tower_scene], np.random.default_rng(s))[5]
        assert q["value"] is (q["question"] == "Is the robot manipulating any of the green blocks?")


# ====================================================================== a real episode
def _flag(x) -> bool:
    """A gym flag that may be a bool or a one-element tensor."""
    return bool(x.item() if hasattr(x, "item") else x)


@pytest.fixture(scope="module")
def episode():
    """StackBlocksOfSameColor seed 0 solved by its oracle: (env, steps, annotations, final info)."""
    gym = pytest.importorskip("gymnasium")
    import peria_envs  # noqa: F401  (registers the env ids)

    env = gym.make("PERIA/StackBlocksOfSameColor-v0")
    try:
        obs, info = env.reset(seed=0)
        u = env.unwrapped
        anns, steps = [info["annotations"]], []
        for _ in range(u.step_limit):
            step = u.plan_next()
            if step is None:
                break
            obs, r, term, trunc, info = env.step(step.action)
            steps.append(step)
            anns.append(info["annotations"])
            if _flag(term) or _flag(trunc):
                break
        yield u, steps, anns, info
    finally:
        env.close()


def test_episode_actions_match_oracle(episode):
    u, steps, anns, info = episode
    assert steps, "the oracle planned no step"
    for k, step in enumerate(steps):
        text = captions.describe_action(anns[k], anns[k + 1])
        pick, target = step.subinstruction.removeprefix("pick up ").split(" and place it ")
        assert pick in text and target in text, (text, step.subinstruction)
        assert text == step.subinstruction


def test_episode_counts_and_demonstration(episode):
    u, steps, anns, info = episode
    blocks = [o for o in u.objects if o.kind == "block"]
    first = answers(anns[0], history=[])
    assert first["How many blocks are on the table?"]["value"] == len(blocks)
    assert len(first["Can you identify all the objects on the table?"]["value"]) == len(u.objects)
    assert first["How many colors are there in blocks on the table?"]["value"] == len({b.color for b in blocks})
    assert captions.describe_scene(anns[0]).startswith(f"There are {len(u.objects)} blocks on the table.")
    last = answers(anns[-1], history=anns[:-1])
    assert last["How many objects were moved in total in a demonstration?"]["value"] == len(steps)
    assert _flag(info["success"])
    groups = max(sum(1 for b in blocks if b.color == c) for c in {b.color for b in blocks})
    assert last["How many layers is the highest stack of objects?"]["value"] == groups
    assert last["Are there objects stacked on top of each other?"]["value"] is True
    demo = captions.describe_demonstration(anns)
    assert demo.startswith(f"Instruction: {u.instruction}")
    assert f"The robot took {len(steps)} steps:" in demo
    for k, step in enumerate(steps):
        assert f"{k + 1}. {step.subinstruction}." in demo
    assert demo.endswith("The task is complete.")
