"""A small fixed observation encoder for bases that expose no features (or `critic_feature_source=observation`).

Concatenates every 1-D observation vector (state, environment state) with each camera average-pooled to a
`pool x pool` grid per channel. Deterministic and parameter-free: the critic's own layers learn on top.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from lerobot.configs.types import FeatureType, PolicyFeature
from torch import Tensor


class ObservationSummary:
    """Summarise a preprocessed LeRobot observation batch into (B, F) features."""

    def __init__(self, input_features: dict[str, PolicyFeature], pool: int = 4):
        self.pool = pool
        self.vector_keys = sorted(
            key for key, ft in input_features.items() if ft.type in (FeatureType.STATE, FeatureType.ENV)
        )
        self.image_keys = sorted(key for key, ft in input_features.items() if ft.type is FeatureType.VISUAL)
        if not self.vector_keys and not self.image_keys:
            raise ValueError("the base policy has no state, environment-state or image inputs to summarise")
        self.dims = {key: int(input_features[key].shape[0]) for key in self.vector_keys}
        self.channels = {key: int(input_features[key].shape[0]) for key in self.image_keys}

    @property
    def feature_dim(self) -> int:
        return sum(self.dims.values()) + sum(c * self.pool * self.pool for c in self.channels.values())

    def __call__(self, batch: dict) -> Tensor:
        parts: list[Tensor] = []
        for key in self.vector_keys:
            parts.append(_latest(batch[key], 2).float())
        for key in self.image_keys:
            image = _latest(batch[key], 4).float()
            parts.append(F.adaptive_avg_pool2d(image, self.pool).flatten(1))
        return torch.cat(parts, dim=1)


def _latest(value: Tensor, ndim: int) -> Tensor:
    """Drop a leading observation-history dimension (keep the latest step) if present."""
    return value[:, -1] if value.ndim == ndim + 1 else value
