"""Pre/post-processors of the `jiti` policy: the base policy's own saved pipelines, unchanged.

Normalization statistics, tokenization and renaming are therefore exactly the base's; only the device step
is pointed at `config.device`.
"""

from __future__ import annotations

from typing import Any

from lerobot.processor import PolicyProcessorPipeline

from lerobot_jiti.policies.jiti.base_loading import load_processors, resolve_checkpoint_folder
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig


def make_jiti_pre_post_processors(
    config: JitiConfig, dataset_stats: dict[str, Any] | None = None
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """Load the base policy's preprocessor and postprocessor (dataset_stats are not used: the base's win)."""
    config.validate_features()
    folder = resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision, what="base policy")
    return load_processors(folder, device=str(config.device) if config.device else None)
