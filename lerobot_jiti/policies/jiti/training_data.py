"""Critic training data: a `lerobot-train` batch in, Cal-QL's `ChunkTransitions` out.

Built once, when `lerobot-train` hands the policy its dataset's metadata: the dataset is checked (rewards, sizes
that fit the base), its per-frame rewards and Monte-Carlo returns are read (`training.read_frame_table`), the
actor's action box is measured on the base's normalized actions, and with `feature_cache` the frozen features
of every frame (and the base's candidates) are computed once and kept (`critic/feature_cache.py`). Each batch
then becomes transitions (s_t, A_t = a_{t:t+K}, R_t, s_{t+K}) by frame index; without the cache the base
encodes the batch's two time steps live.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor
from tqdm import tqdm

from lerobot_jiti.critic.calql import ActionBox, ChunkTransitions
from lerobot_jiti.critic.feature_cache import CachedFeatures, cache_fingerprint, default_cache_dir, load_or_build
from lerobot_jiti.lerobot_compat import normalize_actions
from lerobot_jiti.policies.jiti.base_loading import load_processors, resolve_checkpoint_folder
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.critic_features import CriticFeatures
from lerobot_jiti.policies.jiti.training import (
    FrameTable,
    batch_frame_index,
    batch_rewards,
    check_base_trains_a_critic,
    check_dataset,
    check_dataset_fits_base,
    chunk_action_box,
    next_state_mask,
    read_frame_table,
    split_time,
    without_next_state,
)

logger = logging.getLogger(__name__)


class CriticTrainingData:
    """The dataset side of critic training for one jiti policy.

    Args:
        config: the jiti config (reward scheme, K, discount, cache settings, Cal-QL's policy samples).
        base_config: the frozen base's config (the dataset must fit its action and state sizes).
        features: the critic's state features of this base.
        dataset_meta: what lerobot-train passes (`LeRobotDatasetMetadata`).
        box: Cal-QL's action box, set here from the dataset's normalized action chunks.
    """

    def __init__(
        self, config: JitiConfig, base_config: Any, features: CriticFeatures, dataset_meta: Any, box: ActionBox
    ):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        check_dataset(dataset_meta, config.reward_scheme, config.binary_success_key, config.critic_chunk_length)
        base_folder = resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision)
        preprocessor, _ = load_processors(base_folder, device=str(config.device))
        check_base_trains_a_critic(preprocessor, config.feature_cache)
        check_dataset_fits_base(dataset_meta, base_config)
        self._config = config
        self._features = features
        self._action_dim = int(dataset_meta.features[ACTION]["shape"][0])
        dataset = LeRobotDataset(dataset_meta.repo_id, root=dataset_meta.root)  # opened once, read twice
        self.frame_table: FrameTable = read_frame_table(
            dataset, config.reward_scheme, config.binary_success_key, config.discount
        )
        box.set(*chunk_action_box(normalize_actions(preprocessor, self.frame_table.actions), config.critic_chunk_length))
        table = self.frame_table
        logger.info(
            "Critic training data: %d frames, reward scheme %s, %d rewarded frames, mean MC return %.4f",
            table.num_frames, config.reward_scheme, int((table.rewards > 0).sum()), float(table.mc_returns.mean()),
        )
        self.feature_cache: CachedFeatures | None = None
        if config.feature_cache:
            self.feature_cache = self._load_feature_cache(dataset, base_folder, preprocessor)

    @property
    def _num_base_candidates(self) -> int:
        """M, the base candidates per state Cal-QL's CQL term uses (0: the actor's samples instead)."""
        return self._config.cql_num_samples if self._config.policy_samples == "base" else 0

    def transitions(self, batch: dict[str, Tensor]) -> ChunkTransitions:
        """The chunk transitions of a lerobot-train batch (keys shaped by the config's delta indices).

        Where s_{t+K} lies past the episode's end (LeRobot pads with the clamped last frame) s_t stands in for it,
        cached or not, its elapsed time included; `has_next` masks its bootstrap out of the target.
        """
        config = self._config
        k = config.critic_chunk_length
        device = batch[ACTION].device
        index = batch_frame_index(batch, self.frame_table)
        has_next = next_state_mask(batch)
        next_index = torch.where(has_next.cpu(), index + k, index)
        if self.feature_cache is not None:
            cache = self.feature_cache
            features, next_features = cache.features[index].to(device), cache.features[next_index].to(device)
            candidates = next_candidates = None
            if cache.candidates is not None:
                candidates, next_candidates = cache.candidates[index].to(device), cache.candidates[next_index].to(device)
        else:
            m = self._num_base_candidates
            features, candidates = self._features.with_base_candidates(split_time(batch, 0), m, k, None)
            next_features, next_candidates = self._features.with_base_candidates(split_time(batch, 1), m, k, None)
            next_features = without_next_state(has_next, features, next_features)
            if candidates is not None and next_candidates is not None:
                next_candidates = without_next_state(has_next, candidates, next_candidates)
        elapsed = self.frame_table.frame_index
        features = self._features.critic_input(features, elapsed[index])
        next_features = self._features.critic_input(next_features, elapsed[next_index])
        return ChunkTransitions(
            features=features,
            next_features=next_features,
            actions=batch[ACTION][:, :k, : self._action_dim],  # a packing base pads actions to its own width
            chunk_reward=batch_rewards(batch, self.frame_table, config.reward_scheme, config.discount, k).to(device),
            has_next=has_next.to(device),
            mc_return=self.frame_table.mc_returns[index].to(device),
            base_candidates=candidates,
            next_base_candidates=next_candidates,
        )

    def _load_feature_cache(self, dataset: Any, base_folder: Path, preprocessor: Any) -> CachedFeatures:
        config = self._config
        settings = {
            "feature_source": self._features.source_name,
            "feature_dim": self._features.dim,
            "candidates": self._num_base_candidates,
            "chunk_length": config.critic_chunk_length,
            "seed": config.seed,
        }
        root = Path(dataset.root)
        cache_dir = Path(config.feature_cache_dir) if config.feature_cache_dir else default_cache_dir(root)
        settings_hash = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
        name = f"features_{Path(config.base_policy_path).name}_{settings_hash}"  # one file per base + settings
        return load_or_build(
            cache_dir,
            name,
            cache_fingerprint(base_folder, root, settings),
            self.frame_table.num_frames,
            lambda: self._extract_dataset_features(dataset, preprocessor),
            {"base_policy_path": config.base_policy_path, "dataset": str(root), "settings": settings},
        )

    @torch.no_grad()
    def _extract_dataset_features(self, dataset: Any, preprocessor: Any) -> tuple[Tensor, Tensor | None]:
        """Frozen features (T, F) [and base candidates (T, M, K, D)] of every frame, in frame order."""
        from torch.utils.data import DataLoader

        loader = DataLoader(dataset, batch_size=self._config.feature_cache_batch_size, shuffle=False, num_workers=0)
        generator = torch.Generator().manual_seed(self._config.seed or 0)
        features, candidates = [], []
        for batch in tqdm(loader, desc="jiti feature cache", unit="batch"):
            state_features, state_candidates = self._features.with_base_candidates(
                preprocessor(batch), self._num_base_candidates, self._config.critic_chunk_length, generator
            )
            features.append(state_features.cpu())
            if state_candidates is not None:
                candidates.append(state_candidates.cpu())
        return torch.cat(features), torch.cat(candidates) if candidates else None
