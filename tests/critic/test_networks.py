"""The Elegance Critic network: shapes, K-row scoring, ensemble minimum, and the language-model head."""

from __future__ import annotations

import pytest
import torch

from lerobot_jiti.critic.networks import EleganceCritic


def test_scores_only_the_first_k_rows_and_takes_the_ensemble_minimum():
    critic = EleganceCritic(feature_dim=12, action_dim=3, chunk_length=4, hidden_dims=(16,), ensemble_size=3)
    features = torch.randn(2, 12)
    chunks = torch.randn(2, 5, 10, 3)  # (B, N, H, D), H > K
    all_heads = critic(features, chunks)
    assert all_heads.shape == (3, 2, 5)
    torch.testing.assert_close(critic.score(features, chunks), all_heads.min(dim=0).values)
    changed = chunks.clone()
    changed[:, :, 4:] += 100.0  # rows past K never execute before the next decision: no effect
    torch.testing.assert_close(critic.score(features, changed), critic.score(features, chunks))
    changed[:, :, 0] += 1.0
    assert not torch.allclose(critic.score(features, changed), critic.score(features, chunks))


def test_shape_errors_are_clear():
    critic = EleganceCritic(feature_dim=12, action_dim=3, chunk_length=4)
    with pytest.raises(ValueError, match=r"features shaped \(B, 12\)"):
        critic.score(torch.randn(2, 11), torch.randn(2, 1, 4, 3))
    with pytest.raises(ValueError, match=r"chunks shaped \(B, N, >=4, 3\)"):
        critic.score(torch.randn(2, 12), torch.randn(2, 1, 3, 3))


def test_language_model_refinement_head(tiny_language_model):
    critic = EleganceCritic(
        feature_dim=12, action_dim=3, chunk_length=4, refinement="vlm",
        refinement_model=str(tiny_language_model), refinement_tokens=3,
    )
    assert critic.refinement.output_dim == 32
    scores = critic.score(torch.randn(2, 12), torch.randn(2, 6, 4, 3))
    assert scores.shape == (2, 6) and torch.isfinite(scores).all()
    # The language model is part of the critic (trainable with its own learning rate later).
    assert any(name.startswith("refinement.backbone.") for name, _ in critic.named_parameters())


def test_vlm_head_inside_the_policy_roundtrips(tiny_smolvla, tiny_language_model, tmp_path):
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
    from tests.sampling.test_samplers import smolvla_batch

    config = JitiConfig(
        base_policy_path=str(tiny_smolvla), critic_refinement="vlm", critic_refinement_model=str(tiny_language_model),
        mode="full", num_candidates=3, seed=1, device="cpu", push_to_hub=False,
    )
    policy = JitiPolicy(config)
    batch = smolvla_batch(tiny_smolvla)
    before = policy.predict_action_chunk(dict(batch))
    policy.save_pretrained(tmp_path / "ckpt")
    reloaded = JitiPolicy.from_pretrained(tmp_path / "ckpt")
    torch.testing.assert_close(reloaded.predict_action_chunk(dict(batch)), before)


def test_unloadable_refinement_model_is_explained(tmp_path):
    with pytest.raises(ValueError, match="cannot load the critic refinement model"):
        EleganceCritic(feature_dim=4, action_dim=2, chunk_length=1, refinement="vlm", refinement_model=str(tmp_path))
