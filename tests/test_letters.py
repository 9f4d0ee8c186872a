"""Letters domain: glyph geometry and symmetry table, word lists, success checkers, oracle, annotations."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import sapien
from conftest import run_oracle
from shapely.geometry import Point, Polygon

from peria_envs import workspace
from peria_envs.letters import glyphs, grasping, meshes, rows, words
from peria_envs.tasks import letters as L
from peria_envs.tasks.letters.spell import _SpellEnv

LETTER_IDS = [t.ENV_ID for t in L.ALL_TASKS]


# ---------------------------------------------------------------------------------- glyphs
def test_nine_letters_tasks_registered():
    assert len(LETTER_IDS) == 9
    assert all(t.DOMAIN == "letters" for t in L.ALL_TASKS)


@pytest.mark.parametrize("kind", sorted(glyphs.SYMMETRY))
def test_symmetry_table_matches_rendered_glyphs(kind):
    """Membership is exactly 'IoU(glyph, mirrored/rotated glyph) >= threshold' for every glyph."""
    tau = glyphs.SYMMETRY_IOU_THRESHOLD[kind]
    ious = {g: glyphs.symmetry_iou(g, kind) for g in glyphs.GLYPHS}
    members = {g for g, v in ious.items() if v >= tau}
    assert members == set(glyphs.SYMMETRY[kind]), {g: round(v, 3) for g, v in ious.items() if (v >= tau) != (g in glyphs.SYMMETRY[kind])}
    # and the classes are well separated, not decided by a hair
    lowest_member = min(ious[g] for g in members)
    highest_other = max(v for g, v in ious.items() if g not in members)
    assert lowest_member - highest_other >= 0.02


def test_uppercase_symmetry_is_the_catalogs():
    upper = {k: "".join(sorted(g for g in v if g.isupper())) for k, v in glyphs.SYMMETRY.items()}
    assert upper == {"vertical": "AHIMOTUVWXY", "horizontal": "BCDEHIKOX", "central": "HINOSXZ"}


def test_glyph_set_and_sizes():
    assert len(glyphs.GLYPHS) == 51 and "l" not in glyphs.GLYPHS and "L" in glyphs.GLYPHS
    assert glyphs.extent("H")[0] == pytest.approx(glyphs.CAP_HEIGHT, abs=1e-4)
    for g in glyphs.GLYPHS:
        ex, ey, ez = glyphs.extent(g)
        assert 0.035 <= ex <= 0.075 and 0.01 <= ey <= 0.08 and ez == glyphs.THICKNESS
        assert grasping.grasps(g), g
        assert all(gr.span <= grasping.MAX_SPAN for gr in grasping.grasps(g))


def test_lying_glyph_reads_upright_in_top_down_image():
    """Letter frame: +x (image up) is the glyph's up, +y (image left) the glyph's left."""
    fp = glyphs.footprint("L")  # the foot of an L points right: to -y; its stem is on the left: +y
    x0, y0, x1, y1 = fp.bounds
    foot = fp.intersection(Polygon([(x0, y0), (x0 + 0.012, y0), (x0 + 0.012, y1), (x0, y1)]))
    stem_top = fp.intersection(Polygon([(x1 - 0.01, y0), (x1, y0), (x1, y1), (x1 - 0.01, y1)]))
    assert foot.bounds[1] < stem_top.bounds[1] - 0.01  # the foot reaches further right than the stem
    assert stem_top.centroid.y > 0  # the stem is on the left


@pytest.mark.parametrize("glyph", ["B", "O", "g", "e", "S", "i", "W"])
def test_convex_decomposition_is_exact(glyph):
    shape = glyphs.footprint(glyph)
    pieces = meshes.convex_pieces(shape)
    polys = [Polygon(p) for p in pieces]
    assert all(p.is_valid and abs(p.convex_hull.area - p.area) < 1e-10 for p in polys)
    assert sum(p.area for p in polys) == pytest.approx(shape.area, rel=1e-6)
    assert all(p.difference(shape.buffer(1e-6)).area < 1e-10 for p in polys)


def test_meshes_are_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("PERIA_CACHE", str(tmp_path))
    path = meshes.visual_mesh_path("Q")
    assert path.startswith(str(tmp_path)) and meshes.visual_mesh_path("Q") == path
    assert meshes.collision_mesh_path("q") != meshes.collision_mesh_path("Q")  # case-safe names


# ---------------------------------------------------------------------------------- words
def test_word_lists():
    for name in words.WORD_LISTS:
        ws = words.load(name)
        assert ws and all(w.isalpha() and w.islower() for w in ws)
    assert {"icml", "iclr", "cvpr", "aaai", "kdd", "acl"} <= words.word_set("cs_conferences")
    assert {"car", "bus", "train", "plane", "ship"} <= words.word_set("transportation")
    assert len(words.load("english")) > 3000
    assert words.spellable("Train", words.counts("nIartX"))
    assert not words.spellable("aaai", words.counts("aAi"))
    assert words.longest_spellable("stpoaerx") >= 6


# ---------------------------------------------------------------------------------- helpers
def _set(obj, x, y, yaw=0.0, z=0.0005):
    obj.actor.set_pose(sapien.Pose(p=[x, y, z], q=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]))


def _lay_row(objs, x=-0.22, y_left=0.24, gap=0.015):
    """Put letters in one row, left to right, upright."""
    y_edge = y_left
    for o in objs:
        w = glyphs.extent(o.attrs["letter"])[1]
        _set(o, x, y_edge - w / 2)
        y_edge -= w + gap


def _park_rest(u, keep):
    """Spread the other letters along the top edge, far apart."""
    rest = [o for o in u.letters() if o not in keep]
    for k, o in enumerate(rest):
        _set(o, 0.06 - 0.075 * (k // 6), 0.24 - 0.095 * (k % 6))


def _check(u) -> bool:
    return bool(u._check_success()[0])


# ---------------------------------------------------------------------------------- checkers
def test_sort_checker(envs):
    env = envs.get("PERIA/SortVerticalSymmBlockstoArea-v0")
    env.reset(seed=5)
    u = env.unwrapped
    assert not _check(u)
    members = u.members()
    others = [o for o in u.letters() if o not in members]
    assert members and others
    _park_rest(u, members)
    _lay_row(members, x=-0.26, y_left=0.27)
    assert _check(u)
    _set(others[0], -0.27, -0.24)  # a non-symmetric letter in the bottom side too
    assert not _check(u)
    _park_rest(u, members)
    _set(members[0], -0.05, -0.2)  # one member left outside
    ok, progress = u._check_success()
    assert not ok and 0 < progress < 1


def test_order_checker_rejects_wrong_rows(envs):
    env = envs.get("PERIA/PutLettersAlphabeticalOrder-v0")
    env.reset(seed=4)
    u = env.unwrapped
    ordered = sorted(u.letters(), key=lambda o: (u.key(o), o.id))
    _lay_row(ordered)
    assert _check(u)
    assert u._check_success()[1] == 1.0
    _lay_row(ordered[::-1])  # reversed
    assert not _check(u)
    swapped = list(ordered)
    i = next(k for k in range(len(swapped) - 1) if u.key(swapped[k]) != u.key(swapped[k + 1]))
    swapped[i], swapped[i + 1] = swapped[i + 1], swapped[i]
    _lay_row(swapped)
    assert not _check(u)
    _lay_row(ordered)
    _set(ordered[-1], -0.22 + 2.5 * rows.ROW_X_TOL, ordered[-1].xy()[1])  # out of line
    assert not _check(u)
    _lay_row(ordered)
    _set(ordered[0], ordered[0].xy()[0], ordered[0].xy()[1], yaw=math.pi)  # upside down
    assert not _check(u)
    _lay_row(ordered, gap=rows.ROW_MAX_GAP + 0.01)  # too far apart to be one row
    assert not _check(u)
    _lay_row(ordered, gap=rows.ROW_MAX_GAP - 0.005)
    assert _check(u)


def test_reverse_and_consonant_checkers(envs):
    env = envs.get("PERIA/PutLettersRevAlphabeticalOrder-v0")
    env.reset(seed=2)
    u = env.unwrapped
    ordered = sorted(u.letters(), key=lambda o: (u.key(o), o.id))
    _lay_row(ordered)
    assert not _check(u)
    _lay_row(ordered[::-1])
    assert _check(u)

    env = envs.get("PERIA/SortConsLettersOrder-v0")
    env.reset(seed=3)
    u = env.unwrapped
    cons = sorted(u.row_letters(), key=lambda o: (u.key(o), o.id))
    vowels = [o for o in u.letters() if o not in cons]
    assert vowels and all(u.key(v) in "aeiou" for v in vowels)
    _park_rest(u, cons)
    _lay_row(cons)
    assert _check(u)
    _lay_row(cons + vowels[:1])  # a vowel at the end of the row
    assert not _check(u)
    _park_rest(u, cons)
    _lay_row(vowels[:1] + cons)  # ... or at its start
    assert not _check(u)


def test_spell_checkers(envs):
    env = envs.get("PERIA/SpellTransName-v0")
    env.reset(seed=6)
    u = env.unwrapped
    word = u.word
    assert word in words.word_set("transportation") and 4 <= len(word) <= 8
    plan = u.oracle._assign(list(word), u.letters(), [])
    _park_rest(u, plan)
    _lay_row(plan)
    assert _check(u)
    _lay_row(plan[::-1])
    assert not _check(u) or plan[::-1] == plan
    _lay_row(plan[:-1])  # one letter short: not a listed name (the scene spells no shorter one)
    _set(plan[-1], 0.05, -0.22)
    assert not _check(u)

    env = envs.get("PERIA/SpellLongWords-v0")
    env.reset(seed=1)
    u = env.unwrapped
    assert u.max_len == len(u.word) == words.longest_spellable([u.glyph(o) for o in u.letters()])
    plan = u.oracle._assign(list(u.word), u.letters(), [])
    _park_rest(u, plan)
    _lay_row(plan)
    assert _check(u)
    shorter = next(
        (w for w in words.spellable_words([u.glyph(o) for o in u.letters()], "english") if len(w) < u.max_len), None
    )
    if shorter is not None:
        sub = u.oracle._assign(list(shorter), u.letters(), [])
        _park_rest(u, sub)
        _lay_row(sub)
        assert not _check(u)  # a real word, but not as long as possible


# ---------------------------------------------------------------------------------- episodes
def _layout(u):
    return [(o.id, o.color, tuple(np.round(o.pose().p, 4))) for o in u.objects]


@pytest.mark.parametrize("env_id", ["PERIA/SortCentralSymmBlockstoArea-v0", "PERIA/SpellCSConfName-v0"])
def test_same_seed_same_episode(envs, env_id):
    env = envs.get(env_id)
    obs_a, info_a = env.reset(seed=9)
    layout_a, text_a, slots_a = _layout(env.unwrapped), env.unwrapped.instruction, dict(env.unwrapped.slots)
    env.reset(seed=10)
    layout_b = _layout(env.unwrapped)
    obs_c, info_c = env.reset(seed=9)
    assert _layout(env.unwrapped) == layout_a and layout_b != layout_a
    assert env.unwrapped.instruction == text_a and env.unwrapped.slots == slots_a
    assert np.array_equal(obs_a["top_rgb"], obs_c["top_rgb"])


def test_scenes_have_an_answer_and_distractors(envs):
    for env_id, seeds in (("PERIA/SpellCSConfName-v0", (0, 1, 2)), ("PERIA/SortHorizontalSymmBlockstoArea-v0", (0, 1))):
        env = envs.get(env_id)
        for seed in seeds:
            env.reset(seed=seed)
            u = env.unwrapped
            if isinstance(u, _SpellEnv):
                assert u.word in u.candidates()
                assert len(u.letters()) >= len(u.word) + 2
            else:
                assert len(u.members()) == u.horizon and len(u.letters()) >= u.horizon + 2
                assert not any(u.in_region(o, u.region) for o in u.letters())  # the blank space is blank
            assert u.HORIZON[0] <= u.horizon <= u.HORIZON[1] and u.step_limit == u.horizon + 2
            pairs = [(o.color, u.glyph(o)) for o in u.letters()]
            assert len(set(pairs)) == len(pairs)  # 'the red letter N' is unambiguous


SOLVE_SEEDS = {env_id: 1 for env_id in LETTER_IDS}


@pytest.mark.parametrize("env_id", LETTER_IDS)
def test_oracle_solves(envs, env_id):
    env = envs.get(env_id)
    info, steps = run_oracle(env, SOLVE_SEEDS[env_id])
    u = env.unwrapped
    assert info["success"], (env_id, [s.subinstruction for s in steps])
    assert len(steps) <= u.step_limit
    assert u.plan_next() is None
    for s in steps:
        assert re.fullmatch(r"move the \w+ letter [A-Za-z] to the .+", s.subinstruction), s.subinstruction


def test_annotations_name_the_letter_that_is_there(envs):
    env = envs.get("PERIA/SortHorizontalSymmBlockstoArea-v0")
    obs, info = env.reset(seed=12)
    u = env.unwrapped
    for _ in range(2):
        ann = info["annotations"]
        text = ann["next_subinstruction"]
        m = re.match(r"move the (\w+) letter ([A-Za-z]) to ", text)
        assert m, text
        color, glyph = m.groups()
        recs = [r for r in ann["objects"] if r["kind"] == "letter" and r["color"] == color and r["letter"] == glyph]
        assert len(recs) == 1
        rec = recs[0]
        assert rec["case"] == ("upper" if glyph.isupper() else "lower")
        # the pick point of the next action lies on that letter, inside its pixel box
        act = ann["next_action"]
        obj = next(o for o in u.objects if o.id == rec["id"])
        assert glyphs.letter_polygon(glyph, *obj.xy(), obj.yaw()).distance(Point(act[0], act[1])) < 0.02
        uu, vv = u.table_to_pixel(act[0], act[1])
        x0, y0, x1, y1 = rec["pixel_box"]
        assert x0 - 1 <= uu <= x1 + 1 and y0 - 1 <= vv <= y1 + 1
        obs, _, term, trunc, info = env.step(np.asarray(act))
        if term:
            break
    # every letter's recorded areas agree with its position
    for rec in info["annotations"]["objects"]:
        assert set(rec["areas"]) == set(workspace.areas_containing(rec["position"][0], rec["position"][1]))
