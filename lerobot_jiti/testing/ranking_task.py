"""A synthetic chunk-ranking task with a known answer, for checking that Cal-QL learns to rank chunks.

States are random feature vectors; an "expert" maps each to its ideal chunk A*(s); a chunk's reward is
exp(-|A - A*(s)|^2). The behaviour data is mixed-quality: each sample's chunk is the expert's plus noise of a
per-sample level from expert-like to very sloppy. A critic trained on it should rank two unseen chunks of one
state as their rewards do (`pairwise_accuracy`). Used by tests/critic/test_calql.py and by
examples/reproduce/clip_measurement.py. Draws from torch's global RNG, seeded by the caller.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_jiti.critic.calql import ChunkTransitions
from lerobot_jiti.critic.networks import EleganceCritic


class SyntheticRankingTask:
    """Mixed-quality chunk data of known value.

    Args:
        feature_dim: F, the state features' size.
        action_dim: D.
        chunk_length: K.
        num_frames: how many (s, A, r) samples the dataset holds.
    """

    def __init__(self, feature_dim: int = 6, action_dim: int = 2, chunk_length: int = 3, num_frames: int = 4096):
        self.feature_dim, self.action_dim, self.chunk_length = feature_dim, action_dim, chunk_length
        self._projection = torch.randn(feature_dim, chunk_length * action_dim) / feature_dim**0.5
        self.features = torch.randn(num_frames, feature_dim)
        self.actions = self.behaviour(self.features)
        self.rewards = self.reward(self.features, self.actions)

    def expert(self, features: Tensor) -> Tensor:
        """(B, K, D) the ideal chunk of each state."""
        return torch.tanh(features @ self._projection).view(-1, self.chunk_length, self.action_dim)

    def reward(self, features: Tensor, chunks: Tensor) -> Tensor:
        """(B,) exp(-|A - A*(s)|^2) of (B, K, D) chunks."""
        return torch.exp(-((chunks - self.expert(features)) ** 2).sum(dim=(-1, -2)))

    def behaviour(self, features: Tensor) -> Tensor:
        """(B, K, D) mixed-quality chunks: the expert's plus noise of a per-sample level in [0, 1.2)."""
        scale = torch.rand(features.shape[0], 1, 1) * 1.2
        return (self.expert(features) + scale * torch.randn(features.shape[0], self.chunk_length, self.action_dim)).clamp(-2, 2)

    def batch(self, generator: torch.Generator, batch_size: int = 128, base_candidates: int = 4) -> ChunkTransitions:
        """Random transitions of the dataset (half without a next state), with `base_candidates` behaviour chunks
        per state as the base's candidates (0: none)."""
        index = torch.randint(0, self.features.shape[0], (batch_size,), generator=generator)
        next_index = torch.randint(0, self.features.shape[0], (batch_size,), generator=generator)
        candidates = next_candidates = None
        if base_candidates:
            candidates = torch.stack([self.behaviour(self.features[index]) for _ in range(base_candidates)], dim=1)
            next_candidates = torch.stack(
                [self.behaviour(self.features[next_index]) for _ in range(base_candidates)], dim=1
            )
        return ChunkTransitions(
            features=self.features[index],
            next_features=self.features[next_index],
            actions=self.actions[index],
            chunk_reward=self.rewards[index],
            has_next=torch.rand(batch_size, generator=generator) < 0.5,
            mc_return=self.rewards[index],
            base_candidates=candidates,
            next_base_candidates=next_candidates,
        )

    @torch.no_grad()
    def pairwise_accuracy(self, critic: EleganceCritic, num_pairs: int = 500) -> float:
        """How often the critic orders two behaviour chunks of an unseen state as their rewards do (pairs whose
        rewards differ by more than 0.05)."""
        features = torch.randn(num_pairs, self.feature_dim)
        pair = torch.stack([self.behaviour(features), self.behaviour(features)], dim=1)  # (P, 2, K, D)
        true = torch.stack([self.reward(features, pair[:, 0]), self.reward(features, pair[:, 1])], dim=1)
        q = critic.score(features, pair)
        distinct = (true[:, 0] - true[:, 1]).abs() > 0.05
        return ((q[:, 0] > q[:, 1]) == (true[:, 0] > true[:, 1]))[distinct].float().mean().item()
