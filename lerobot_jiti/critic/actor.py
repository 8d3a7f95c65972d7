"""A small auxiliary tanh-Gaussian chunk actor: the "policy" of Cal-QL's out-of-distribution samples.

A flow-matching VLA gives no log-density for its chunks, so, as in Cal-QL, V-GPS and Hume, a small actor
over K x D chunks is trained next to the critic (SAC-style, with a learned temperature) only to supply
policy samples with known log-probabilities to the CQL regulariser and the max-target backup. It is never
used to act: the robot always executes chunks of the frozen base policy.

Samples live in the normalized action box [low, high] (per row and dimension, from the dataset):
a = centre + half_range * tanh(u), u ~ N(mu(s), sigma(s)); random OOD chunks are uniform in the same box.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from lerobot_jiti.critic.networks import mlp

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
#: half-width a constant action dimension is widened to, so the box's density stays finite
MIN_HALF_WIDTH = 1e-3


class ActionBox(nn.Module):
    """The per-row, per-dimension box [low, high] of normalized action chunks seen in the dataset.

    Random out-of-distribution chunks are drawn uniformly in it, and actor samples are squashed into it.
    Buffers, so a checkpoint (and `--resume`) keeps the box it was trained with.
    """

    def __init__(self, chunk_length: int, action_dim: int):
        super().__init__()
        self.register_buffer("low", -torch.ones(chunk_length, action_dim))
        self.register_buffer("high", torch.ones(chunk_length, action_dim))

    @property
    def chunk_shape(self) -> tuple[int, int]:
        return tuple(self.low.shape)

    def set(self, low: Tensor, high: Tensor) -> None:
        """Set the (K, D) box, widened where a dimension is constant so densities stay finite."""
        low, high = low.to(self.low), high.to(self.high)
        centre, half = (high + low) / 2, ((high - low) / 2).clamp(min=MIN_HALF_WIDTH)
        self.low.copy_(centre - half)
        self.high.copy_(centre + half)

    def constant_entries(self) -> Tensor:
        """(K, D) mask of the entries `set` widened because the dataset never varied them (with float headroom)."""
        return (self.high - self.low) <= 2.5 * MIN_HALF_WIDTH

    def log_density(self) -> Tensor:
        """log of the uniform density over the box (the importance weight of random chunks)."""
        return -(self.high - self.low).log().sum()

    def sample_uniform(self, batch_size: int, num_samples: int, generator: torch.Generator | None = None) -> Tensor:
        """(B, M, K, D) chunks uniform in the box."""
        shape = (batch_size, num_samples, *self.chunk_shape)
        u = torch.rand(shape, generator=generator, device="cpu" if generator else self.low.device).to(self.low)
        return self.low + (self.high - self.low) * u


class TanhGaussianChunkActor(nn.Module):
    """pi(A | s) over (K, D) chunks, conditioned on the frozen state features.

    Args:
        feature_dim: F.
        action_dim: D.
        chunk_length: K.
        hidden_dims: hidden sizes of the actor MLP.
        initial_temperature: starting value of the entropy temperature alpha.
    """

    def __init__(
        self,
        feature_dim: int,
        action_dim: int,
        chunk_length: int,
        hidden_dims: Sequence[int] = (256, 256),
        initial_temperature: float = 1.0,
    ):
        super().__init__()
        self.chunk_shape = (chunk_length, action_dim)
        self.norm = nn.LayerNorm(feature_dim)
        self.net = mlp(feature_dim, hidden_dims, 2 * chunk_length * action_dim, layer_norm=True)
        self.log_temperature = nn.Parameter(torch.tensor(math.log(initial_temperature)))

    @property
    def temperature(self) -> Tensor:
        return self.log_temperature.exp()

    def forward(
        self, features: Tensor, num_samples: int, box: ActionBox, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Sample chunks with their log-probabilities.

        Args:
            features: (B, F).
            num_samples: M.
            box: the action box samples are squashed into.
            generator: optional RNG for the reparameterisation noise.

        Returns:
            chunks (B, M, K, D) in the box (reparameterised, differentiable) and log_prob (B, M).
        """
        batch_size = features.shape[0]
        mean, log_std = self.net(self.norm(features.float())).chunk(2, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        mean = mean.unsqueeze(1).expand(batch_size, num_samples, -1)
        log_std = log_std.unsqueeze(1).expand_as(mean)
        eps = torch.randn(mean.shape, generator=generator, device="cpu" if generator else mean.device).to(mean)
        u = mean + log_std.exp() * eps
        # log N(u; mean, std) - log|d tanh(u)/du| - log(half range), summed over the K * D dimensions
        log_prob = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2 * (math.log(2) - u - nn.functional.softplus(-2 * u))).sum(-1)
        half = ((box.high - box.low) / 2).flatten()
        centre = ((box.high + box.low) / 2).flatten()
        log_prob = log_prob - half.log().sum()
        chunks = centre + half * torch.tanh(u)
        return chunks.view(batch_size, num_samples, *self.chunk_shape), log_prob
