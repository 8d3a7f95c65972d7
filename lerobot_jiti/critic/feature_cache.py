"""A disk cache of frozen base-policy features (and base candidates) for every frame of a dataset.

Training the critic needs the frozen base's features of s_t and s_{t+K} at every step; computing them means
a full VLM prefix pass per frame, the dominant cost of a step. The cache computes them once, in dataset order,
and training looks them up by the frame's global `index`.

Layout, in `feature_cache_dir` or by default in this user's cache, never beside the dataset (a Hub dataset sits
in the Hugging Face cache, a committed one inside a repository):

    ~/.cache/lerobot-jiti/features/<dataset folder>-<hash of its path>/<name>.safetensors   features (T, F)
                                                                       [, candidates (T, M, K, D)]
    ~/.cache/lerobot-jiti/features/<dataset folder>-<hash of its path>/<name>.json          what it was built
                                                                       from (fingerprint, base, dataset, shapes)

(`LEROBOT_JITI_CACHE`, else `XDG_CACHE_HOME`/lerobot-jiti, replaces `~/.cache/lerobot-jiti`.)

`<name>` says which base and settings it is for; the fingerprint inside hashes the base's files and the
dataset's data/metadata files, so a cache whose base or dataset changed since is stale: it is reported and
rebuilt, never read. Building takes an exclusive file lock, so several training processes (accelerate) build
it once and the others wait and read it. Files are written to a temporary name and renamed (atomic).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from safetensors.torch import load_file, save_file
from torch import Tensor

from lerobot_jiti.atomic import atomic_write, atomic_write_text
from lerobot_jiti.user_dirs import cache_home, per_dataset_name

logger = logging.getLogger(__name__)

CACHE_FORMAT_VERSION = 1
# Dataset files whose content identifies the data (videos are identified by name and size: hashing them is slow).
_HASHED_DATASET_DIRS = ("meta", "data")


@dataclass
class CachedFeatures:
    """Features (T, F) and optional base candidates (T, M, K, D), indexed by the dataset's global frame index."""

    features: Tensor
    candidates: Tensor | None
    fingerprint: str


def default_cache_dir(dataset_root: Path) -> Path:
    """`<cache home>/features/<dataset folder>-<hash of its absolute path>`: one folder per dataset, outside it
    (nothing is written into or beside the dataset)."""
    return cache_home() / "features" / per_dataset_name(dataset_root)


def _hash_files(digest: "hashlib._Hash", root: Path, files: Iterable[Path], content: bool) -> None:
    for path in sorted(files):
        digest.update(str(path.relative_to(root)).encode())
        if content:
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    digest.update(block)
        else:
            digest.update(str(path.stat().st_size).encode())


def folder_fingerprint(folder: Path, skip: tuple[str, ...] = ("README.md",)) -> str:
    """sha256 over every file of a checkpoint folder (names and contents)."""
    folder = Path(folder)
    digest = hashlib.sha256()
    files = [p for p in folder.rglob("*") if p.is_file() and p.name not in skip and ".cache" not in p.parts]
    _hash_files(digest, folder, files, content=True)
    return digest.hexdigest()


def weights_fingerprint(folder: Path) -> str:
    """sha256 over a checkpoint folder's tensor files (`*.safetensors`: weights, normalization statistics), the
    files that decide what a base computes. Unlike `folder_fingerprint` it ignores config.json, which differs
    between a base and its copy embedded in a jiti checkpoint (paths, processor names) for the same model."""
    folder = Path(folder)
    digest = hashlib.sha256()
    _hash_files(digest, folder, [p for p in folder.rglob("*.safetensors") if ".cache" not in p.parts], content=True)
    return digest.hexdigest()


def dataset_fingerprint(root: Path) -> str:
    """sha256 over the dataset's metadata and data files (contents) and its video files (names, sizes)."""
    root = Path(root)
    digest = hashlib.sha256()
    for name in _HASHED_DATASET_DIRS:
        _hash_files(digest, root, [p for p in (root / name).rglob("*") if p.is_file()], content=True)
    videos = root / "videos"
    if videos.is_dir():
        _hash_files(digest, root, [p for p in videos.rglob("*") if p.is_file()], content=False)
    return digest.hexdigest()


def cache_fingerprint(base_folder: Path, dataset_root: Path, settings: dict) -> str:
    """Identity of a cache's content: base files + dataset files + extraction settings + format version."""
    payload = {
        "format": CACHE_FORMAT_VERSION,
        "base": folder_fingerprint(base_folder),
        "dataset": dataset_fingerprint(dataset_root),
        "settings": settings,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def load_or_build(
    cache_dir: Path,
    name: str,
    fingerprint: str,
    num_frames: int,
    build: Callable[[], tuple[Tensor, Tensor | None]],
    description: dict,
) -> CachedFeatures:
    """Read the cache `<cache_dir>/<name>` if it matches `fingerprint`, else build it (under a file lock).

    Args:
        cache_dir: the cache folder (created if missing).
        name: file stem, one per base + settings.
        fingerprint: `cache_fingerprint(...)` of the current base and dataset.
        num_frames: T, the number of rows expected.
        build: computes (features (T, F), candidates (T, M, K, D) or None) when the cache is missing or stale.
        description: human-readable facts stored in the metadata file (base path, dataset root, ...).
    """
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    tensors_path, meta_path = cache_dir / f"{name}.safetensors", cache_dir / f"{name}.json"
    with open(cache_dir / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # other processes wait here while one builds
        cached = _read_if_current(tensors_path, meta_path, fingerprint, num_frames)
        if cached is not None:
            logger.info("Using the feature cache %s", tensors_path)
            return cached
        features, candidates = build()
        if features.shape[0] != num_frames:
            raise RuntimeError(f"feature extraction produced {features.shape[0]} rows for {num_frames} frames")
        tensors = {"features": features.contiguous()}
        if candidates is not None:
            tensors["candidates"] = candidates.contiguous()
        atomic_write(tensors_path, lambda tmp: save_file(tensors, str(tmp)))
        meta = {
            "fingerprint": fingerprint,
            "format": CACHE_FORMAT_VERSION,
            "num_frames": num_frames,
            "feature_dim": int(features.shape[1]),
            "candidates_shape": None if candidates is None else list(candidates.shape),
            **description,
        }
        atomic_write_text(meta_path, json.dumps(meta, indent=2))
        logger.info("Feature cache written to %s (%d frames x %d features)", tensors_path, *features.shape)
        return CachedFeatures(features, candidates, fingerprint)


def _read_if_current(tensors_path: Path, meta_path: Path, fingerprint: str, num_frames: int) -> CachedFeatures | None:
    if not tensors_path.is_file() or not meta_path.is_file():
        return None
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError):
        logger.warning("Feature cache metadata %s is unreadable: rebuilding the cache", meta_path)
        return None
    if meta.get("fingerprint") != fingerprint or meta.get("num_frames") != num_frames:
        logger.warning(
            "Feature cache %s is stale (the base policy or the dataset changed since it was built): rebuilding it",
            tensors_path,
        )
        return None
    try:
        tensors = load_file(str(tensors_path))
    except Exception as err:  # safetensors raises its own error types for truncated files
        logger.warning("Feature cache %s is unreadable (%s): rebuilding it", tensors_path, err)
        return None
    if tensors["features"].shape[0] != num_frames:
        logger.warning("Feature cache %s has the wrong number of rows: rebuilding it", tensors_path)
        return None
    return CachedFeatures(tensors["features"], tensors.get("candidates"), fingerprint)

