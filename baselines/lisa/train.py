"""Train LISA end to end from demonstrations: ``python -m baselines.lisa.train --data DIR --out CKPT``.

Only (instruction, observation, action) are used: the skill is latent (no sub-instruction or skill
labels).  Loss = the skill-conditioned actor's pick + place cross-entropies + the codebook's
commitment loss; the codebook itself follows its EMA (LISA).

* **Deterministic**: initialisation from ``--seed``; the batch of step s and its augmentation
  shifts are functions of (seed, s), and torch's generator is re-seeded from (seed, s) before every
  step (dropout, dead-code replacement), so nothing depends on an interruption.
* **Resumable**: every ``--save-every`` steps ``train_state/`` (model incl. codebook buffers,
  optimizer, state.json) is swapped in atomically; rerunning the same command continues.
* **Reports**: tqdm bar, ``train_log.jsonl`` (losses, codebook perplexity and codes used per log
  window; validation on a spread subset of the test split), ``loss_curves.png``, the budget in
  ``config.json``'s ``extras.training``, and ``skills.json`` (each code's nearest sub-task on the
  training split, measured after training: never a training signal).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import torch

from baselines.lisa.analysis import Features, assign_codes, skills_file
from baselines.lisa.data import LISASteps
from baselines.lisa.model import CONFIG_FILE, LISA, LISAConfig, code_stats, load_vision
from peria_agents.components import defaults
from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.transforms import shift_batch
from peria_agents.training import (
    STATE_DIR,
    Trainer,
    add_common_arguments,
    batch_indices,
    budget,
    check_args,
    load_optimizer,
    load_state,
    lr_at,
    plot_losses,
    resolve_device,
    save_optimizer,
    save_state,
    write_json,
    write_log,
)

SETTINGS_KEYS = ("data", "seed", "batch_size", "lr", "warmup", "weight_decay", "shift", "tasks", "limit", "depth", "size",
                 "codes", "vision", "steps_schedule")


def add_train_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    add_common_arguments(p, steps=1200, batch=8)
    p.add_argument("--vision", default=None, help="the frozen shared vision encoder (name or folder) (default: the committed one of --data's domain)")
    p.add_argument("--codes", type=int, default=20, help="codebook size (LISA's num_options: 20)")
    p.add_argument("--lr", type=float, default=3e-4, help="AdamW peak learning rate (the CLIPort actors' budget)")
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--weight-decay", type=float, default=0.01)
    p.add_argument("--shift", type=int, default=4, help="random translation of the actor's image, pixels")
    p.add_argument("--tasks", default=None, help="comma-separated task names (default: all)")
    p.add_argument("--limit", type=int, default=None, help="use only the first N training steps")
    p.add_argument("--init-batch", type=int, default=512, help="steps used for the codebook's k-means initialisation")
    p.add_argument("--val-every-nth", type=int, default=8, help="validate on every n-th test-split step")
    p.add_argument("--val-every", type=int, default=300)
    p.add_argument("--save-every", type=int, default=300)
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--size", choices=("default", "tiny"), default="default", help="tiny: a test-sized network")
    p.add_argument("--no-depth", dest="depth", action="store_false", help="RGB only (datasets collected without depth)")
    return p


def make_config(args: argparse.Namespace, vision_sha: str, pictures: int = 0) -> LISAConfig:
    """``pictures``: the most prompt pictures of one training prompt (0 for text prompts)."""
    if args.size == "tiny":
        return LISAConfig.tiny(args.vision, vision_sha256=vision_sha, codebook_size=args.codes, prompt_pictures=pictures,
                               actor=CLIPortConfig.tiny("language", depth=args.depth).to_dict())
    return LISAConfig(vision=args.vision, vision_sha256=vision_sha, codebook_size=args.codes, prompt_pictures=pictures,
                      actor=CLIPortConfig(variant="language", depth=args.depth).to_dict())


def most_pictures(data: str) -> int:
    """The most pictures one training prompt of ``data`` has (0: text prompts only)."""
    from baselines.lisa.data import episode_prompts

    try:
        found = episode_prompts([d for d in data.split(",") if d], "train")
    except ValueError as exc:
        raise ValueError(f"--data {data}: {exc}") from None
    return max((len(p) for _, p in found.values()), default=0)


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    s = {k: getattr(args, k, None) for k in SETTINGS_KEYS}
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    s["steps_schedule"] = args.steps
    return s


def _shifts(step: int, bs: int, shift: int, seed: int) -> torch.Tensor:
    if shift <= 0:
        return torch.zeros(bs, 2, dtype=torch.long)
    return torch.stack([torch.randint(-shift, shift + 1, (2,), generator=torch.Generator().manual_seed(seed * 7_919 + 1 + p))
                        for p in range(step * bs, step * bs + bs)])


@torch.no_grad()
def validate(model: LISA, ds: LISASteps, feats: Features, bs: int) -> dict[str, float]:
    model.eval()
    sums: dict[str, float] = {}
    codes = []
    for s in range(0, len(ds), bs):
        idx = list(range(s, min(len(ds), s + bs)))
        height = ds.height[idx] if model.actor_cfg.depth else None
        out = model.losses(ds.rgb[idx], height, feats.get(idx), ds.labels[idx])
        codes.append(out.pop("codes"))
        for k, v in out.items():
            sums[k] = sums.get(k, 0.0) + float(v) * len(idx)
    model.train()
    res = {k: v / max(1, len(ds)) for k, v in sums.items()}
    res.update(code_stats(torch.cat(codes).numpy(), model.cfg.codebook_size))
    return res


class _Run:
    def __init__(self, args: argparse.Namespace, device: str):
        self.args, self.device, self.out = args, device, Path(args.out)
        self.state = load_state(self.out, _settings(args))
        vision, sha = load_vision(args.vision)
        if self.state is None:
            self.state = {"settings": _settings(args), "step": 0, "history": [], "wall_seconds": 0.0, "cpu_seconds": 0.0}
            torch.manual_seed(args.seed)
            self.model = LISA(make_config(args, sha, most_pictures(args.data)), vision)
            self.resume = False
        else:
            self.model = LISA.load(self.out / STATE_DIR, vision=vision).train()
            self.resume = True
        cfg = self.model.actor_cfg
        data = [d for d in args.data.split(",") if d]
        tasks = args.tasks.split(",") if args.tasks else None
        t0 = time.perf_counter()
        self.train_ds = LISASteps(data, cfg, "train", tasks, args.limit, progress=not args.quiet)
        if len(self.train_ds) == 0:
            raise ValueError(f"--data {args.data} has no training steps")
        try:
            self.val_ds = LISASteps(data, cfg, "test", tasks, every=args.val_every_nth, progress=not args.quiet)
        except ValueError:
            self.val_ds = None
        self.train_feats = Features(self.model, self.train_ds)
        self.val_feats = Features(self.model, self.val_ds) if self.val_ds is not None and len(self.val_ds) else None
        self.load_seconds = time.perf_counter() - t0
        if not self.resume:
            g = torch.Generator().manual_seed(args.seed + 12_345)
            init = torch.randperm(len(self.train_ds), generator=g)[: args.init_batch].tolist()
            self.model.init_codebook(*self.train_feats.get(init))
        self.params = [p for p in self.model.parameters() if p.requires_grad]
        self.opt = torch.optim.AdamW(self.params, lr=args.lr, weight_decay=args.weight_decay)
        if self.resume:
            load_optimizer(self.opt, self.out / STATE_DIR / "optimizer.safetensors")

    def describe(self) -> str:
        n = sum(p.numel() for p in self.params)
        return (f"LISA ({self.model.cfg.codebook_size} codes) on {self.device}: {n / 1e6:.2f}M trainable parameters, "
                f"{len(self.train_ds)} train steps, {0 if self.val_ds is None else len(self.val_ds)} val steps, loaded in "
                f"{self.load_seconds:.0f} s; {'resuming at step ' + str(self.state['step']) if self.resume else 'from scratch'}")

    def save(self) -> None:
        out, st, cfg = self.out, self.state, self.model.cfg
        cfg.extras["training"] = budget(self.args, st["step"], st["wall_seconds"], st["cpu_seconds"], self.device)
        cfg.extras["training"]["sub_instruction_labels"] = False
        meta = {"step": str(st["step"])}

        def write(folder: Path) -> None:
            self.model.save(folder, metadata=meta)
            save_optimizer(self.opt, folder / "optimizer.safetensors")
            write_json(folder / "state.json", st)

        save_state(out, write)
        codes = assign_codes(self.model, self.train_feats)
        skills = skills_file(codes, self.train_ds, cfg.codebook_size)
        self.model.save(out, skills=skills, metadata=meta)
        write_log(out, st["history"])
        plot_losses(st["history"], out / "loss_curves.png", ("attention", "transport", "perplexity"),
                    f"LISA · {', '.join(Path(d).name for d in self.args.data.split(',') if d)} · seed {self.args.seed}")

    def step(self, step: int) -> dict[str, torch.Tensor]:
        a, ds = self.args, self.train_ds
        torch.manual_seed(a.seed * 1_000_003 + 7 + step)
        for g in self.opt.param_groups:
            g["lr"] = lr_at(step, a)
        idx = batch_indices(step, a.batch_size, len(ds), a.seed)
        rgb, height, _, labels = shift_batch(ds.rgb[idx], ds.height[idx], ds.rgb[idx], ds.labels[idx],
                                             _shifts(step, a.batch_size, a.shift, a.seed))
        out = self.model.losses(rgb, height if self.model.actor_cfg.depth else None, self.train_feats.get(idx), labels)
        self.opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        torch.nn.utils.clip_grad_norm_(self.params, 10.0)
        self.opt.step()
        return out

    def loop(self) -> None:
        from tqdm import tqdm

        a, st = self.args, self.state
        bar = tqdm(total=a.steps, initial=st["step"], desc="train lisa", unit="step", disable=a.quiet)
        t0, c0, w0, cpu0 = time.perf_counter(), time.process_time(), st["wall_seconds"], st["cpu_seconds"]
        acc: dict[str, float] = {}
        codes: list[torch.Tensor] = []
        while st["step"] < a.steps:
            out = self.step(st["step"])
            codes.append(out.pop("codes"))
            for k, v in out.items():
                acc[k] = acc.get(k, 0.0) + float(v.detach())
            st["step"] += 1
            st["wall_seconds"], st["cpu_seconds"] = w0 + time.perf_counter() - t0, cpu0 + time.process_time() - c0
            bar.update(1)
            if st["step"] % a.log_every == 0 or st["step"] == a.steps:
                n = len(codes)
                row = {"kind": "train", "step": st["step"], "lr": lr_at(st["step"] - 1, a), **{k: v / n for k, v in acc.items()},
                       **code_stats(torch.cat(codes).numpy(), self.model.cfg.codebook_size),
                       "wall_seconds": round(st["wall_seconds"], 1), "cpu_seconds": round(st["cpu_seconds"], 1)}
                st["history"].append(row)
                bar.set_postfix(att=f"{row['attention']:.2f}", trans=f"{row['transport']:.2f}", ppl=f"{row['perplexity']:.1f}")
                acc, codes = {}, []
            if self.val_feats is not None and (st["step"] % a.val_every == 0 or st["step"] == a.steps):
                v = validate(self.model, self.val_ds, self.val_feats, a.batch_size)
                st["history"].append({"kind": "val", "step": st["step"], **v})
                bar.write(f"step {st['step']}: val attention {v['attention']:.3f} transport {v['transport']:.3f} pick@1px "
                          f"{v['pick_acc']:.2f} place@1px {v['place_acc']:.2f} codes {v['codes_used']} ppl {v['perplexity']:.2f}")
            if st["step"] % a.save_every == 0 or st["step"] == a.steps:
                self.save()
        bar.close()


def train(args: argparse.Namespace) -> Path:
    """Train (or resume); bad options raise ``ValueError`` before anything is written."""
    defaults.fill(args, vision="vision")
    check_args(args)
    if args.codes < 2:
        raise ValueError(f"--codes must be >= 2, got {args.codes}")
    device = resolve_device(args.device)
    if device != "cpu":
        raise ValueError("the LISA trainer runs on --device cpu only")
    torch.set_num_threads(max(1, args.threads))
    torch.use_deterministic_algorithms(True)
    run = _Run(args, device)
    print(run.describe(), flush=True)
    run.loop()
    if not (run.out / CONFIG_FILE).is_file():
        run.save()
    st = run.state
    print(f"checkpoint: {run.out}  ({st['step']} steps, {st['wall_seconds']:.0f} s wall, {st['cpu_seconds']:.0f} s CPU)")
    return run.out


TRAINER = Trainer(name="lisa", description="LISA: VQ skill selector + skill-conditioned CLIPort actor, from demos only",
                  add_arguments=add_train_arguments, train=train)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m baselines.lisa.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
