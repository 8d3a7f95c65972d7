"""Which machine and software produced a figure: one place for the labels benchmarks and reports write.

Figures are only comparable on the same machine, so every benchmark JSON and the reproduction's
`results.json` name the processor (and the GPU when one was used) and the library versions.
"""

from __future__ import annotations

import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path


def machine_label(device: str = "cpu") -> str:
    """`"x86_64 <processor>"`, plus the GPU's name when `device` is a CUDA device."""
    label = f"{platform.machine()} {platform.processor() or ''}".strip()
    if device.startswith("cuda"):
        import torch

        label += f", {torch.cuda.get_device_name()}"
    return label


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _git_commit(folder: Path) -> str | None:
    """The checkout's commit (with `+dirty` when it has uncommitted changes), or None outside a git checkout."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=folder,
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


def describe_machine(device: str = "cpu") -> dict:
    """Processor, core count, OS, Python and the versions of torch / lerobot / the simulator / this plugin.

    The simulator's versions are part of it because another mujoco changes the same seeded episodes.
    """
    return {
        "machine": machine_label(device),
        "cpu_cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "torch": _version("torch"),
        "lerobot": _version("lerobot"),
        "mujoco": _version("mujoco"),
        "hf_libero": _version("hf-libero"),
        "lerobot_policy_jiti": _version("lerobot_policy_jiti"),
        "git_commit": _git_commit(Path(__file__).resolve().parent),
    }
