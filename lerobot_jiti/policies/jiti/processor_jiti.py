"""Pre/post-processors of the `jiti` policy: the base policy's own saved pipelines.

Normalization statistics, tokenization and renaming are therefore exactly the base's; only the device step is
pointed at `config.device`. One step is added in front of a base preprocessor that packs an observation's frames
into one input (GR00T N1.7 packs each camera's frames into one video clip): `CurrentFrameStep`, which hands it
s_t alone out of a critic-training batch (s_t and s_{t+K} stacked; s_{t+K}'s features come from the feature
cache) and passes every inference observation through untouched.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lerobot.processor import PolicyProcessorPipeline, ProcessorStep, ProcessorStepRegistry, TransitionKey
from torch import Tensor

from lerobot_jiti.lerobot_compat import is_groot_packing_step
from lerobot_jiti.policies.jiti.base_loading import load_processors, resolve_checkpoint_folder
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig

PAD_SUFFIX = "_is_pad"


@ProcessorStepRegistry.register(name="jiti_current_frame")
@dataclass
class CurrentFrameStep(ProcessorStep):
    """Frame 0 (s_t) of every observation entry that comes with a `_is_pad` mask, the masks out of the observation.

    A critic-training batch stacks s_t and s_{t+K} on a time axis (the jiti config's observation delta indices),
    and LeRobot copies each `<key>_is_pad` mask into the observation as well as the complementary data. A base
    preprocessor that packs frames would encode both ends as one clip, and one that takes every
    `observation.images.*` entry for a camera would take the masks for cameras. The masks stay in the
    complementary data, where critic training reads which s_{t+K} lie past the episode's end. An observation
    without masks (every inference step) passes unchanged.
    """

    def __call__(self, transition: dict) -> dict:
        observation = transition.get(TransitionKey.OBSERVATION) or {}
        if not any(key.endswith(PAD_SUFFIX) for key in observation):
            return transition
        current = {}
        for key, value in observation.items():
            if key.endswith(PAD_SUFFIX):
                continue
            has_time_axis = f"{key}{PAD_SUFFIX}" in observation and isinstance(value, Tensor) and value.ndim > 1
            current[key] = value[:, 0] if has_time_axis else value
        return {**transition, TransitionKey.OBSERVATION: current}

    def get_config(self) -> dict[str, Any]:
        return {}

    def transform_features(self, features: dict) -> dict:
        return features


def packs_frames(preprocessor: PolicyProcessorPipeline) -> bool:
    """Whether the base's preprocessor packs an observation's frames into one input (GR00T N1.7's packing step)."""
    return any(is_groot_packing_step(step) for step in preprocessor.steps)


def make_jiti_pre_post_processors(
    config: JitiConfig, dataset_stats: dict[str, Any] | None = None
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """Load the base policy's preprocessor and postprocessor (dataset_stats are not used: the base's win), with
    `CurrentFrameStep` first where the base's preprocessor packs frames."""
    config.validate_features()
    folder = resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision, what="base policy")
    preprocessor, postprocessor = load_processors(folder, device=str(config.device) if config.device else None)
    if packs_frames(preprocessor):  # the base's own pipeline: it never holds a jiti step already
        preprocessor.steps.insert(0, CurrentFrameStep())
    return preprocessor, postprocessor
