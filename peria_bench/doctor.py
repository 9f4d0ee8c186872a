"""``peria-bench doctor``: which Vulkan driver and render device are in use, and does a frame render."""

from __future__ import annotations

import os

HELP = (
    "No Vulkan device SAPIEN can render with.\n"
    "  On Debian 12: add bookworm-backports and `apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1`\n"
    "  (Debian's own Mesa 22.3 lavapipe is refused by SAPIEN); on Ubuntu >= 22.04: `apt-get install mesa-vulkan-drivers`.\n"
    "  With an NVIDIA GPU: install the driver's Vulkan ICD (libnvidia-gl-<version>).\n"
    "  Or just run `bash scripts/setup.sh`, which does this for you."
)


def main() -> int:
    from peria_envs import vulkan

    decision = vulkan.configure()
    print(f"vulkan ICD     : {os.environ.get('VK_ICD_FILENAMES', '(loader default)')} [{decision}]")
    try:
        import sapien

        summary = sapien.render.get_device_summary().strip().splitlines()
        device = next((line.split(":", 1)[1].strip() for line in summary if line.startswith("GPU")), None)
        print(f"render device  : {device or 'none'}")
        if device is None:
            raise RuntimeError("no device")
        import gymnasium as gym

        import peria_envs  # noqa: F401

        env = gym.make("PERIA/StackAllBlocks-v0")
        obs, _ = env.reset(seed=0)
        img = obs["top_rgb"]
        env.close()
        if img.std() == 0:
            raise RuntimeError("rendered an empty image")
        print(f"test render    : ok, top-down image {img.shape[1]}x{img.shape[0]}")
        print("simulation     : physx_cpu")
    except Exception as exc:  # pragma: no cover - depends on the machine
        print(f"test render    : FAILED ({type(exc).__name__}: {exc})")
        print(HELP)
        return 1
    return 0
