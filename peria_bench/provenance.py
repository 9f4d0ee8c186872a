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


def _git(repo: Path, *args: str) -> bytes:
    try:
        return subprocess.run(["git", *args], cwd=repo, capture_output=True, check=False).stdout
    except OSError:
        return b""


def git_state(repo: Path | None = None, exclude: Path | None = None) -> dict[str, Any]:
    """Revision, whether the working tree had uncommitted changes (to tracked files), and if so the
    sha256 of those changes (``git diff HEAD``, binary-safe), so that a result from a dirty tree
    still names the code it ran.  ``exclude`` (a run's own output folder) is left out of both: a
    rerun into a committed results folder rewrites tracked files, and that is not a change of code."""
    repo = REPO if repo is None else repo
    spec: list[str] = []
    if exclude is not None:
        try:
            rel = Path(exclude).resolve().relative_to(Path(repo).resolve()).as_posix()
        except ValueError:
            rel = ""
        if rel and rel != ".":
            spec = ["--", ".", f":(top,exclude){rel}"]
    rev = _git(repo, "rev-parse", "HEAD").decode().strip()
    dirty = bool(_git(repo, "status", "--porcelain", "--untracked-files=no", *spec).strip()) if rev else None
    diff = None
    if dirty:
        diff = hashlib.sha256(_git(repo, "diff", "HEAD", "--binary", "--no-color", "--no-ext-diff", *spec)).hexdigest()
    return {"revision": rev or None, "dirty": dirty, "diff_sha256": diff}


def _episode_files(root: Path) -> list[Path]:
    """Every regular file under ``root`` that can change an episode: code, yaml, word lists, data
    (compiled Python and ``__pycache__`` aside)."""
    return sorted(p for p in root.rglob("*")
                  if p.is_file() and "__pycache__" not in p.relative_to(root).parts and p.suffix != ".pyc")


def env_code_hash(root: Path | None = None) -> str:
    """sha256 over every file of ``peria_envs`` that changes episodes (what defines every task's
    behaviour: its code, ``data/splits.yaml`` with the levels, the word lists)."""
    if root is None:
        import peria_envs

        root = Path(peria_envs.__file__).parent
    h = hashlib.sha256()
    for f in _episode_files(root):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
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


def collect(config: dict[str, Any], agent_info: dict[str, Any] | None = None, out: Path | None = None) -> dict[str, Any]:
    """The provenance block of ``results.json``; the run's own folder ``out`` does not make the tree dirty."""
    import peria_envs

    git = git_state(exclude=out)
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
        "git_revision": git["revision"],
        "git_dirty": git["dirty"],
        "git_diff_sha256": git["diff_sha256"],
        "packages": package_versions(),
        "machine": machine(),
        "command": config.get("command"),
    }
