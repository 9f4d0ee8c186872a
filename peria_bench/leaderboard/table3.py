"""Table 3: fidelity of vision planning (SSIM / PSNR of subgoal images), and Fig. 5a: consistency."""

from __future__ import annotations

from peria_bench.leaderboard import paper
from peria_bench.leaderboard.common import Board, header
from peria_bench.leaderboard.plans import avg, encoder_versions, plan_groups
from peria_bench.leaderboard.table2 import body

FILE = "table3_vision.md"
HEAD = ["agent · domain", "SSIM ↑", "PSNR ↑", "Fréchet (encoder) ↓", "consistency ↑", "image-text cosine ↑", "steps"]


def rows(b: Board) -> list[tuple[list[str], bool]]:
    """(row, whether the run saw ground truth) per agent and domain with subgoal images."""
    out = []
    for name, plans, apart in plan_groups(b):
        if any("subgoal_ssim" in p for p in plans):
            out.append(([name, avg(plans, "subgoal_ssim"), avg(plans, "subgoal_psnr").replace(".000", ".0"),
                         avg(plans, "encoder_frechet"), avg(plans, "consistency"), avg(plans, "image_text_cosine"),
                         str(sum(p.get("image_steps", 0) for p in plans))], apart))
    return out


def render(b: Board, cmd: str) -> str:
    return (
        header(cmd, "Table 3: fidelity of vision planning, and language-image consistency (Fig. 5a)",
               "For agents whose plans include subgoal images: **SSIM** and **PSNR** (dB) of each subgoal image "
               "against the ground-truth keyframe (the oracle's next step executed from the agent's state in a "
               "replayed copy of the episode).  These are *substitutes* for the paper's FID, which needs Inception "
               "weights not available offline.  **Consistency**: paired-retrieval agreement, a substitute for "
               "CLIP image-text similarity: the fraction of steps whose sub-instruction and subgoal image pick the "
               "same ground-truth step of the episode (TF-IDF for text, SSIM for images).  Learned counterparts, "
               "with the domain's frozen vision encoder (`components/<domain>/vision`; "
               f"{encoder_versions(b)}): **Fréchet (encoder)**, the Fréchet distance between Gaussians fitted "
               "to the encoder's pooled features of a task's subgoal images and of their ground-truth keyframes, "
               "averaged over tasks (not FID: it compares only under one encoder checkpoint); **image-text "
               "cosine**, of each subgoal image and its own sub-instruction in the encoder's joint space (Fig. 5a). "
               "`-`: no committed encoder for the domain, or a run made before these were recorded.")
        + body(b, rows(b), HEAD, "subgoal images", "No results with subgoal images yet.\n")
        + paper.table3_section(b)
    )
