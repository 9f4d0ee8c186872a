"""Pick a Vulkan driver SAPIEN can render with, before SAPIEN picks a wrong one.

SAPIEN points ``VK_ICD_FILENAMES`` at its bundled NVIDIA ICD whenever the variable is unset, which
fails on machines without an NVIDIA driver.  On such machines we point it at Mesa's lavapipe (the
CPU Vulkan driver) instead.  A value the user set is never overridden.
"""

from __future__ import annotations

import glob
import os
from collections.abc import MutableMapping

ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
LAVAPIPE_NAMES = ("lvp_icd.json", "lvp_icd.x86_64.json", "lvp_icd.aarch64.json")
NVIDIA_DEVICE_FILES = ("/dev/nvidiactl", "/dev/nvidia0")

#: Set to the decision taken by :func:`configure` ("user", "nvidia", "lavapipe" or "none").
DECISION: str | None = None
_CHOSEN: str | None = None


def find_icd(names: tuple[str, ...], dirs: tuple[str, ...] = ICD_DIRS) -> str | None:
    for d in dirs:
        for name in names:
            path = os.path.join(d, name)
            if os.path.isfile(path):
                return path
    return None


def nvidia_driver_present() -> bool:
    """An NVIDIA ICD file and the kernel device both exist (a GPU driver that can render)."""
    has_icd = any(glob.glob(os.path.join(d, "nvidia*.json")) for d in ICD_DIRS)
    return has_icd and any(os.path.exists(p) for p in NVIDIA_DEVICE_FILES)


def _set_by_sapien(value: str) -> bool:
    return "sapien" in value and value.endswith("nvidia_icd.json")


def configure(environ: MutableMapping[str, str] | None = None) -> str:
    """Choose the Vulkan ICD; returns the decision. Idempotent; safe to call before or after sapien."""
    global DECISION, _CHOSEN
    env = os.environ if environ is None else environ
    current = env.get("VK_ICD_FILENAMES") or env.get("VK_DRIVER_FILES")
    if environ is None and DECISION is not None and current == _CHOSEN:
        return DECISION  # already configured by us in this process
    if current and not _set_by_sapien(current):
        decision = "user"
    elif nvidia_driver_present():
        decision = "nvidia"
    else:
        lvp = find_icd(LAVAPIPE_NAMES)
        if lvp is None:
            decision = "none"
        else:
            env["VK_ICD_FILENAMES"] = lvp
            decision = "lavapipe"
    if environ is None:
        DECISION = decision
        _CHOSEN = env.get("VK_ICD_FILENAMES") or env.get("VK_DRIVER_FILES")
    return decision
