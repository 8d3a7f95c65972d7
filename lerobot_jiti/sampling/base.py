"""The candidate-sampler interface: one observation encoding, many noises, candidates (B, N, H, D).

A sampler knows nothing about the critic. It turns a preprocessed LeRobot batch into an opaque
:class:`Encoding` (computed once per decision: VLM prefix + KV cache, diffusion conditioning, ...) and
decodes any number of noises against it. Candidates are normalized actions (the base policy's output
space, before its postprocessor), cut to the base's ``n_action_steps`` rows: exactly what would execute.

Contract, checked by the tests: with the same noise, ``decode_default(encode(batch), noise)`` equals
the chunk the base policy's own ``predict_action_chunk(batch, noise=noise)`` returns.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import torch
from lerobot.policies import PreTrainedPolicy
from torch import Tensor


@dataclass
class Encoding:
    """What a sampler computed once for a decision.

    Attributes:
        batch_size: B.
        features: (B, F) frozen base features for the critic, or None if this sampler exposes none.
        state: sampler-private tensors (KV cache, conditioning, the base's default chunk, ...).
    """

    batch_size: int
    features: Tensor | None
    state: dict[str, Any]


class CandidateSampler(abc.ABC):
    """Draws candidate action chunks from a frozen base policy.

    Args:
        base: the frozen base policy (eval mode).
    """

    #: registry name, shown in logs and benchmarks
    name: str = "abstract"
    #: whether `encode` returns base features usable by the critic
    provides_features: bool = False

    def __init__(self, base: PreTrainedPolicy):
        self.base = base

    @property
    def n_action_steps(self) -> int:
        """H, the rows of each chunk that execute before the next decision."""
        return int(getattr(self.base.config, "n_action_steps", 1))

    @property
    def action_dim(self) -> int:
        """D, the base policy's action dimension."""
        return int(self.base.config.action_feature.shape[0])

    @property
    def feature_dim(self) -> int | None:
        """F, the size of `Encoding.features`, or None when `provides_features` is False."""
        return None

    @property
    @abc.abstractmethod
    def noise_shape(self) -> tuple[int, int]:
        """(H_model, D_model), the shape of one candidate's noise as the base model consumes it."""

    def reset(self) -> None:
        """Forget per-episode state (observation history); called from the wrapper's `reset`."""
        self.base.reset()

    def observe(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Called at every environment step with the preprocessed observation; returns the batch to encode.

        Samplers of policies with an observation history (diffusion) update it here.
        """
        return batch

    @abc.abstractmethod
    def encode(self, batch: dict[str, Any]) -> Encoding:
        """Encode the observation once for this decision."""

    def encode_frame(self, batch: dict[str, Any]) -> Encoding:
        """Encode one dataset frame batch without touching the episode state (critic training, feature cache).

        Samplers that keep an observation history override this to present the frame as an episode's first
        step; the others encode it as they would at inference.
        """
        return self.encode(batch)

    @abc.abstractmethod
    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        """Decode candidate chunks.

        Args:
            encoding: from `encode` at this decision.
            noise: (B, M, H_model, D_model), one noise per candidate.

        Returns:
            (B, M, H, D) normalized action chunks, H = n_action_steps, D = action_dim.
        """

    def decode_default(self, encoding: Encoding, noise: Tensor) -> Tensor:
        """The chunk the base policy itself would execute with `noise` (B, H_model, D_model): (B, H, D)."""
        return self.decode(encoding, noise.unsqueeze(1))[:, 0]

    def draw_noise(
        self, batch_size: int, num_candidates: int, device: torch.device, generator: torch.Generator | None
    ) -> Tensor:
        """(B, N, H_model, D_model) standard normal noise (drawn on CPU when a generator is given)."""
        shape = (batch_size, num_candidates, *self.noise_shape)
        if generator is None:
            return torch.randn(shape, device=device)
        return torch.randn(shape, generator=generator).to(device)

    def _check_noise(self, encoding: Encoding, noise: Tensor) -> None:
        expected = (encoding.batch_size, *self.noise_shape)
        if noise.ndim != 4 or (noise.shape[0], *noise.shape[2:]) != expected:
            raise ValueError(
                f"{self.name} sampler expects noise shaped (B={expected[0]}, M, {expected[1]}, {expected[2]}), "
                f"got {tuple(noise.shape)}"
            )


def repeat_batch(batch: dict[str, Any], repeats: int) -> dict[str, Any]:
    """Repeat every tensor (dim 0) and list entry of a batch `repeats` times, row-major (b0,b0,..,b1,..)."""
    out: dict[str, Any] = {}
    for key, value in batch.items():
        if isinstance(value, Tensor) and value.ndim > 0:
            out[key] = value.repeat_interleave(repeats, dim=0)
        elif isinstance(value, list):
            out[key] = [item for item in value for _ in range(repeats)]
        else:
            out[key] = value
    return out
