"""The critic's state features s, one definition for acting and for training.

Either the frozen base's own encoding of the observation (`critic_feature_source=base`: the VLM prefix of
SmolVLA, the observation encoding of diffusion) or, when the base exposes none (or `observation` is asked
for), a summary of the observation itself (`sampling/observation_features.py`). Training reads the same
features from one-time-step frames of the dataset, and optionally the base's candidate chunks there (Cal-QL's
policy samples with `policy_samples=base`). With `critic_time_scale` the critic's input is those features with
the episode's elapsed steps appended (`critic_input`): the time is not a feature of the observation, so the
feature cache keeps the observation's features alone and every path appends the time the same way.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies import PreTrainedPolicy
from torch import Tensor

from lerobot_jiti.sampling import CandidateSampler
from lerobot_jiti.sampling.observation_features import ObservationSummary


class CriticFeatures:
    """What the critic sees of a state, for a given base and `critic_feature_source`.

    Args:
        base: the frozen base policy.
        sampler: its candidate sampler (encodes observations, decodes chunks).
        source: `auto` (the base's features where the sampler has them, else the observation summary), `base`
            or `observation`.
        time_scale: `critic_time_scale`: elapsed env steps are divided by it and appended to the features the
            critic reads (`critic_input`); None appends nothing.
    """

    def __init__(self, base: PreTrainedPolicy, sampler: CandidateSampler, source: str,
                 time_scale: float | None = None):
        if source == "base" and not sampler.provides_features:
            raise ValueError(
                f"--policy.critic_feature_source=base, but the {sampler.name} sampler of a {base.config.type} base "
                "exposes no features; use critic_feature_source=observation or auto"
            )
        self._base = base
        self._sampler = sampler
        use_summary = source == "observation" or (source == "auto" and not sampler.provides_features)
        self._summary = ObservationSummary(base.config.input_features) if use_summary else None
        self._time_scale = time_scale

    @property
    def dim(self) -> int:
        """F, the size of the observation's features (what the feature cache holds per frame)."""
        return self._sampler.feature_dim if self._summary is None else self._summary.feature_dim

    @property
    def input_dim(self) -> int:
        """The size of what the critic reads: F, plus one for the elapsed time with `critic_time_scale`."""
        return self.dim + (self._time_scale is not None)

    def critic_input(self, features: Tensor, elapsed_steps: Tensor) -> Tensor:
        """(B, input_dim) critic input from (B, F) observation features and (B,) env steps since each episode
        began (frame t of an episode, or the t-th step since `reset()`): the features as they are, or with
        t / critic_time_scale appended."""
        if self._time_scale is None:
            return features
        elapsed = elapsed_steps.to(device=features.device, dtype=features.dtype).reshape(-1, 1)
        if elapsed.shape[0] != features.shape[0]:
            raise ValueError(f"{elapsed.shape[0]} elapsed-step counts for {features.shape[0]} feature rows")
        return torch.cat([features, elapsed / self._time_scale], dim=1)

    @property
    def source_name(self) -> str:
        """`observation`, or the sampler's name for the base's own features (part of the feature cache's key)."""
        return "observation" if self._summary is not None else self._sampler.name

    def of_encoding(self, encoding: Any, batch: dict[str, Any]) -> Tensor:
        """(B, F) features of an observation the sampler has encoded for this decision."""
        if self._summary is not None:
            return self._summary(batch)
        return encoding.features

    @torch.no_grad()
    def of_frame(self, batch: dict[str, Any], encoding: Any = None) -> Tensor:
        """(B, F) float features of a preprocessed one-time-step batch, as training computes them; `encoding`
        reuses an encoding already made of that batch."""
        self._base.eval()
        if encoding is None and self._summary is None:
            encoding = self._sampler.encode_frame(batch)
        return self.of_encoding(encoding, batch).float()

    @torch.no_grad()
    def with_base_candidates(
        self, batch: dict[str, Any], num_candidates: int, chunk_length: int, generator: torch.Generator | None
    ) -> tuple[Tensor, Tensor | None]:
        """(B, F) features of a one-time-step batch and, with `num_candidates` > 0, (B, M, K, D) chunks the base
        samples there (its first K rows), from `generator`'s noise."""
        self._base.eval()
        encoding = self._sampler.encode_frame(batch) if num_candidates else None
        features = self.of_frame(batch, encoding)
        if not num_candidates:
            return features, None
        noise = self._sampler.draw_noise(features.shape[0], num_candidates, features.device, generator)
        candidates = self._sampler.decode(encoding, noise)[:, :, :chunk_length]
        return features, candidates.float()
