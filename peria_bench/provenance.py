"""Where a result came from: agent and checkpoint hash, env code and versions, seeds, code revision,
package versions and machine, so that a number in a leaderboard can be traced and reproduced."""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

PACKAGES = ("peria-bench", "mani-skill", "sapien", "gymnasium", "torch", "numpy", "stable-baselines3", "ray")
REPO = Path(__file__).resolve().parent.parent


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for n in names:
        try:
            out[n] = version(n)
        except PackageNotFoundError:
            out[n] = None
    return out


def git_state(repo: Path = REPO) -> dict[str, Any]:
    """Revision and whether the working tree had uncommitted changes (to tracked files)."""

    def run(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=False).stdout.strip()
        except OSError:
            return ""

    rev = run("rev-parse", "HEAD")
    dirty = bool(run("status", "--porcelain", "--untracked-files=no")) if rev else None
    return {"revision": rev or None, "dirty": dirty}


def env_code_hash() -> str:
    """sha256 over the source and data files of ``peria_envs`` (what defines every task's behaviour)."""
    import peria_envs

    root = Path(peria_envs.__file__).parent
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".json", ".txt")):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        mem = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError, AttributeError):
        pass
    icd = os.environ.get("VK_ICD_FILENAMES")
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "memory_gib": mem,
        "vulkan_icd": Path(icd).name if icd else None,
    }


def collect(config: dict[str, Any], agent_info: dict[str, Any] | None = None) -> dict[str, Any]:
    """The provenance block of ``results.json``."""
    import peria_envs

    return {
        "agent": (agent_info or {}).get("name", config.get("agent")),
        "agent_target": config.get("agent_target"),
        "agent_spec": (agent_info or {}).get("spec"),
        "checkpoint": config.get("checkpoint"),
        "checkpoint_sha256": config.get("checkpoint_sha256"),
        "seed": config["seeds"][0],
        "seeds": config["seeds"],
        "envs": {
            "peria_envs_version": peria_envs.__version__,
            "env_code_sha256": env_code_hash(),
            "env_ids": config.get("env_ids"),
        },
        "git_revision": git_state()["revision"],
        "git_dirty": git_state()["dirty"],
        "packages": package_versions(),
        "machine": machine(),
        "command": config.get("command"),
    }
