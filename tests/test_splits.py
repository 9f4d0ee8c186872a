"""No training episode falls into an evaluation split (``peria_envs/data/splits.yaml``, docs/levels.md).

(a) the layout-seed ranges of train/L1/L2/L3 are disjoint; (b) training (and L1) episodes of every
Blocks&Bowls and Letters env, sampled with the envs' own code over many seeds, use no held-out
L2 attribute, no L3 pairing and no L3 phrasing, while every L2 / L3 episode does use one; (c) the
data file parses, every registered task and the eight VIMA tasks have phrasings, and paraphrases
keep their template's placeholders.  Episodes are sampled without a physics scene
(``tasks.common.sample_episode``); one real reset per domain checks that this is the same episode.
"""

from __future__ import annotations

import configparser
import itertools
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import peria_envs  # noqa: F401 - registers the envs
from peria_envs import palette, splits, workspace
from peria_envs.letters import glyphs, words
from peria_envs.registration import TASKS
from peria_envs.tasks.common import sample_episode

REPO = Path(__file__).resolve().parent.parent
VIMA_TASKS = (
    "RearrangeObjtoGoal",
    "RearrangeObjtoGoalthenRestore",
    "SweepNoExceedCons",
    "SweepNoTouchCons",
    "PutSameTextfromGoal",
    "PutSameShapefromGoal",
    "FollowMotionObj",
    "StackObjFollow",
)
#: The held-out glyphs of Letters L2 (splits.yaml version 2): one case of eight letters.
LETTERS_HELDOUT = ("J", "Q", "X", "Z", "f", "k", "w", "y")
#: Seeds sampled per level (Letters layouts cost ~50x more than Blocks&Bowls ones).
SEEDS = {"blocks_bowls": {"train": 200, "L1": 50, "L2": 50, "L3": 50}, "letters": {"train": 30, "L1": 10, "L2": 15, "L3": 15}}


def _envs(domain: str) -> list[tuple[str, type]]:
    return [(env_id, cls) for env_id, cls in TASKS.items() if getattr(cls, "DOMAIN", None) == domain]


def _uses(cls, ep: dict) -> dict[str, list[str]]:
    objs = ep["objects"]
    attrs = {"colors": [o["color"] for o in objs]}
    if cls.DOMAIN == "letters":
        attrs["letters"] = [o["letter"] for o in objs if "letter" in o]
        attrs["cases"] = [o["case"] for o in objs if "case" in o]
    return splits.heldout_uses(cls.task_name(), cls.DOMAIN, attrs, ep["slots"], ep["instruction"])


# ---------------------------------------------------------------------------------- (a) seeds
def test_seed_ranges_are_disjoint():
    ranges = {level: splits.seed_range(level) for level in splits.LEVELS}
    for a, b in itertools.combinations(splits.LEVELS, 2):
        ra, rb = ranges[a], ranges[b]
        assert ra.stop <= rb.start or rb.stop <= ra.start, (a, b)
    for level in splits.LEVELS:
        for seed in (0, 1, 12345, splits.TRAIN_SEED_LIMIT - 1):
            s = splits.layout_seed(level, seed)
            assert s in ranges[level] and splits.level_of_layout_seed(s) == level
            assert splits.episode_split_key(level, seed) == (level, s)
        with pytest.raises(ValueError):
            splits.layout_seed(level, splits.TRAIN_SEED_LIMIT)
        with pytest.raises(ValueError):
            splits.layout_seed(level, -1)
    keys = {splits.episode_split_key(level, 7) for level in splits.LEVELS}
    assert len(keys) == len(splits.LEVELS)
    assert splits.layout_seed("train", 5) == 5  # training layouts are what they always were
    assert splits.L3_SEED_OFFSET == splits.SEED_OFFSETS["L3"]


# ---------------------------------------------------------------------------------- (b) episodes
@pytest.mark.parametrize("domain", ["blocks_bowls", "letters"])
def test_training_episodes_use_nothing_held_out(domain):
    envs = _envs(domain)
    assert envs, domain
    for env_id, cls in envs:
        for level in ("train", "L1"):
            for seed in range(SEEDS[domain][level]):
                ep = sample_episode(cls, level, seed)
                assert ep["template"] == cls.TEMPLATE, (env_id, level, seed)
                assert ep["instruction"] == cls.TEMPLATE.format(**ep["slots"]), (env_id, level, seed)
                uses = _uses(cls, ep)
                assert uses == {"L2": [], "L3": []}, (env_id, level, seed, uses)


@pytest.mark.parametrize("domain", ["blocks_bowls", "letters"])
def test_evaluation_episodes_use_held_out_things(domain):
    for env_id, cls in _envs(domain):
        pairs = splits.heldout_pairs(cls.task_name(), "L3")
        for seed in range(SEEDS[domain]["L2"]):
            ep = sample_episode(cls, "L2", seed)
            uses = _uses(cls, ep)
            assert uses["L2"] and not uses["L3"], (env_id, seed, uses)
            assert ep["instruction"] == cls.TEMPLATE.format(**ep["slots"])
        phrasings_seen = set()
        for seed in range(SEEDS[domain]["L3"]):
            ep = sample_episode(cls, "L3", seed)
            uses = _uses(cls, ep)
            assert not uses["L2"], (env_id, seed, uses)  # L3 recombines training objects
            assert ep["template"] in splits.phrasings(cls.task_name(), "L3"), (env_id, seed)
            for slot, values in pairs.items():
                assert ep["slots"][slot] in values, (env_id, seed, slot)
            phrasings_seen.add(ep["template"])
        assert len(phrasings_seen) > 1, env_id  # L3 draws among the paraphrases


@pytest.mark.slow
def test_letters_heldout_glyphs_only_at_l2():
    """Held-out glyphs: never in a train/L1/L3 Letters episode, at least one in every L2 episode."""
    held = set(splits.heldout_attributes("letters")["letters"])
    assert held == set(LETTERS_HELDOUT)
    train = splits.attributes("letters", "train")["letters"]
    # every letter stays in training in one case at least: every listed word is spellable there
    assert {g.lower() for g in train} == {g.lower() for g in glyphs.GLYPHS}
    assert all(c in {g.lower() for g in train} for name in words.WORD_LISTS for w in words.load(name) for c in w)
    # every symmetry class has held-out members (the Shape tasks plant one at L2)
    for kind, members in glyphs.SYMMETRY.items():
        assert members & held and members - held, kind
    colors = set(splits.heldout_attributes("letters")["colors"])
    for env_id, cls in _envs("letters"):
        for level in ("train", "L1", "L3"):
            for seed in range(50):
                used = {o["letter"] for o in sample_episode(cls, level, seed)["objects"]}
                assert not used & held, (env_id, level, seed, sorted(used & held))
        for seed in range(50):
            ep = sample_episode(cls, "L2", seed)
            used = [o["letter"] for o in ep["objects"]]
            assert set(used) & held, (env_id, seed, used)
            assert {o["color"] for o in ep["objects"]} & colors, (env_id, seed)  # and a held-out color
            kind = getattr(cls, "SYMMETRY_KIND", "")
            if kind:  # Shape: a held-out glyph is one of the letters to sort
                assert set(used) & held & glyphs.SYMMETRY[kind], (env_id, seed, used)


def test_sampling_without_physics_is_the_real_episode():
    for env_id, level, seed in (("PERIA/MoveColorBlocktoArea-v0", "L3", 4), ("PERIA/SpellTransName-v0", "L3", 2)):
        env = gym.make(env_id, level=level)
        try:
            env.reset(seed=seed)
            u = env.unwrapped
            ep = sample_episode(TASKS[env_id], level, seed)
            assert u.instruction == ep["instruction"]
            assert [{"kind": o.kind, "color": o.color, "size": o.size, **o.attrs} for o in u.objects] == ep["objects"]
        finally:
            env.close()


# ---------------------------------------------------------------------------------- (c) the file
def test_data_file_parses_and_covers_every_task():
    data = splits.load_splits()
    assert isinstance(data["version"], int) and splits.version() == data["version"]
    registered = {splits.bare_task_name(env_id): cls for env_id, cls in TASKS.items()}
    assert len(registered) >= 21
    for name, cls in registered.items():
        assert name in splits.tasks(), name
        assert splits.load_splits()["tasks"][name]["domain"] == getattr(cls, "DOMAIN", None), name
        if getattr(cls, "TEMPLATE", ""):
            # the default training instruction is the env's TEMPLATE (committed results stay valid)
            assert splits.instruction_template(name, "train") == cls.TEMPLATE
    for name in VIMA_TASKS:
        assert name in splits.tasks("vima")
    assert len(splits.tasks("blocks_bowls")) == 12 and len(splits.tasks("letters")) == 9
    assert len(splits.tasks("vima")) == 8


def test_paraphrases_keep_placeholders_and_never_train():
    for name in splits.tasks():
        train = splits.phrasings(name, "train")
        held = splits.phrasings(name, "L3")
        assert len(held) >= 2 and len(set(held)) == len(held), name
        assert not set(held) & set(train), name
        for text in [*train, *held]:
            assert splits.placeholders(text) == splits.placeholders(train[0]), (name, text)
            assert text.endswith("."), (name, text)
        # a training instruction never reads as an L3 phrasing, whatever fills the slots
        filled = train[0].format(**{k: "xyz" for k in splits.placeholders(train[0])})
        assert not splits.heldout_uses(name, "blocks_bowls", instruction=filled)["L3"], name


def test_instruction_template_api():
    rng = np.random.default_rng(0)
    name = "StackBlocksOfSameColor"
    for level in splits.TRAINING_LIKE:
        assert splits.instruction_template(name, level, rng) == "Stack all the blocks of the same color."
    assert splits.instruction_template(name, "L3") == splits.phrasings(name, "L3")[0]
    assert {splits.instruction_template(name, "L3", rng) for _ in range(40)} == set(splits.phrasings(name, "L3"))
    assert splits.instruction_template("PERIA/StackBlocksOfSameColor-v0", "train") == "Stack all the blocks of the same color."
    assert splits.instruction_template("NotATask", "L3", default="Do {x}.") == "Do {x}."
    with pytest.raises(KeyError):
        splits.instruction_template("NotATask", "train")
    with pytest.raises(ValueError, match="level"):
        splits.instruction_template(name, "L4")


def test_attribute_sets():
    # Blocks&Bowls: today's palettes in today's order (layouts unchanged)
    assert splits.attributes("blocks_bowls", "train")["colors"] == palette.TRAIN_COLORS
    assert splits.attributes("blocks_bowls", "L2")["colors"] == palette.HELDOUT_COLORS + ("blue", "red", "green")
    # Letters (version 2): training glyphs are GLYPHS (in GLYPHS order) without the held-out ones
    assert splits.version() == 2
    assert splits.heldout_attributes("letters")["letters"] == LETTERS_HELDOUT
    assert splits.attributes("letters", "train")["letters"] == tuple(g for g in glyphs.GLYPHS if g not in LETTERS_HELDOUT)
    assert splits.attributes("letters", "L2")["letters"][: len(LETTERS_HELDOUT)] == LETTERS_HELDOUT
    assert sorted(splits.attributes("letters", "L2")["letters"]) == sorted(glyphs.GLYPHS)
    assert splits.attributes("letters", "train")["colors"] == tuple(c for c in palette.TRAIN_COLORS if c != "gray")
    for domain in splits.DOMAINS:
        held = splits.heldout_attributes(domain)
        train = splits.attributes(domain, "train")
        assert splits.attributes(domain, "L1") == train
        for level in ("train", "L1", "L3"):
            for key, values in splits.attributes(domain, level).items():
                assert not set(values) & set(held.get(key, ())), (domain, level, key)
        for key, values in held.items():
            if values:
                assert set(values) & set(splits.attributes(domain, "L2")[key]), (domain, key)
    vima = {level: splits.attributes("vima", level) for level in splits.LEVELS}
    assert set(vima["train"]) == {"dragged_shapes", "base_shapes", "dragged_textures", "base_textures"}
    assert set(vima["train"]["dragged_shapes"]) == {
        "letter_A", "letter_E", "letter_G", "letter_M", "letter_T", "letter_V", "block", "cross",
        "triangle", "flower", "heart", "ring", "pentagon", "l_shape",
    }
    assert set(vima["train"]["base_shapes"]) == {"bowl", "frame", "container"}
    assert set(vima["L2"]["dragged_shapes"]) == {"letter_R", "diamond", "hexagon", "round", "star"}
    assert set(vima["L2"]["base_shapes"]) == {"pallet", "pan"}
    assert not set(vima["train"]["dragged_textures"]) & set(vima["train"]["base_textures"])
    # L3 swaps the two texture sets: novel object-texture combinations
    assert vima["L3"]["dragged_textures"] == vima["train"]["base_textures"]
    assert vima["L3"]["base_textures"] == vima["train"]["dragged_textures"]
    assert vima["L3"]["dragged_shapes"] == vima["train"]["dragged_shapes"]


def test_heldout_pairs_are_valid_training_attributes():
    for name in splits.tasks():
        for slot, values in splits.heldout_pairs(name, "L3").items():
            assert values, (name, slot)
            for v in values:
                if slot == "area":
                    assert v in workspace.AREAS
                elif slot == "category":
                    assert v in palette.COLOR_CATEGORIES
                elif slot == "word":
                    wl = {"SpellCSConfName": "cs_conferences", "SpellTransName": "transportation"}[name]
                    assert v in words.word_set(wl)
        assert splits.heldout_pairs(name, "train") == {} and splits.heldout_pairs(name, "L2") == {}


def test_data_file_ships_with_the_package():
    cfg = configparser.ConfigParser()
    cfg.read(REPO / "setup.cfg")
    assert "data/*.yaml" in cfg["options.package_data"]["peria_envs"]
    assert any(r.strip().lower().startswith("pyyaml") for r in cfg["options"]["install_requires"].splitlines())
    assert splits.DATA_FILE.is_file() and splits.DATA_FILE.parent == Path(peria_envs.__file__).parent / "data"
