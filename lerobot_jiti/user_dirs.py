"""Where the plugin keeps what it writes about a dataset: in this user's folders, never inside or beside it.

A dataset folder may be read-only, shared, a test fixture or the Hugging Face cache, so nothing the plugin
derives from it goes there:
- the cache (`cache_home`): rebuildable data, e.g. the critic's feature cache. `LEROBOT_JITI_CACHE`, else
  `$XDG_CACHE_HOME/lerobot-jiti`, else `~/.cache/lerobot-jiti`;
- the data home (`data_home`): work a person did and must not lose with a cleared cache, e.g. the annotator's
  labels. `LEROBOT_JITI_DATA`, else `$XDG_DATA_HOME/lerobot-jiti`, else `~/.local/share/lerobot-jiti`.
A dataset's entry in either is named by its folder and a hash of its absolute path (`per_dataset_name`), so two
datasets with the same folder name never share one.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_home() -> Path:
    """This user's lerobot-jiti cache folder (rebuildable contents)."""
    if os.environ.get("LEROBOT_JITI_CACHE"):
        return Path(os.environ["LEROBOT_JITI_CACHE"]).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or "~/.cache").expanduser() / "lerobot-jiti"


def data_home() -> Path:
    """This user's lerobot-jiti data folder (labels and other work that cannot be rebuilt)."""
    if os.environ.get("LEROBOT_JITI_DATA"):
        return Path(os.environ["LEROBOT_JITI_DATA"]).expanduser()
    return Path(os.environ.get("XDG_DATA_HOME") or "~/.local/share").expanduser() / "lerobot-jiti"


def per_dataset_name(dataset_root: Path) -> str:
    """`<dataset folder>-<first 12 hex digits of the sha256 of its absolute path>`."""
    dataset_root = Path(dataset_root).expanduser().resolve()
    return f"{dataset_root.name}-{hashlib.sha256(str(dataset_root).encode()).hexdigest()[:12]}"
