"""Train PPO (stable-baselines3) on one Blocks&Bowls task with the pick-place primitive, then
evaluate the saved model through the harness, exactly as ``peria-bench run --agent sb3`` does.

    .venv/bin/python examples/train_ppo.py --task PutBlockInMatchingBowl --timesteps 512 --out runs/ppo

This is a smoke-scale budget (a few hundred primitive steps, minutes on a CPU): expect a success
rate near 0.  It shows the plumbing (env -> SB3 -> checkpoint -> SB3Agent -> harness, with the
checkpoint's sha256 in the results), not a strong baseline.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="PutBlockInMatchingBowl")
    p.add_argument("--timesteps", type=int, default=512, help="primitive steps of PPO training")
    p.add_argument("--episodes", type=int, default=10, help="evaluation episodes per seed")
    p.add_argument("--seeds", default="0", help="evaluation run seeds, comma-separated")
    p.add_argument("--level", default="L1", help="evaluation level (training always uses level train)")
    p.add_argument("--out", default="runs/ppo")
    p.add_argument("--seed", type=int, default=0, help="training seed")
    args = p.parse_args(argv)

    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor

    import peria_envs  # noqa: F401  (registers the envs)
    from peria_agents.sb3 import NormalizedPrimitive
    from peria_bench import agents, harness

    torch.set_num_threads(1)
    env_id = f"PERIA/{args.task}-v0"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    class SeededResets(gym.Wrapper):
        """Training resets draw layouts from the training seed range (below the L1 offset)."""

        def __init__(self, env, seed: int):
            super().__init__(env)
            self.next_seed = seed * 100_000

        def reset(self, **kwargs):
            kwargs["seed"] = self.next_seed
            self.next_seed += 1
            return self.env.reset(**kwargs)

    env = Monitor(SeededResets(NormalizedPrimitive(gym.make(env_id), keys=("top_rgb",)), args.seed))
    model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=4, learning_rate=3e-4,
                seed=args.seed, device="cpu", verbose=1)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - t0
    ckpt = out / "ppo_model.zip"
    model.save(ckpt)
    env.close()
    print(f"trained {args.timesteps} primitive steps in {train_s:.0f} s; saved {ckpt}")

    seeds = [int(s) for s in args.seeds.split(",")]
    ref = agents.AgentRef("sb3", str(ckpt))
    summary, _ = harness.evaluate(ref.build(), [env_id], args.episodes, seeds, out / "eval",
                                  env_kwargs={"level": args.level}, progress=False,
                                  command=f"examples/train_ppo.py {' '.join(argv or [])}".strip())
    s = summary[env_id]
    lo, hi = s["success_ci95"]
    print(f"{env_id} level {args.level}: success {100 * s['success_rate']:.1f}% "
          f"(95% CI {100 * lo:.0f}-{100 * hi:.0f}%), progress {100 * s['mean_progress']:.1f}%, "
          f"{s['episodes']} episodes; results in {out / 'eval' / 'results.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
