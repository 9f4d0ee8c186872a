"""PutSameTextfromGoal / PutSameShapefromGoal: seeded prompts and layouts, the base's prompt image,
oracle, predicates on teleported states, shape/texture captions and VQA, prompt validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BLOCKS_BOWLS_IDS, run_oracle

from peria_envs import captions, vqa
from peria_envs.oracles import packing
from peria_envs.prompts import MultimodalPrompt, PromptAsset, text_prompt
from peria_envs.tasks.vima import same as vima_same
from peria_envs.vima import shapes, textures

TEXT = "PERIA/PutSameTextfromGoal-v0"
SHAPE = "PERIA/PutSameShapefromGoal-v0"
SEED = 3


@pytest.fixture(scope="module")
def text_env(envs):
    return envs.get(TEXT, level="L1")


@pytest.fixture(scope="module")
def shape_env(envs):
    return envs.get(SHAPE, level="L1")


def _poses(u):
    return np.array([[*o.xy(), o.yaw()] for o in u.objects])


def test_reset_is_deterministic(text_env):
    _, info = text_env.reset(seed=SEED)
    u = text_env.unwrapped
    first = (u.instruction, list(u.object_specs), _poses(u), u.prompt.assets["base_obj"].rgb["top"].copy())
    text_env.reset(seed=SEED + 1)
    _, info = text_env.reset(seed=SEED)
    assert u.instruction == first[0]
    assert list(u.object_specs) == first[1]
    np.testing.assert_allclose(_poses(u), first[2], atol=1e-6)
    np.testing.assert_array_equal(u.prompt.assets["base_obj"].rgb["top"], first[3])
    assert info["prompt"] is u.prompt


@pytest.mark.parametrize("env_name", ["text_env", "shape_env"])
def test_prompt_placeholders_match_assets(env_name, request):
    env = request.getfixturevalue(env_name)
    _, info = env.reset(seed=SEED)
    u = env.unwrapped
    prompt = info["prompt"]
    # VIMA-Bench's placeholder name and wording in the prompt, the paper's in the instruction
    assert prompt.placeholders() == ["base_obj"] == list(prompt.assets)
    attribute = "profile" if env_name == "shape_env" else "texture"
    assert prompt.template == f"Put all objects with the same {attribute} as {{base_obj}} into it."
    assert u.instruction == u.TEMPLATE and "{base}" in u.instruction
    template, assets = u.get_prompt_and_assets()
    assert template == prompt.template
    asset = assets["base_obj"]
    assert asset["placeholder_type"] == "object"
    assert asset["rgb"]["top"].shape[0] == 3 and asset["rgb"]["front"].dtype == np.uint8
    assert asset["segm"]["obj_info"]["obj_name"] == u.target_base().attrs["shape"]


def test_object_asset_shows_the_base_alone_with_its_texture(text_env):
    text_env.reset(seed=SEED)
    u = text_env.unwrapped
    base = u.target_base()
    asset = u.prompt.assets["base_obj"]
    ids = {int(o.actor._objs[0].per_scene_id): o for o in u.objects}
    base_id = int(base.actor._objs[0].per_scene_id)
    assert asset.obj_info["obj_id"] == base_id and asset.obj_info["obj_color"] == base.attrs["texture"]
    for view in ("top", "front"):
        seen = set(np.unique(asset.segm[view]).tolist()) & set(ids)
        assert seen == {base_id}, f"{view}: objects {seen} in the base's prompt image"
    mask = asset.object_mask("top")
    assert mask.sum() > 200
    # the masked pixels look like the base's texture more than like any other base texture
    mean = asset.rgb["top"][mask].reshape(-1, 3).mean(axis=0)
    tex_means = {t: textures.texture_image(t).reshape(-1, 3).mean(axis=0) for t in u.vima_attributes()["base_textures"]}
    scale = mean.sum() / tex_means[base.attrs["texture"]].sum()  # lighting changes brightness
    nearest = min(tex_means, key=lambda t: np.linalg.norm(tex_means[t] * scale - mean))
    assert nearest == base.attrs["texture"]


def test_matching_rules(text_env, shape_env):
    for seed in range(4):
        text_env.reset(seed=seed)
        u = text_env.unwrapped
        tex = u.target_base().attrs["texture"]
        assert {o.attrs["texture"] for o in u.matching()} == {tex}
        assert all(o.attrs["texture"] != tex for o in u.dragged() if o.attrs["role"] == "distractor")
        assert 2 <= u.horizon == len(u.matching()) <= 8 and u.step_limit == u.horizon + 2
        shape_env.reset(seed=seed)
        v = shape_env.unwrapped
        prof = shapes.spec(v.target_base().attrs["shape"]).profile
        assert all(shapes.spec(o.attrs["shape"]).profile == prof for o in v.matching())
        assert all(shapes.spec(o.attrs["shape"]).profile != prof for o in v.dragged() if o.attrs["role"] == "distractor")
        for w in (u, v):
            assert not any(w.inside(o, b) for o in w.dragged() for b in w.bases()), "nothing starts in a base"
            assert all(w.oracle.graspable(o) for o in w.matching()), "a grasp clears the neighbours and base walls"


@pytest.mark.parametrize("env_name", ["text_env", "shape_env"])
def test_oracle_solves_and_predicates_reject_wrong_states(env_name, request):
    env = request.getfixturevalue(env_name)
    info, steps = run_oracle(env, SEED)
    u = env.unwrapped
    assert info["success"], [s.subinstruction for s in steps]
    base = u.target_base()
    assert steps[0].subinstruction.startswith("put the ") and steps[0].subinstruction.endswith(
        f"into the {base.attrs['texture']} {shapes.spec(base.attrs['shape']).display}"
    )
    assert u.plan_next() is None
    # a distractor teleported into the base
    distractor = next(o for o in u.dragged() if o.attrs["role"] == "distractor")
    saved = (*distractor.xy(), distractor.yaw())
    u.set_pose_now(distractor, *base.xy(), 0.0, z=0.1)
    assert u.inside(distractor, base) and not u._check_success()[0]
    step = u.plan_next()
    assert step is not None and step.pick_id == distractor.id
    u.set_pose_now(distractor, *saved)
    assert u._check_success()[0]
    # a matching object missing from the base (the top of its pile: the rest stays physical)
    match = max(u.matching(), key=lambda o: o.z())
    saved = (*match.xy(), match.yaw(), match.z())
    u.set_pose_now(match, 0.0, -0.25, 0.0)
    success, progress = u._check_success()
    assert not success and progress < 1.0
    step = u.plan_next()
    assert step is not None and step.pick_id == match.id and step.target == base.id
    u.set_pose_now(match, saved[0], saved[1], saved[2], z=saved[3])


def test_captions_and_vqa_name_shape_and_texture(shape_env):
    _, info = shape_env.reset(seed=SEED)
    u = shape_env.unwrapped
    ann = info["annotations"]
    objs = ann["objects"]
    for rec, o in zip(objs, u.objects):
        want = f"the {o.attrs['texture']} {shapes.spec(o.attrs['shape']).display}"
        assert captions.name(rec, objs).startswith(want)
    text = captions.describe_scene(ann)
    some = u.dragged()[0]
    assert f"{some.attrs['texture']} {shapes.spec(some.attrs['shape']).display}" in text
    qa = {q["question"]: q for q in vqa.generate(ann)}
    for shape_name in {shapes.spec(o.attrs["shape"]).display for o in u.dragged()}:
        have = [o for o in u.objects if shapes.spec(o.attrs["shape"]).display == shape_name]
        assert vqa.generate_vima(ann) and shape_name  # slots come from the scene
        q = qa.get(f"What texture is the {shape_name}?")
        if q is not None:
            assert sorted(q["value"]) == sorted(o.attrs["texture"] for o in have)
        q = qa.get(f"How many {captions.plural(shape_name)} are on the table?")
        if q is not None:
            assert q["value"] == len(have)
    rng = np.random.default_rng(0)
    for q in vqa.generate_vima(ann, rng):
        if q["question"].startswith("What is the shape of the object in the "):
            area = q["question"][len("What is the shape of the object in the "):-1]
            assert sorted(q["value"]) == sorted(shapes.spec(r["shape"]).display for r in objs if area in r["areas"])
        if q["question"].startswith("How many objects have the "):
            tex = q["question"][len("How many objects have the "):-len(" texture?")]
            assert q["value"] == sum(1 for o in u.objects if o.attrs["texture"] == tex)
    # after the oracle: the base holds exactly the matching objects, and the captions say so
    info, _ = run_oracle(shape_env, SEED)
    ann = info["annotations"]
    base = u.target_base()
    inside = sorted(a for r, a, b in ann["relations"] if r == "in_base" and b == base.id)
    assert inside == sorted(o.id for o in u.matching())
    base_words = f"{base.attrs['texture']} {shapes.spec(base.attrs['shape']).display}"
    q = {q["question"]: q for q in vqa.generate(ann)}.get(f"How many objects are in the {base_words}?")
    if q is not None:
        assert q["value"] == len(u.matching())
    assert f"is in the {base_words}" in captions.outcome(ann)


def test_text_prompt_for_blocks_bowls(envs):
    env = envs.get(BLOCKS_BOWLS_IDS[0])
    _, info = env.reset(seed=0)
    prompt = env.unwrapped.prompt
    assert info["prompt"] is prompt
    assert prompt.assets == {} and not prompt.is_multimodal and prompt.template == env.unwrapped.instruction
    assert env.unwrapped.get_prompt_and_assets() == (prompt.template, {})


def _asset() -> PromptAsset:
    img = np.zeros((4, 6, 3), np.uint8)
    seg = np.zeros((4, 6), np.int32)
    return PromptAsset("object", {"top": img, "front": img}, {"top": seg, "front": seg}, {"obj_id": 1, "obj_name": "heart", "obj_color": "red"})


def test_multimodal_prompt_validation():
    with pytest.raises(ValueError, match="without an asset"):
        MultimodalPrompt("Put all objects with the same texture as {base} into it.", {})
    with pytest.raises(ValueError, match="assets without a placeholder"):
        MultimodalPrompt("Put it here.", {"base": _asset()})
    with pytest.raises(ValueError, match="placeholder"):
        text_prompt("Put {base} here.")
    with pytest.raises(ValueError):
        PromptAsset("object", {"top": np.zeros((4, 6, 3), np.uint8)}, {"top": np.zeros((4, 6), np.int32)}, {})
    with pytest.raises(ValueError):
        PromptAsset("scene", {v: np.zeros((4, 6, 3), np.uint8) for v in ("top", "front")},
                    {v: np.zeros((4, 6), np.int32) for v in ("top", "front")}, {"obj_id": 1})
    ok = MultimodalPrompt("Put {base} here.", {"base": _asset()})
    assert [type(s) for s in ok.segments()] == [str, PromptAsset, str]
    assert ok.render().shape[1] == 900


def test_packing_capacity_and_regions():
    # a 21 cm container holds the catalog's 8 (3 flat, piles of 3), a bowl far fewer
    assert packing.capacity("container", ["block"] * 9) == 9
    assert packing.capacity("bowl", ["ring"] * 3) == 1  # rings are never stacked
    assert packing.capacity("bowl", ["heart"] * 4) == 2  # one flat, one on it (bowl piles: 2)
    assert packing.capacity("container", ["heart"] * 4) == 4
    assert vima_same._PutSameEnv._fit("container", ["block"] * 8) == ["block"] * 8
    assert vima_same._PutSameEnv._fit("bowl", ["ring"] * 3) is None  # under 2: the sampler redraws
    # the dry run counts piled objects as occupied, as the oracle's live check does: ignoring the
    # L-shape on the triangle it found the V a flat spot that the live check then did not
    spots = packing.pack("bowl", ["triangle", "l_shape", "letter_G", "letter_G", "letter_V", "letter_A"])
    assert [s.support if s else "full" for s in spots] == [None, 0, None, 2, "full", "full"]
    spots = packing.pack("container", ["block", "block"])
    assert all(s is not None for s in spots)
    for s in spots:
        assert shapes.contains("container", (0, 0), 0.0, (s.x, s.y))


def test_action_captions_match_the_oracle(text_env):
    """Captions of each oracle step read like its sub-instruction (seed 8: three letters in a bowl,
    one of them piled; a bowl's piles hold two, ``packing.MAX_LAYERS_BOWL``).

    Seed 4 served until the oracle changes of 2026-12-15 (evening): its first place now leaves the
    heart on the hand (it is retried and the episode succeeds, docs/tasks.md), so the caption of
    that step rightly differs from its sub-instruction.
    """
    _, info = text_env.reset(seed=8)
    u = text_env.unwrapped
    before = info["annotations"]
    said = []
    while (step := u.plan_next()) is not None:
        _, _, terminated, truncated, info = text_env.step(step.action)
        said.append((step.subinstruction, captions.describe_action(before, info["annotations"])))
        before = info["annotations"]
        if terminated or truncated:
            break
    assert info["success"] and said
    assert all(a == b for a, b in said), said
    assert any(r[0] == "on" for r in before["relations"]) == (captions.highest_stack(before) > 1)


def test_a_grasp_that_missed_is_not_planned_again_where_the_object_lies(text_env):
    """The env records a pick that closed on nothing; the oracle then plans another pick."""
    text_env.reset(seed=SEED)
    u = text_env.unwrapped
    step = u.plan_next()
    obj = next(o for o in u.objects if o.id == step.pick_id)
    u._record_miss(np.asarray(step.action, dtype=np.float64), {o.id: (*o.xy(), o.yaw()) for o in u.objects})
    missed = [g for g in shapes.grasps(obj.attrs["shape"]) if u.oracle.grasp_missed(obj, g)]
    assert len(missed) == 1 and missed[0] not in u.oracle.grasps_of(obj)
    again = u.plan_next()
    assert not np.allclose(again.action[:3], step.action[:3], atol=1e-3)  # another grasp (or object)
    text_env.reset(seed=SEED)  # a reset forgets the misses
    assert u.missed_grasps == [] and np.allclose(u.plan_next().action, step.action)


def test_counts_reach_the_catalog_horizon_and_a_second_base_keeps_the_table_free():
    rng = np.random.default_rng(0)
    one = {vima_same._match_count(rng, 1) for _ in range(300)}
    two = {vima_same._match_count(rng, 2) for _ in range(300)}
    assert one == set(range(2, 9)) and two == set(range(2, vima_same.TWO_BASES_MATCH + 1))
    for n_bases, cap in ((1, vima_same.MAX_DRAGGED), (2, vima_same.TWO_BASES_DRAGGED)):
        for n_match in range(2, (8 if n_bases == 1 else vima_same.TWO_BASES_MATCH) + 1):
            n_dis = {vima_same._distractor_count(rng, n_bases, n_match) for _ in range(50)}
            assert min(n_dis) >= 1 and max(n_dis) <= max(1, cap - n_match)


@pytest.mark.parametrize("env_name,seed", [("text_env", 3), ("shape_env", 26)])
def test_oracle_packs_eight_objects_into_one_base(env_name, seed, request):
    env = request.getfixturevalue(env_name)
    info, steps = run_oracle(env, seed)
    u = env.unwrapped
    base = u.target_base()
    assert u.horizon == 8 and info["success"] and len(steps) == 8, [s.subinstruction for s in steps]
    assert all(u.inside(o, base) for o in u.matching())
    assert max(u.layer(o, base) for o in u.matching()) >= 2  # 8 objects need piles


def test_the_oracle_follows_the_dry_run_plan(text_env):
    # L1 episode 37 of the harness (reset seed 915739): two letters E and a T in a bowl. A 1 mm /
    # 2 degree offset of the first E sends the greedy scan's second E elsewhere, and then the T
    # fits nowhere; the oracle keeps the planned spots instead.
    from peria_envs.vima import shapes as vshapes

    info, steps = run_oracle(text_env, 915739)
    u = text_env.unwrapped
    base = u.target_base()
    plan = u.oracle.packing()
    assert info["success"] and len(steps) == u.horizon == len(plan) == 3
    first = vshapes.footprint("letter_E", 0.001, 0.0, 0.03)
    greedy = packing.flat_spot("letter_E", "bowl", (0.0, 0.0, 0.0), [first])
    assert math.dist((greedy.x, greedy.y), (plan[1].x, plan[1].y)) > 0.03  # the knife's edge
    for o, sp in zip(u.matching(), plan):
        where = o.xy() - base.xy()
        assert math.dist(where, (sp.x, sp.y)) < 0.01, (o.id, where, sp)
        assert (u.layer(o, base) == 1) == (sp.support is None)
