"""Each domain's committed shared parts are the default of every trainer given data of that domain."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from peria_agents.components import defaults
from peria_bench import trainers

SAMPLE = Path(__file__).parent / "data" / "sample"  # two Blocks&Bowls tasks


def _fake_collection(root: Path, *tasks: str) -> str:
    for t in tasks:
        (root / f"{t}-v0").mkdir(parents=True)
    return str(root)


def test_the_domain_is_read_from_the_task_folders(tmp_path):
    assert defaults.domain_of(str(SAMPLE)) == "blocks_bowls"
    letters = _fake_collection(tmp_path / "l", "SpellLongWords", "SortConsLettersOrder")
    assert defaults.domain_of(letters) == "letters"
    with pytest.raises(ValueError, match="tasks of blocks_bowls, letters"):
        defaults.domain_of(f"{SAMPLE},{letters}")
    with pytest.raises(ValueError, match="no PERIA task"):
        defaults.domain_of(str(tmp_path / "l" / "SpellLongWords-v0"))


def test_fill_takes_the_domains_part_and_keeps_what_was_given(tmp_path, monkeypatch):
    letters = _fake_collection(tmp_path / "l", "SpellLongWords")
    args = defaults.fill(argparse.Namespace(data=letters, lm=None, vision="my/vision"), lm="lm", vision="vision")
    assert args.lm == "components/letters/lm" and args.vision == "my/vision"
    bb = defaults.fill(argparse.Namespace(data=str(SAMPLE), editor=None), editor="editor")
    assert bb.editor == defaults.EDITOR == "components/blocks_bowls/editor_cw"
    vima = _fake_collection(tmp_path / "v", "RearrangeObjtoGoal")
    assert defaults.fill(argparse.Namespace(data=vima, vision=None), vision="vision").vision == "components/vima/vision"
    monkeypatch.delitem(defaults.COMPONENTS, "vima")  # a domain without committed parts is refused by name
    with pytest.raises(ValueError, match="no shared parts are committed for vima"):
        defaults.fill(argparse.Namespace(data=vima, vision=None), vision="vision")
    missing = argparse.Namespace(data=str(tmp_path / "nowhere"), vision=None)
    assert defaults.fill(missing, vision="vision").vision is None  # the trainer's own check names the folder


def test_every_committed_default_exists():
    from peria_agents import checkpoints

    for domain, parts in defaults.COMPONENTS.items():
        for part, name in parts.items():
            assert (checkpoints.resolve(name) / "config.json").is_file(), f"{domain} {part}: {name}"


@pytest.mark.parametrize("agent,options", [("peria", ("lm", "vision", "editor")), ("susie", ("editor",)),
                                           ("cotdiffusion", ("editor", "vision")), ("par", ("lm", "vision")),
                                           ("embodiedgpt", ("lm", "vision")), ("lisa", ("vision",))])
def test_trainers_leave_the_parts_to_the_data(agent, options):
    args = trainers.parser_for(trainers.load(agent)).parse_args(["--agent", agent, "--data", "d", "--out", "o"])
    assert all(getattr(args, o) is None for o in options)
