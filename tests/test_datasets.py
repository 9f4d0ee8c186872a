"""Demonstration datasets: format round trip, determinism across backends, resume, splits,
derived captions/VQA, PyTorch datasets, and clear errors on damaged or foreign files.

Simulation is kept to one short task (PutBlockInMatchingBowl, 2-3 primitives per episode); the
committed sample in tests/data/sample serves every test that only reads.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from peria_data import card, collect, derived, rollout, writing
from peria_data import format as fmt

SAMPLE = Path(__file__).parent / "data" / "sample"
TASK = "PERIA/PutBlockInMatchingBowl-v0"
REPO = Path(__file__).resolve().parents[1]


def _cfg(out, episodes=5, **kw) -> collect.CollectConfig:
    # the sample's settings (seed 3, shard size 2), one task: its shards equal the sample's layout
    return collect.CollectConfig(out=str(out), env_ids=(TASK,), episodes=episodes, seed=3, shard_size=2, **kw)


def _files(root: Path) -> dict[str, bytes]:
    """Every content file of a dataset folder (the timing log excluded), by relative path."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != fmt.RUN_LOG
    }


def _assert_same(a: Path, b: Path) -> None:
    fa, fb = _files(a), _files(b)
    assert sorted(fa) == sorted(fb)
    for k in fa:
        assert fa[k] == fb[k], f"{k} differs"
    assert card.content_digest(a) == card.content_digest(b)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted one-process collection: 5 episodes, 3 shards (the last one partial)."""
    out = tmp_path_factory.mktemp("reference")
    s = collect.collect(_cfg(out), progress=False)
    assert s.units_done_now == 3 and s.per_task[TASK]["kept"] + s.per_task[TASK]["failed"] == 5
    return out


# ====================================================================== collection
def test_reference_layout_and_sample_agreement(reference):
    shards = fmt.list_shards(reference, verify=True)
    assert [(s.env_id, s.index, s.meta["peria"]["episode_ids"]) for s in shards] == [
        (TASK, 0, [0, 1]),
        (TASK, 1, [2, 3]),
        (TASK, 2, [4]),
    ]
    index = json.loads((reference / fmt.INDEX_FILE).read_text())
    assert index["demos"] + index["failed"] == 5
    # same arguments -> same episodes: the committed sample (same seed and shard size) has the
    # same reset seeds, instructions and splits for its first 3 episodes of this task
    sample = {e["episode_id"]: e for s in fmt.list_shards(SAMPLE) if s.env_id == TASK for e in s.episodes}
    fresh = {e["episode_id"]: e for s in shards for e in s.episodes}
    for i, e in sample.items():
        assert (fresh[i]["reset_kwargs"], fresh[i]["instruction"], fresh[i]["split"]) == (
            e["reset_kwargs"],
            e["instruction"],
            e["split"],
        )


def test_resume_after_worker_exception(reference, tmp_path, monkeypatch):
    out = tmp_path / "resumed"
    cfg = _cfg(out)
    monkeypatch.setattr(rollout, "_EPISODES_STARTED", 0)  # the fault hook counts episodes there
    monkeypatch.setenv(collect.FAULT_ENV, "raise:3")  # shard 0 done, shard 1 dies after one episode
    with pytest.raises(RuntimeError, match="injected failure"):
        collect.collect(cfg, progress=False)
    assert [s.index for s in fmt.list_shards(out)] == [0]
    (out / "PutBlockInMatchingBowl-v0" / ".shard_00001.h5.tmp-999").write_bytes(
        b"partial"
    )  # a killed writer's leftover
    monkeypatch.delenv(collect.FAULT_ENV)
    s = collect.collect(cfg, progress=False)
    assert (s.units_done_now, s.units_skipped) == (2, 1)
    _assert_same(reference, out)
    # a third run finds everything done
    assert collect.collect(cfg, progress=False).units_done_now == 0


def test_more_episodes_extends_a_dataset(reference, tmp_path):
    out = tmp_path / "grown"
    collect.collect(_cfg(out, episodes=3), progress=False)
    s = collect.collect(_cfg(out, episodes=5), progress=False)
    assert (s.units_done_now, s.units_skipped) == (2, 1)  # the partial shard 1 is redone, shard 2 added
    _assert_same(reference, out)


def test_other_settings_are_refused(reference, tmp_path):
    out = tmp_path / "mixed"
    shutil.copytree(reference, out)
    with pytest.raises(SystemExit, match="other settings"):
        collect.collect(collect.CollectConfig(str(out), (TASK,), 5, seed=4, shard_size=2), progress=False)


@pytest.mark.slow
def test_two_workers_killed_run_resumes(reference, tmp_path, monkeypatch):
    """``--workers 2`` whose worker processes die mid-run (``os._exit``: no cleanup, like a kill)
    keeps the shards they finished, byte-identical to one process's; the same arguments then
    finish the folder with no episode missing or duplicated."""
    from concurrent.futures.process import BrokenProcessPool

    out = tmp_path / "two"
    monkeypatch.setenv(collect.FAULT_ENV, "exit:2")  # each worker dies before its 3rd episode
    with pytest.raises(BrokenProcessPool):
        collect.collect(_cfg(out), workers=2, progress=False)
    done = [s.index for s in fmt.list_shards(out)]
    assert 1 <= len(done) < 3
    monkeypatch.delenv(collect.FAULT_ENV)
    s = collect.collect(_cfg(out), progress=False)  # the same arguments, here in one process
    assert s.units_done_now == 3 - len(done)
    _assert_same(reference, out)


def test_cli_collect(reference, tmp_path):
    """``peria-bench collect`` with the arguments of a finished folder: nothing to redo, summary printed."""
    out = tmp_path / "cli"
    shutil.copytree(reference, out)
    args = [
        "collect",
        "--tasks",
        "PutBlockInMatching*",
        "--episodes",
        "5",
        "--seed",
        "3",
        "--shard-size",
        "2",
        "--out",
        str(out),
    ]
    r = subprocess.run(
        [sys.executable, "-m", "peria_bench.cli", *args], capture_output=True, text=True, cwd=REPO, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 shard(s) collected now; 3 were already complete" in r.stdout and TASK in r.stdout
    _assert_same(reference, out)
    r = subprocess.run(
        [sys.executable, "-m", "peria_bench.cli", *args[:-1], str(out), "--level", "L1"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert r.returncode != 0 and "other settings (env_kwargs differ)" in r.stderr, r.stdout + r.stderr


@pytest.mark.slow
def test_ray_backend_matches_local(reference, tmp_path):
    ray = pytest.importorskip("ray")
    out = tmp_path / "ray"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        collect.collect(_cfg(out), workers=2, backend="ray", progress=False)
    finally:
        ray.shutdown()
    _assert_same(reference, out)


def test_failed_oracle_episodes_are_counted_not_kept(tmp_path, monkeypatch):
    """An oracle that gives up (``plan_next() -> None`` before success) makes failed episodes."""
    env = collect._PROCESS_ENVS.get(TASK, _cfg(tmp_path).env_kwargs())
    monkeypatch.setattr(type(env.unwrapped), "plan_next", lambda self: None)
    s = collect.collect(_cfg(tmp_path / "failed", episodes=2), progress=False)
    assert s.per_task[TASK]["kept"] == 0 and s.per_task[TASK]["failed"] == 2 and s.failed == 2
    (shard,) = fmt.list_shards(tmp_path / "failed")
    assert shard.meta["episodes"] == [] and shard.meta["peria"]["failed"] == 2
    assert {f["reason"] for f in shard.failed} == {"oracle stopped before success"}
    with h5py.File(shard.h5) as f:
        assert not [k for k in f if k.startswith("traj_")]
    assert "| 0 | 0 | 0 | 2 |" in card.dataset_card(tmp_path / "failed")


def test_sweep_tasks_are_collected_with_their_push_primitive(tmp_path):
    """Each env runs its own primitive: a sweep task's demos are spatula pushes, not pick-place."""
    sweep = "PERIA/SweepNoExceedCons-v0"
    cfg = collect.CollectConfig(out=str(tmp_path / "sweep"), env_ids=(sweep,), episodes=1, seed=0, views=("top",))
    s = collect.collect(cfg, progress=False)
    assert s.per_task[sweep]["kept"] == 1, s.per_task
    (shard,) = fmt.list_shards(tmp_path / "sweep")
    assert [e["control_mode"] for e in shard.meta["episodes"]] == ["push"]
    (ep,) = fmt.iter_episodes(tmp_path / "sweep")
    assert ep.outcome["success"] and ep.actions.shape[1] == 6


# ====================================================================== format (committed sample)
def test_sample_contents():
    shards = fmt.list_shards(SAMPLE, verify=True)
    assert {s.env_id for s in shards} == {TASK, "PERIA/StackBlocksOfSameColor-v0"}
    eps = list(fmt.iter_episodes(SAMPLE))
    assert len(eps) == 6
    for ep in eps:
        T = ep.steps
        assert ep.actions.shape == (T, 6) and ep.actions.dtype == np.float32
        for key in ("top_rgb", "front_rgb"):
            assert ep.frames[key].shape == (T + 1, 96, 128, 3) and ep.frames[key].dtype == np.uint8
        assert len(ep.annotations) == T + 1 and len(ep.subinstructions) == T
        # the sub-instruction of step t is the annotation's next_subinstruction before it
        assert ep.subinstructions == [a["next_subinstruction"] for a in ep.annotations[:-1]]
        assert ep.annotations[-1]["next_subinstruction"] is None
        assert ep.success[-1] and ep.terminated[-1] and not ep.truncated.any()
        assert ep.instruction == ep.annotations[0]["instruction"] and ep.slots == ep.annotations[0]["slots"]
        assert ep.outcome == {
            "success": True,
            "progress": 1.0,
            "steps": T,
            "horizon": ep.horizon,
            "step_limit": ep.horizon + 2,
        }
    with h5py.File(shards[0].h5) as f:
        g = f[f"traj_{shards[0].episodes[0]['episode_id']}/obs/top_rgb"]
        assert g.compression == "gzip" and g.chunks == (1, 96, 128, 3)


def test_round_trip(tmp_path):
    eps = list(fmt.iter_episodes(SAMPLE))[:2]
    from peria_envs.prompts import MultimodalPrompt, PromptAsset

    rng = np.random.default_rng(0)
    views = ("top", "front")
    asset = PromptAsset(
        "object",
        {v: rng.integers(0, 255, (6, 8, 3), dtype=np.uint8) for v in views},
        {v: rng.integers(0, 300, (6, 8)).astype(np.int16) for v in views},
        {"obj_id": 17, "obj_name": "heart", "obj_color": "polka dot"},
    )
    prompt = MultimodalPrompt("Put all objects with the same texture as {base} into it.", {"base": asset})
    for k, v in fmt.prompt_fields(prompt).items():  # the optional multimodal prompt group
        setattr(eps[1], k, v)
    meta = {
        "env_id": eps[0].env_id,
        "shard": 7,
        "episode_ids": [e.episode_id for e in eps],
        "config": {"env_kwargs": {}},
    }
    path = tmp_path / "x.h5"
    writing.write_shard_h5(path, meta, eps)
    with h5py.File(path) as f:
        back = [fmt.read_episode(f, e.episode_id) for e in eps]
    for a, b in zip(eps, back, strict=True):
        for name in a.__dataclass_fields__:
            va, vb = getattr(a, name), getattr(b, name)
            if isinstance(va, dict) and va and isinstance(next(iter(va.values())), np.ndarray):
                assert va.keys() == vb.keys() and all(np.array_equal(va[k], vb[k]) for k in va), name
            elif isinstance(va, np.ndarray):
                assert np.array_equal(va, vb) and va.dtype == vb.dtype, name
            else:
                assert va == vb, name
    back_prompt = fmt.prompt_from_fields(back[1])
    assert back_prompt.template == prompt.template and back_prompt.placeholders() == ["base"]
    got = back_prompt.assets["base"]
    assert got.obj_info == asset.obj_info and got.placeholder_type == "object"
    assert all(np.array_equal(got.rgb[v], asset.rgb[v]) and np.array_equal(got.segm[v], asset.segm[v]) for v in views)
    assert not fmt.prompt_from_fields(back[0]).assets  # a text-only episode stays text-only


def test_maniskill_loader_reads_a_shard():
    """ManiSkill3's own trajectory loader reads a shard as it is (same-stem JSON, traj_* groups)."""
    from mani_skill.trajectory.dataset import ManiSkillTrajectoryDataset

    s = next(s for s in fmt.list_shards(SAMPLE) if s.env_id == TASK)
    d = ManiSkillTrajectoryDataset(str(s.h5))
    steps = sum(e["elapsed_steps"] for e in s.episodes)
    assert len(d) == steps and d.actions.shape == (steps, 6) and d.obs["top_rgb"].shape == (steps, 96, 128, 3)


def test_version_1_files_are_still_read(sample_copy):
    """v1 stored instruction/slots/split as scalar datasets; readers accept both layouts."""
    s = fmt.list_shards(sample_copy)[0]
    want = [e.instruction for e in fmt.iter_episodes(sample_copy) if e.env_id == s.env_id][:1]
    with h5py.File(s.h5, "a") as f:
        f.attrs["format_version"] = 1
        for e in s.episodes:
            g = f[f"traj_{e['episode_id']}"]
            for k in ("instruction", "slots", "split"):
                g.create_dataset(k, data=g.attrs.pop(k), dtype=h5py.string_dtype())
    meta = json.loads(s.json.read_text())
    meta["peria"]["format_version"] = 1
    s.json.write_text(json.dumps(meta))
    from peria_data import torch_datasets as td

    td.close_files()
    eps = [e for e in fmt.iter_episodes(sample_copy) if e.env_id == s.env_id]
    assert [e.instruction for e in eps][:1] == want and all(e.split in ("train", "test") for e in eps)
    ds = td.DemoStepDataset(sample_copy, split=None, tasks=[s.env_id])
    assert ds[0]["prompt"] == want[0]


def test_documented_h5py_example_runs():
    """The plain-h5py reading example of docs/datasets.md works on the sample."""
    doc = (REPO / "docs" / "datasets.md").read_text()
    code = re.search(r"<!-- reading-example -->\s*```python\n(.*?)```", doc, re.S).group(1)
    assert len(code.strip().splitlines()) <= 12
    ns: dict = {}
    cwd = os.getcwd()
    os.chdir(SAMPLE.parent)
    try:
        exec(compile(code, "docs/datasets.md", "exec"), ns)
    finally:
        os.chdir(cwd)
    assert ns["frames"].shape[1:] == (96, 128, 3) and ns["actions"].shape[1] == 6 and isinstance(ns["instruction"], str)


def test_dataset_card():
    text = card.dataset_card(SAMPLE)
    assert "| `PERIA/PutBlockInMatchingBowl-v0` | 3 | 2 | 1 | 0 |" in text
    assert "| **all** | 6 | 4 | 2 | 0 |" in text and "MB" in text


# ====================================================================== splits, derived sets
def test_split_is_fixed_disjoint_and_80_20():
    eps = [e for s in fmt.list_shards(SAMPLE) for e in s.episodes]
    train = {e["layout_seed"] for e in eps if e["split"] == "train"}
    test = {e["layout_seed"] for e in eps if e["split"] == "test"}
    assert train and test and not train & test
    assert all(e["split"] == fmt.split_of(e["layout_seed"]) for e in eps)
    share = np.mean([fmt.split_of(s) == "test" for s in range(20000)])
    assert 0.19 < share < 0.21
    for ep in fmt.iter_episodes(SAMPLE, frames=False):  # the HDF5 copy agrees with the sidecar
        assert ep.split == fmt.split_of(ep.layout_seed)


def test_derived_sets():
    from peria_envs import captions

    scene = derived.scene_captions(SAMPLE)
    action = derived.action_captions(SAMPLE)
    demo = derived.demonstration_captions(SAMPLE)
    assert len(scene) == 27 and len(action) == 21 and len(demo) == 6
    assert sum(a["text"] == a["subinstruction"] for a in action) >= len(action) - 1
    assert all(d["text"].startswith("Instruction: ") and d["text"].endswith("The task is complete.") for d in demo)
    ep = next(fmt.iter_episodes(SAMPLE, frames=False))
    assert scene[0]["text"] == captions.describe_scene(ep.annotations[0])
    qa = derived.vqa_pairs(SAMPLE)
    assert {q["category"] for q in qa} == {
        "object recognition",
        "color recognition",
        "size identification",
        "number counting",
        "spatial relationship",
    }
    assert qa == derived.vqa_pairs(SAMPLE)  # seeded per keyframe: fixed
    # history questions appear from the second keyframe on
    first = [q for q in qa if q["frame"] == 0 and q["traj"] == qa[0]["traj"] and q["h5"] == qa[0]["h5"]]
    assert len(first) == 20
    sampled = derived.vqa_pairs(SAMPLE, per_frame=3)
    assert len(sampled) == 3 * 27
    for items in (scene, action, demo, qa):
        tr = {(i["env_id"], i["seed"]) for i in items if i["split"] == "train"}
        te = {(i["env_id"], i["seed"]) for i in items if i["split"] == "test"}
        assert tr and te and not tr & te
    assert len(derived.scene_captions(SAMPLE, "test")) + len(derived.scene_captions(SAMPLE, "train")) == 27


# ====================================================================== torch datasets
def test_torch_step_dataset_shapes_and_no_reopen():
    import torch
    from torch.utils.data import DataLoader

    from peria_data import torch_datasets as td

    td.close_files()
    before = td.OPEN_COUNT
    ds = td.DemoStepDataset(
        SAMPLE,
        split=None,
        views=("top_rgb", "front_rgb"),
        image_size=(64, 48),
        tokenizer=lambda s: torch.tensor([len(s)]),
    )
    assert len(ds) == 21 and td.OPEN_COUNT == before  # building the index opens no HDF5 file
    for _ in range(2):
        for i in range(len(ds)):
            item = ds[i]
    assert td.OPEN_COUNT - before == len(ds.shards)  # each file opened once, never per item
    assert item["obs"]["top_rgb"].shape == (3, 48, 64) and item["obs"]["top_rgb"].dtype == torch.uint8
    assert item["next_keyframe"]["front_rgb"].shape == (3, 48, 64)
    assert item["action"].shape == (6,) and item["prompt"].shape == (1,)
    train = td.DemoStepDataset(SAMPLE, split="train")
    test = td.DemoStepDataset(SAMPLE, split="test")
    assert len(train) + len(test) == 21 and len(test) > 0
    batches = list(DataLoader(ds, batch_size=4, num_workers=2, shuffle=True))
    assert sum(len(b["action"]) for b in batches) == 21
    assert batches[0]["obs"]["top_rgb"].shape[1:] == (3, 48, 64) and batches[0]["action"].shape[1] == 6
    assert isinstance(batches[0]["subinstruction"], torch.Tensor)


def test_torch_caption_and_vqa_datasets():
    import torch
    from torch.utils.data import DataLoader

    from peria_data import torch_datasets as td

    scene = td.CaptionDataset(SAMPLE, kind="scene", split=None, float_images=True)
    item = scene[0]
    assert (
        item["image"].shape == (3, 96, 128)
        and item["image"].dtype == torch.float32
        and 0 <= item["image"].min() <= item["image"].max() <= 1
    )
    action = td.CaptionDataset(SAMPLE, kind="action", split="train", image_size=(32, 24))
    a = action[0]
    assert a["image_before"].shape == a["image_after"].shape == (3, 24, 32) and isinstance(a["text"], str)
    demo = td.CaptionDataset(SAMPLE, kind="demonstration", split=None, image_size=(32, 24))
    b = next(iter(DataLoader(demo, batch_size=6, collate_fn=td.pad_collate)))
    assert b["frames"].shape == (6, int(b["length"].max()), 3, 24, 32)
    vqa = td.VQADataset(SAMPLE, split="test", per_frame=2, context_frames=2, tokenizer=str.upper)
    q = next(iter(DataLoader(vqa, batch_size=4, num_workers=2)))
    assert q["image"].shape == (4, 3, 96, 128) and q["context"].shape == (4, 2, 3, 96, 128)
    assert all(s == s.upper() for s in q["question"]) and json.loads(q["value"][0]) is not None
    with pytest.raises(ValueError, match="kind"):
        td.CaptionDataset(SAMPLE, kind="nope")


# ====================================================================== damaged / foreign files
@pytest.fixture
def sample_copy(tmp_path) -> Path:
    out = tmp_path / "sample"
    shutil.copytree(SAMPLE, out)
    return out


def test_truncated_hdf5(sample_copy):
    s = fmt.list_shards(sample_copy)[0]
    data = s.h5.read_bytes()
    s.h5.write_bytes(data[: len(data) // 2])
    with pytest.raises(fmt.DatasetError, match="truncated"):
        fmt.list_shards(sample_copy, verify=True)
    with pytest.raises(fmt.DatasetError, match="truncated or corrupt"):
        fmt.open_shard(s.h5)
    from peria_data import torch_datasets as td

    ds = td.DemoStepDataset(sample_copy, split=None)
    i = next(k for k, row in enumerate(ds.index) if row[0] == str(s.h5.relative_to(sample_copy)))
    with pytest.raises(fmt.DatasetError, match="truncated"):
        ds[i]
    # the collector does not take the damaged shard for done
    cfg = collect.CollectConfig(str(sample_copy), (s.env_id,), 3, seed=3, shard_size=2)
    assert not collect.unit_done(cfg, collect.WorkUnit(s.env_id, s.index, tuple(s.meta["peria"]["episode_ids"])))


def test_hdf5_without_peria_keys(sample_copy):
    s = fmt.list_shards(sample_copy)[0]
    with h5py.File(s.h5, "w") as f:  # a plain ManiSkill trajectory file in its place
        g = f.create_group("traj_0")
        g.create_dataset("actions", data=np.zeros((3, 6), np.float32))
    with pytest.raises(fmt.DatasetError, match="without the PERIA keys"):
        fmt.open_shard(s.h5)


def test_sidecar_without_peria_keys(sample_copy):
    s = fmt.list_shards(sample_copy)[0]
    meta = json.loads(s.json.read_text())
    del meta["peria"]
    s.json.write_text(json.dumps(meta))
    with pytest.raises(fmt.DatasetError, match="without the PERIA keys"):
        fmt.list_shards(sample_copy)
    s.json.write_text("{not json")
    with pytest.raises(fmt.DatasetError, match="not valid JSON"):
        fmt.read_sidecar(s.json)


def test_sidecar_from_another_env(sample_copy):
    a, b = (
        next(s for s in fmt.list_shards(sample_copy) if s.env_id == e)
        for e in (TASK, "PERIA/StackBlocksOfSameColor-v0")
    )
    with pytest.raises(fmt.DatasetError, match="sidecar is for"):
        fmt.open_shard(b.h5, a.meta)
    shutil.copy(a.json, b.json)
    with pytest.raises(fmt.DatasetError, match="wrong place"):
        fmt.list_shards(sample_copy)
    with pytest.raises(fmt.DatasetError, match="sidecar is for"):
        fmt.open_shard(b.h5)
