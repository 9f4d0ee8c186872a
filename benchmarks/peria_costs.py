"""What one PERIA plan step costs on CPU: seconds (sub-instruction + subgoal image), memory, size.

    .venv/bin/python benchmarks/peria_costs.py --checkpoint peria/blocks_bowls --data runs/data/blocks_bowls
    .venv/bin/python benchmarks/peria_costs.py --tiny            # tiny random components, for the test tier

A plan step is ``PERIA.plan``: greedy generation of the next sub-instruction from the keyframe,
the instruction and the history, the K ``[IMG]`` forward, the output projector and the editor's
DDIM sampling with two-way CFG.  Reported: the median and max seconds per step and its two parts
(reason = text, imagine = [IMG] + editor), the CPU seconds of a step (wall time on a shared
machine is CPU time times the contention), the process's peak resident memory after loading and
after planning, parameter counts and the checkpoint's size.  Keyframes are the test split's
(``--data``) or blank frames.  Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def tiny_checkpoint(folder: Path) -> Path:
    import torch

    from peria_agents.components.image_editor import EditorConfig, ImageEditor
    from peria_agents.components.language_model import LanguageModel
    from peria_agents.components.text_tokenizer import TextTokenizer
    from peria_agents.components.vision import VisionConfig, VisionEncoder
    from peria_agents.peria.model import PERIA, PERIAConfig, tiny_lm_config

    tok = TextTokenizer.load(Path(__file__).resolve().parents[1] / "checkpoints/components/blocks_bowls/tokenizer")
    torch.manual_seed(0)
    LanguageModel(tiny_lm_config(len(tok)), tok).save(folder / "lm")
    VisionEncoder(VisionConfig.tiny(len(tok)), tok).save(folder / "vision")
    ImageEditor(EditorConfig.tiny(len(tok)), tok).save(folder / "editor")
    cfg = PERIAConfig(vision=str(folder / "vision"), editor=str(folder / "editor"), out_dim=32, out_layers=1, out_heads=2)
    PERIA.build(cfg, folder / "lm").save(folder / "peria")
    return folder / "peria"


def keyframes(data: str | None, n: int):
    import numpy as np

    if data is None:
        return [("Put the blocks in the bowls with matching colors.", [], np.full((96, 128, 3), 200, np.uint8))] * n
    from peria_agents.components import corpora

    out = []
    for ep in corpora.episodes(data, "test", frames=True):
        for t in range(len(ep.subinstructions)):
            out.append((ep.instruction, list(ep.subinstructions[:t]), ep.frames["top_rgb"][t]))
            if len(out) >= n:
                return out
    return out


def measure(model, cases) -> dict[str, float]:
    import torch

    tok = model.tokenizer
    total, reason, cpu = [], [], []
    for i, (ins, prev, img) in enumerate(cases):
        t0 = time.perf_counter()
        with torch.no_grad():
            x = torch.as_tensor(img).permute(2, 0, 1)[None]
            ids = model.plan_prompt(ins, prev)
            model.generate(ids, model.visual(x), [tok.sep_id, tok.done_id, tok.eos_id, *model.img_ids[:1]],
                           model.cfg.max_new_tokens)
        reason.append(time.perf_counter() - t0)
        t0, c0 = time.perf_counter(), time.process_time()
        model.plan(img, ins, prev, seed=i)
        total.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    imagine = [t - r for t, r in zip(total, reason)]
    return {"plan_step_seconds_median": statistics.median(total), "plan_step_seconds_max": max(total),
            "plan_step_cpu_seconds_median": statistics.median(cpu),
            "reason_seconds_median": statistics.median(reason), "imagine_seconds_median": statistics.median(imagine)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default="peria/blocks_bowls", help="a PERIA checkpoint (name or folder)")
    ap.add_argument("--data", default=None, help="a dataset folder: plan from its test-split keyframes")
    ap.add_argument("--steps", type=int, default=10, help="plan steps timed (after one warm-up step)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--tiny", action="store_true", help="tiny random components (a smoke run; numbers mean nothing)")
    a = ap.parse_args(argv)
    import torch

    from peria_agents import checkpoints
    from peria_agents.peria.model import PERIA

    torch.set_num_threads(a.threads)
    base_mb = peak_mb()
    with tempfile.TemporaryDirectory() as tmp:
        folder = tiny_checkpoint(Path(tmp)) if a.tiny else checkpoints.resolve(a.checkpoint)
        t0 = time.perf_counter()
        model = PERIA.load(folder).eval()
        load_s = time.perf_counter() - t0
        loaded_mb = peak_mb()
        cases = keyframes(a.data, a.steps + 1)
        model.plan(cases[0][2], cases[0][0], cases[0][1])  # warm-up
        res = measure(model, cases[1:])
        size = sum(p.stat().st_size for p in Path(folder).glob("*") if p.is_file())
    params = {k: sum(p.numel() for p in m.parameters()) for k, m in model.named_children()}
    params["vision (frozen, referenced)"] = sum(p.numel() for p in model.vision.parameters())
    if model.editor is not None:
        params["editor (frozen, referenced)"] = sum(p.numel() for p in model.editor.parameters())
    import os

    out = {"checkpoint": str(a.checkpoint if not a.tiny else "tiny"), "threads": a.threads, "steps": len(cases) - 1,
           "load_average_1min": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
           "img_tokens": model.cfg.img_tokens, "edit_steps": model.cfg.edit_steps, "load_seconds": round(load_s, 2),
           **{k: round(v, 3) for k, v in res.items()}, "peak_rss_mb_before_load": round(base_mb),
           "peak_rss_mb_loaded": round(loaded_mb), "peak_rss_mb_after_planning": round(peak_mb()),
           "checkpoint_mb": round(size / 2**20, 2), "parameters": params, "torch": torch.__version__}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
