"""The object / region offline score (``baselines.cliport.region_scores``): it accepts what the env
would (any spot in the named area, anywhere on the named block or bowl, a block the words cannot
tell from the oracle's) and nothing else, and the oracle's own decisions score 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.region_scores import on_footprint, region_scores, step_regions
from peria_agents.components.actor.config import CLIPortConfig

SAMPLE = Path(__file__).parent / "data" / "sample"
RED = {"id": "red_0", "kind": "block", "color": "red", "size": "small", "position": [-0.1, 0.1, 0.02],
       "extent": [0.04, 0.04, 0.04], "yaw": 0.0}
RED2 = {**RED, "id": "red_1", "position": [-0.2, -0.1, 0.02]}
BOWL = {"id": "blue_bowl", "kind": "bowl", "color": "blue", "size": "", "position": [0.0, -0.2, 0.0],
        "extent": [0.12, 0.12, 0.05], "yaw": 0.0}


def test_footprints_turn_with_the_object():
    assert on_footprint(RED, -0.1 + 0.019, 0.1)
    assert not on_footprint(RED, -0.1 + 0.025, 0.1)
    turned = {**RED, "yaw": np.pi / 4}  # a corner now points along x (0.028 m out), a face is 0.02 m away diagonally
    assert on_footprint(turned, -0.1 + 0.026, 0.1) and not on_footprint(RED, -0.1 + 0.026, 0.1)
    assert on_footprint(RED, -0.1 + 0.019, 0.1 + 0.019) and not on_footprint(turned, -0.1 + 0.019, 0.1 + 0.019)


def test_places_by_area_and_by_object():
    ann = {"objects": [RED, RED2, BOWL]}
    action = np.array([-0.1, 0.1, 0.0, 0.05, 0.2, 0.0])  # the oracle: red_0 into the top left area
    sub = "pick up the red block and place it in the top left area"
    assert step_regions(ann, sub, action, (-0.1, 0.1), (0.0, 0.05), False) == (1.0, 1.0)  # another spot in the area
    assert step_regions(ann, sub, action, (-0.2, -0.1), (-0.2, 0.05), True) == (1.0, 0.0)  # the other red block; wrong area
    # a position word tells the two red blocks apart: the other one is wrong now
    sub_pos = "pick up the red block in the top left area and place it in the top left area"
    assert step_regions(ann, sub_pos, action, (-0.2, -0.1), (0.0, 0.05), False)[0] == 0.0
    into_bowl = np.array([-0.1, 0.1, 0.0, 0.0, -0.2, 0.0])
    sub_bowl = "pick up the red block and place it in the blue bowl"
    assert step_regions(ann, sub_bowl, into_bowl, (-0.1, 0.1), (0.04, -0.23), False) == (1.0, 1.0)  # off-centre, in the bowl
    assert step_regions(ann, sub_bowl, into_bowl, (-0.1, 0.1), (0.08, -0.2), True) == (1.0, 0.0)  # beside it


def test_a_place_beside_a_letter_keeps_the_pixel_test():
    b = {**RED, "id": "b", "kind": "letter", "color": "red", "size": "", "position": [0.0, 0.0, 0.01]}
    e = {**RED, "id": "e", "kind": "letter", "color": "cyan", "size": "", "position": [-0.2, 0.1, 0.01]}
    ann = {"objects": [b, e]}
    action = np.array([-0.2, 0.1, 0.0, 0.0, 0.05, 0.0])  # the oracle: e to the spot 5 cm right of b
    sub = "move the cyan letter e to the right of the red letter b"
    # on the reference letter's footprint is not beside it: the pixel test decides, either way
    assert step_regions(ann, sub, action, (-0.2, 0.1), (0.0, 0.0), False) == (1.0, 0.0)
    assert step_regions(ann, sub, action, (-0.2, 0.1), (0.0, 0.05), True) == (1.0, 1.0)
    assert step_regions(ann, "move the cyan letter e to the bottom left area", action, (-0.2, 0.1), (0.0, 0.0), False)[0] == 1.0


def test_another_letter_of_the_same_colour_is_not_the_named_letter():
    """The words name a letter by colour and glyph: a cyan "a" is not "the cyan letter e" (before
    2026-12-21 only kind, colour and size were compared, so any cyan letter counted)."""
    e = {**RED, "id": "e", "kind": "letter", "color": "cyan", "size": "", "letter": "e", "case": "lower",
         "position": [-0.2, 0.1, 0.01]}
    a = {**e, "id": "a", "letter": "a", "position": [0.1, -0.1, 0.01]}
    e2 = {**e, "id": "e2", "position": [0.2, 0.2, 0.01]}  # a second cyan "e": the words cannot tell them apart
    action = np.array([-0.2, 0.1, 0.0, 0.0, -0.2, 0.0])
    sub = "move the cyan letter e to the bottom side"
    assert step_regions({"objects": [e, a]}, sub, action, (0.1, -0.1), (0.0, -0.2), False)[0] == 0.0
    assert step_regions({"objects": [e, a]}, sub, action, (-0.2, 0.1), (0.0, -0.2), False)[0] == 1.0
    assert step_regions({"objects": [e, a, e2]}, sub, action, (0.2, 0.2), (0.0, -0.2), False)[0] == 1.0
    # VIMA's objects carry the prompt role and an index: those do not make two like objects different
    t1 = {**RED, "id": "t1", "kind": "object", "shape": "letter A", "texture": "tiger", "role": "target", "index": 0}
    t2 = {**t1, "id": "t2", "role": "distractor", "index": 3, "position": [0.2, 0.2, 0.02]}
    act = np.array([-0.1, 0.1, 0.0, 0.0, -0.2, 0.0])
    assert step_regions({"objects": [t1, t2]}, "put the tiger letter A to the top side", act, (0.2, 0.2), (0.0, -0.2), False)[0] == 1.0


def test_the_oracles_own_decisions_score_one_and_random_ones_do_not():
    torch.set_num_threads(1)
    ds = CLIPortSteps([SAMPLE], CLIPortConfig(variant="goal", depth=False), split=None)
    lab = ds.labels
    right = region_scores(ds, (lab[:, :3], lab[:, 3:]), [[1.0] * 5] * len(ds))
    assert len(right) == len(ds) > 0 and all(r == [1.0, 1.0, 1.0] for r in right)
    g = torch.Generator().manual_seed(0)
    rnd = torch.stack([torch.randint(0, 64, (len(ds),), generator=g), torch.randint(0, 48, (len(ds),), generator=g),
                       torch.zeros(len(ds), dtype=torch.long)], 1)
    wrong = region_scores(ds, (rnd, rnd.flip(0)), [[0.0] * 5] * len(ds))
    assert sum(r[2] for r in wrong) / len(ds) < 0.2


def test_bowl_places_name_where_a_place_landed():
    from baselines.cliport.bowl_places import landing

    def obj(i, kind, color, x, y):
        return {"id": i, "kind": kind, "color": color, "position": [x, y, 0.0], "extent": [0.1, 0.1, 0.04], "yaw": 0.0}

    ann = {"objects": [obj("red_block", "block", "red", 0.0, 0.0), obj("blue_bowl", "bowl", "blue", 0.3, 0.0),
                       obj("red_bowl", "bowl", "red", -0.3, 0.0), obj("green_bowl", "bowl", "green", 0.0, 0.3),
                       obj("cyan_block", "block", "cyan", 0.0, -0.3)]}
    action = [0.0, 0.0, 0.0, 0.3, 0.0, 0.0]  # pick the red block, place it in the blue bowl
    assert landing(ann, action, (0.31, 0.01)) == "named bowl"
    assert landing(ann, action, (-0.3, 0.0)) == "other bowl, the picked block's colour"
    assert landing(ann, action, (0.0, 0.29)) == "other bowl"
    assert landing(ann, action, (0.0, -0.3)) == "a block"
    assert landing(ann, action, (0.2, 0.2)) == "table"
