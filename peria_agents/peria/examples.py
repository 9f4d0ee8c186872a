"""Example plans of a trained PERIA beside the ground truth, drawn from test-split episodes.

    python -m peria_agents.peria.examples --checkpoint peria/blocks_bowls --data runs/data/blocks_bowls \
        --episodes 3 --out leaderboards/peria/examples.png

For each step of an episode: the current keyframe (the dataset's), PERIA's subgoal image and the
ground-truth next keyframe, with the generated sub-instruction above the ground-truth one.  The
history PERIA sees is its own earlier sub-instructions (as in the closed loop); the keyframes are
the demonstration's (offline, no actor).  Also writes the texts as JSON beside the PNG.
"""

from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path

import numpy as np


def collect(model, data: str, episodes: int, stride: int = 1) -> list[dict]:
    from peria_agents.components import corpora, prompt_images
    from peria_agents.peria.data import IMAGE_SIZE

    eps = corpora.episodes(data, "test", frames=True)
    picked = eps[::max(1, stride)][:episodes]
    out = []
    for ep in picked:
        frames, history = ep.frames["top_rgb"], []
        prompt = prompt_images.episode_prompt(ep)
        pictures = prompt_images.images(prompt, IMAGE_SIZE)
        words = prompt_images.template(prompt if len(pictures) else None, ep.instruction)
        for t, gold in enumerate(ep.subinstructions):
            text, img = model.plan(frames[t], words, history, seed=t, assets=pictures)
            history.append(text)
            out.append({"instruction": ep.instruction, "env_id": ep.env_id, "step": t, "generated": text, "gold": gold,
                        "current": frames[t], "subgoal": img, "next": frames[t + 1]})
    return out


def draw(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 3, figsize=(9, 2.6 * len(rows)), squeeze=False)
    for r, row in zip(axes, rows):
        imgs = [row["current"], row["subgoal"] if row["subgoal"] is not None else np.zeros_like(row["current"]), row["next"]]
        for ax, im, title in zip(r, imgs, ("current keyframe", "PERIA subgoal", "ground-truth next")):
            ax.imshow(im, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(title, fontsize=7)
        mark = "=" if row["generated"].strip() == row["gold"].strip() else "x"
        head = f"{row['instruction']} (step {row['step'] + 1})"
        r[0].set_ylabel("\n".join(textwrap.wrap(head, 28)), fontsize=6)
        r[1].set_xlabel("\n".join(textwrap.wrap(f"[{mark}] gen: {row['generated']}", 48)) + "\n"
                        + "\n".join(textwrap.wrap(f"gold: {row['gold']}", 48)), fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m peria_agents.peria.examples", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default="peria/blocks_bowls")
    ap.add_argument("--data", required=True)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--stride", type=int, default=40, help="take every N-th test episode (spreads them over the tasks)")
    ap.add_argument("--out", required=True, help="PNG path (the texts go to the same name .json)")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    import torch

    from peria_agents import checkpoints
    from peria_agents.peria.model import PERIA

    torch.set_num_threads(a.threads)
    model = PERIA.load(checkpoints.resolve(a.checkpoint)).eval()
    rows = collect(model, a.data, a.episodes, a.stride)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    draw(rows, out)
    texts = [{k: v for k, v in r.items() if k in ("instruction", "env_id", "step", "generated", "gold")} for r in rows]
    out.with_suffix(".json").write_text(json.dumps(texts, indent=1))
    hits = sum(r["generated"].strip() == r["gold"].strip() for r in rows)
    print(f"{len(rows)} steps of {a.episodes} episodes, {hits} generated sub-instructions equal the ground truth -> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
