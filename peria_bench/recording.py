"""What an episode leaves behind for people: keyframe strips (``--save-images``) and mp4 videos (``--video``).

The video shows, per primitive step, the front view with the arm, the plan the step followed
(sub-instruction text; the subgoal image next to the keyframe the step really reached), and the
ground-truth sub-instruction, so planning errors and acting errors can be seen apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


class ImageRecorder:
    """Keeps the top-down keyframes and front views of one episode and writes labelled strips."""

    def __init__(self):
        self.tops: list[np.ndarray] = []
        self.fronts: list[np.ndarray] = []
        self.labels: list[str] = []

    def frame(self, base, obs, label: str | None) -> None:
        self.tops.append(np.asarray(obs["top_rgb"]))
        self.fronts.append(base.render_front())
        self.labels.append(label or "start")

    def save(self, out_dir: Path, stem: str) -> list[Path]:
        import cv2

        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        for kind, frames, scale in (("top", self.tops, 3), ("front", self.fronts, 1)):
            tiles = []
            for i, f in enumerate(frames):
                tile = cv2.resize(f, (f.shape[1] * scale, f.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
                tile = np.ascontiguousarray(tile)
                cv2.putText(tile, f"{i}", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
                tiles.append(tile)
            strip = np.concatenate(tiles, axis=1)
            path = out_dir / f"{stem}_{kind}.png"
            cv2.imwrite(str(path), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
            paths.append(path)
        (out_dir / f"{stem}_steps.txt").write_text("\n".join(f"{i}: {t}" for i, t in enumerate(self.labels)) + "\n")
        return paths


FRONT_W, FRONT_H = 512, 384
PANEL_W = 512
TEXT_H = 112


def _wrap(text: str, width: int) -> list[str]:
    words, lines, cur = text.split(), [], ""
    for w in words:
        if len(cur) + len(w) + 1 > width and cur:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}".strip()
    if cur:
        lines.append(cur)
    return lines or [""]


def _fit(img: np.ndarray | None, w: int, h: int) -> np.ndarray:
    import cv2

    if img is None:
        tile = np.full((h, w, 3), 235, np.uint8)
        cv2.putText(tile, "no subgoal image", (12, h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (90, 90, 90), 1, cv2.LINE_AA)
        return tile
    img = np.asarray(img)[..., :3]
    if img.dtype != np.uint8:
        img = np.clip(img * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    return cv2.resize(np.ascontiguousarray(img), (w, h), interpolation=cv2.INTER_NEAREST)


class EpisodeVideo:
    """Collects one composed frame per step and writes ``<stem>.mp4`` (imageio-ffmpeg, 1 frame/s)."""

    def __init__(self, instruction: str, prompt=None):
        self.instruction = instruction
        self.frames: list[np.ndarray] = []
        #: a multimodal prompt is drawn (text and images) in a strip above every frame
        self.prompt_strip = None
        if prompt is not None and getattr(prompt, "assets", None):
            strip = prompt.render(view="top", height=72, width=FRONT_W + PANEL_W)
            pad = -strip.shape[0] % 16  # the video encoder wants heights in multiples of 16
            self.prompt_strip = np.pad(strip, ((0, pad), (0, 0), (0, 0)), constant_values=255)

    def frame(self, base, obs, step: int, plan_text: str | None, plan_image, gt_text: str | None, source: str) -> None:
        import cv2

        front = _fit(base.render_front(), FRONT_W, FRONT_H)
        half = PANEL_W // 2
        th = int(round(half * obs["top_rgb"].shape[0] / obs["top_rgb"].shape[1]))
        panel = np.full((FRONT_H, PANEL_W, 3), 255, np.uint8)
        panel[24 : 24 + th, :half] = _fit(plan_image, half, th)
        panel[24 : 24 + th, half:] = _fit(obs["top_rgb"], half, th)
        font = cv2.FONT_HERSHEY_SIMPLEX
        cv2.putText(panel, f"subgoal ({source})", (6, 17), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(panel, "keyframe reached", (half + 6, 17), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        y = 24 + th + 22
        for label, text in (("plan", plan_text), ("ground truth", gt_text)):
            for i, line in enumerate(_wrap(f"{label}: {text or '-'}", 62)[:3]):
                cv2.putText(panel, line, (6, y + 18 * i), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
            y += 60
        band = np.full((TEXT_H, FRONT_W + PANEL_W, 3), 30, np.uint8)
        cv2.putText(band, f"step {step}", (8, 26), font, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
        for i, line in enumerate(_wrap(self.instruction, 90)[:3]):
            cv2.putText(band, line, (8, 56 + 22 * i), font, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        parts = [np.concatenate([front, panel], axis=1), band]
        if self.prompt_strip is not None:
            parts.insert(0, self.prompt_strip)
        self.frames.append(np.concatenate(parts, axis=0))

    def save(self, path: Path, outcome: str) -> Path:
        import cv2
        import imageio.v2 as imageio

        if self.frames:
            last = self.frames[-1].copy()
            color = (40, 170, 40) if outcome == "success" else (200, 40, 40)
            top = 0 if self.prompt_strip is None else self.prompt_strip.shape[0]
            cv2.putText(last, outcome.upper(), (FRONT_W + PANEL_W - 190, top + FRONT_H + 34), cv2.FONT_HERSHEY_SIMPLEX, 1.0, color, 2)
            self.frames.append(last)
        path.parent.mkdir(parents=True, exist_ok=True)
        with imageio.get_writer(str(path), fps=1, codec="libx264", macro_block_size=16, quality=7) as w:
            for f in self.frames:
                w.append_data(f)
        return path
