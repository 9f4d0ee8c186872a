"""Parameter counts and CPU seconds of the shared components' default configs.

``python benchmarks/component_costs.py [--threads N] [--data DIR]`` prints JSON: parameters per
component, seconds per training step at each trainer's default batch (forward + backward, no
optimizer), seconds per DDIM sample (20 steps, two-way CFG: 60 UNet evaluations) and per greedy
next step of the LM.  Synthetic inputs at the real shapes (128x96 keyframes, 128-token documents);
the tokenizer is trained on ``--data``'s training text (default: the test sample), whose
sub-instructions and scene captions are the texts (half and half).
"""

from __future__ import annotations

import argparse
import json
import time

import torch


def timed(f, reps: int = 3) -> float:
    f()
    t = time.perf_counter()
    for _ in range(reps):
        f()
    return round((time.perf_counter() - t) / reps, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--data", default="tests/data/sample")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from peria_agents.components import corpora
    from peria_agents.components.image_editor import EditorConfig, ImageEditor
    from peria_agents.components.language_model import LanguageModel, LMConfig
    from peria_agents.components.text_tokenizer import TextTokenizer
    from peria_agents.components.vision import VisionConfig, VisionEncoder
    from peria_agents.training import processor

    tok = TextTokenizer.train(corpora.all_text(a.data, "train"), vocab_size=1000)
    torch.manual_seed(0)
    v = VisionEncoder(VisionConfig(vocab_size=len(tok)), tok)
    lm = LanguageModel(LMConfig(vocab_size=len(tok)), tok)
    ed = ImageEditor(EditorConfig(vocab_size=len(tok)), tok)
    n = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    imgs = torch.randint(0, 255, (64, 3, 96, 128), dtype=torch.uint8)
    subs = [s for _, steps in corpora.plans(a.data, "train") for s in steps]
    caps = [d for d in corpora.documents(a.data, "train", 0) if d.startswith("There ")]
    texts = [subs[i % len(subs)] for i in range(32)] + [caps[i % len(caps)] for i in range(32)]  # real lengths
    docs = [list(range(3, 131))] * 32
    out = {"threads": a.threads, "processor": processor(), "torch": torch.__version__, "vocab": len(tok),
           "parameters": {"vision-encoder": n(v), "language-model": n(lm), "image-editor": n(ed), "image-editor unet": n(ed.unet)}}
    out["vision_step_seconds_batch64"] = timed(lambda: v.contrastive_loss(imgs, texts)["loss"].backward())
    out["lm_step_seconds_batch32x128"] = timed(lambda: lm.loss(*lm.encode_docs(docs))["loss"].backward())
    out["editor_step_seconds_batch16"] = timed(
        lambda: ed.loss(imgs[:16], texts[:16], imgs[:16], torch.Generator().manual_seed(0))["loss"].backward())
    with torch.no_grad():
        out["editor_ddim20_cfg_seconds_per_sample_batch1"] = timed(lambda: ed.edit(imgs[:1], texts[:1], steps=20), reps=2)
        out["editor_ddim20_cfg_seconds_per_sample_batch16"] = round(timed(lambda: ed.edit(imgs[:16], texts[:16], steps=20), 1) / 16, 3)
        out["lm_next_step_seconds"] = timed(lambda: lm.next_step("Put the blocks in the bowls with matching colors.",
                                                                 ["pick up the gray block and place it in the gray bowl"]))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
