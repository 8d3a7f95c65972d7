"""Tiny random-weight diffusion and ACT checkpoints on state-only observations (tests, benchmarks).

Inputs: `observation.state` (state_dim) and `observation.environment_state` (env_dim); output `action`
(action_dim). Saved with their processors like lerobot-train saves them, with unit normalizer stats.
"""

from __future__ import annotations

from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_policy_config, make_pre_post_processors


def build_tiny_state_policy(
    policy_type: str,
    output_dir: Path,
    *,
    state_dim: int = 8,
    env_dim: int = 6,
    action_dim: int = 7,
    n_action_steps: int = 8,
    seed: int = 0,
    noise_scheduler_type: str = "DDPM",
) -> Path:
    """Write a tiny `diffusion` (DDPM by default, LeRobot's default; or DDIM) or `act` checkpoint to `output_dir`
    and return it."""
    input_features = {
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(state_dim,)),
        "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(env_dim,)),
    }
    output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    common = dict(
        input_features=input_features, output_features=output_features, device="cpu", push_to_hub=False
    )
    if policy_type == "diffusion":
        config = make_policy_config(
            "diffusion",
            horizon=16,
            n_obs_steps=2,
            n_action_steps=n_action_steps,
            down_dims=(16, 32),
            diffusion_step_embed_dim=16,
            num_inference_steps=5,
            noise_scheduler_type=noise_scheduler_type,
            **common,
        )
    elif policy_type == "act":
        config = make_policy_config(
            "act",
            chunk_size=n_action_steps,
            n_action_steps=n_action_steps,
            dim_model=32,
            dim_feedforward=64,
            n_heads=2,
            n_encoder_layers=1,
            n_decoder_layers=1,
            latent_dim=8,
            pretrained_backbone_weights=None,
            **common,
        )
    else:
        raise ValueError(f"no tiny builder for policy type {policy_type!r}; use 'diffusion' or 'act'")
    torch.manual_seed(seed)
    policy = get_policy_class(policy_type)(config)
    stats = {
        key: {
            "mean": torch.zeros(ft.shape[0]),
            "std": torch.ones(ft.shape[0]),
            "min": -torch.ones(ft.shape[0]),
            "max": torch.ones(ft.shape[0]),
        }
        for key, ft in {**input_features, **output_features}.items()
    }
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=stats)
    output_dir = Path(output_dir)
    policy.save_pretrained(output_dir)
    preprocessor.save_pretrained(output_dir)
    postprocessor.save_pretrained(output_dir)
    return output_dir
