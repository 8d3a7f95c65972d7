"""Processors of the tiny pi0 / pi0.5: LeRobot's own factories, with the tokenizer read from `tokenizer_path`."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.pi0.processor_pi0 import make_pi0_pre_post_processors
from lerobot.policies.pi05.processor_pi05 import make_pi05_pre_post_processors
from lerobot.processor import PolicyProcessorPipeline, TokenizerProcessorStep

from lerobot_jiti.lerobot_compat import hub_tokenizer_from
from lerobot_jiti.testing.tiny_pi.configuration_tiny_pi import TinyPI0Config, TinyPI05Config


def processors_with_local_tokenizer(
    factory: Any, config: Any, dataset_stats: Any, tokenizer_path: str
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """LeRobot's processor `factory` for `config`, run with the tokenizer in `tokenizer_path` instead of the Hub's;
    the saved `policy_preprocessor.json` names that folder, so loading needs no Hub either."""
    from transformers import AutoTokenizer

    with hub_tokenizer_from(AutoTokenizer.from_pretrained(tokenizer_path)):
        preprocessor, postprocessor = factory(config, dataset_stats=dataset_stats)
    for step in preprocessor.steps:
        if isinstance(step, TokenizerProcessorStep):
            step.tokenizer_name = tokenizer_path
    return preprocessor, postprocessor


def _with_local_tokenizer(factory: Any, config: Any, dataset_stats: Any) -> tuple[PolicyProcessorPipeline, ...]:
    if not config.tokenizer_path:
        raise ValueError(f"{config.type} needs tokenizer_path (a local tokenizer folder, as lerobot-jiti-make-tiny-pi "
                         "writes): its processor cannot fetch google/paligemma-3b-pt-224 offline")
    return processors_with_local_tokenizer(factory, config, dataset_stats, config.tokenizer_path)


def make_pi05_tiny_pre_post_processors(
    config: TinyPI05Config, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """LeRobot's pi0.5 processors (normalize, discretize the state into the prompt, tokenize, ...)."""
    return _with_local_tokenizer(make_pi05_pre_post_processors, config, dataset_stats)


def make_pi0_tiny_pre_post_processors(
    config: TinyPI0Config, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """LeRobot's pi0 processors (normalize, newline-terminate the task, tokenize, ...)."""
    return _with_local_tokenizer(make_pi0_pre_post_processors, config, dataset_stats)
