"""Why an image editor samples well or badly: ``python -m peria_agents.components.editor_diagnostics CKPT --data DIR``.

On ``--n`` random test-split edits (fixed seed) it prints, beside copy-the-input:

* the **one-step estimate** of the edit (``pred_image`` of :meth:`ImageEditor.loss`) at several
  noise levels ``t``, with both conditions kept: how well the network knows the answer at each
  noise level, independent of the sampler;
* **DDIM samples** for a list of (text scale, image scale, steps) settings.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from peria_agents import checkpoints
from peria_agents.components import corpora, metrics
from peria_agents.components.image_editor import ImageEditor

TIMESTEPS = (10, 100, 300, 600, 900, 999)
SETTINGS = ((1.0, 1.0, 20), (2.5, 1.5, 20), (5.0, 1.5, 20))


def _sample(data: str, n: int, seed: int) -> tuple[torch.Tensor, list[str], torch.Tensor]:
    before, after, texts = corpora.edits(data, "test", (128, 96))
    sel = torch.randperm(len(texts), generator=torch.Generator().manual_seed(seed))[:n].tolist()
    return before[sel], [texts[i] for i in sel], after[sel]


def diagnose(editor: ImageEditor, before: torch.Tensor, texts: list[str], after: torch.Tensor,
             timesteps=TIMESTEPS, settings=SETTINGS) -> dict:
    n = len(texts)
    gt = (editor.images(after).cpu() + 1) / 2
    copy = (editor.images(before).cpu() + 1) / 2
    out: dict = {"n": n, "copy": {"ssim": float(metrics.ssim(copy, gt).mean()), "psnr": float(metrics.psnr(copy, gt).mean())},
                 "one_step": {}, "ddim": []}
    with torch.no_grad():
        for t in timesteps:
            d = editor.draws(n, torch.Generator().manual_seed(1))
            d["t"] = torch.full((n,), int(t))
            d["keep_text"][:], d["keep_image"][:] = True, True
            r = editor.loss(before, texts, after, draws=d)
            img = r["pred_image"].cpu()
            out["one_step"][str(t)] = {"loss": float(r["loss"]), "ssim": float(metrics.ssim(img, gt).mean()),
                                       "psnr": float(metrics.psnr(img, gt).mean())}
    for s_t, s_i, steps in settings:
        t0 = time.perf_counter()
        img = editor.edit(before, texts, steps=steps, text_scale=s_t, image_scale=s_i, seed=0)
        out["ddim"].append({"text_scale": s_t, "image_scale": s_i, "steps": steps, "ssim": float(metrics.ssim(img, gt).mean()),
                            "psnr": float(metrics.psnr(img, gt).mean()), "seconds_per_sample": (time.perf_counter() - t0) / n})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m peria_agents.components.editor_diagnostics", description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", help="an image-editor checkpoint (folder or name)")
    p.add_argument("--data", required=True, help="a dataset folder with a test split")
    p.add_argument("--n", type=int, default=16, help="test edits")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-sampling", action="store_true", help="only the one-step estimates")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    editor = ImageEditor.load(checkpoints.resolve(args.checkpoint)).eval()
    b, t, a = _sample(args.data, args.n, args.seed)
    print(json.dumps(diagnose(editor, b, t, a, settings=() if args.no_sampling else SETTINGS), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
