"""What critic training reads from the dataset, and how LeRobot training batches become chunk transitions.

`lerobot-train` hands the policy the dataset's metadata at construction and batches shaped by the config's
delta indices: every `observation.*` key (B, 2, ...) for s_t and s_{t+K}, `action` (B, K, D), `next.reward`
(B, K), and `*_is_pad` masks where a delta runs past the episode end. Per-frame quantities that need the whole
episode (Monte-Carlo returns, the binary reward) are computed once here from the dataset's columns and looked
up by each sample's global frame `index`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType
from lerobot.utils.constants import ACTION, REWARD
from torch import Tensor

from lerobot_jiti.critic.returns import binary_rewards, chunk_rewards, monte_carlo_returns

logger = logging.getLogger(__name__)

ANNOTATION_HINT = (
    "label elegant segments in the browser with `lerobot-jiti-annotator --dataset.repo_id=...` and export, or "
    "write the reward column from a segments file with `lerobot-jiti-annotate` (both write a new dataset copy "
    "with `next.reward`), or train with --policy.reward_scheme=binary --policy.binary_success_key=<column>"
)


@dataclass
class FrameTable:
    """Per-frame quantities for every frame of the dataset, indexed by global frame index.

    Attributes:
        rewards: (T,) rewards under the configured scheme.
        mc_returns: (T,) Monte-Carlo returns V_mu(s_t).
        episode_index: (T,) episode of each frame.
        frame_index: (T,) each frame's step in its episode (0 at its first frame): the critic's elapsed time.
        actions: (T, D) raw (unnormalized) actions.
    """

    rewards: Tensor
    mc_returns: Tensor
    episode_index: Tensor
    frame_index: Tensor
    actions: Tensor

    @property
    def num_frames(self) -> int:
        return int(self.rewards.shape[0])


def check_dataset(dataset_meta: Any, reward_scheme: str, binary_success_key: str | None, chunk_length: int) -> None:
    """Refuse datasets critic training cannot use, saying what to do instead."""
    features = dataset_meta.features
    where = f"dataset {dataset_meta.repo_id!r} ({dataset_meta.root})"
    if reward_scheme == "segment" and REWARD not in features:
        raise ValueError(f"{where} has no `{REWARD}` column, which --policy.reward_scheme=segment needs: {ANNOTATION_HINT}")
    if reward_scheme == "binary":
        key = binary_success_key or REWARD
        if key not in features:
            raise ValueError(
                f"{where} has no `{key}` column to tell successful episodes for --policy.reward_scheme=binary: "
                + (f"check --policy.binary_success_key={binary_success_key}" if binary_success_key else ANNOTATION_HINT)
            )
    lengths = np.asarray(dataset_meta.episodes["length"])
    episodes = np.asarray(dataset_meta.episodes["episode_index"])
    too_short = episodes[lengths <= chunk_length]
    if len(too_short):
        raise ValueError(
            f"{len(too_short)} episode(s) of {where} have at most K={chunk_length} frames (e.g. episode "
            f"{int(too_short[0])} with {int(lengths[lengths <= chunk_length][0])}), so they hold no complete chunk "
            f"transition: use a smaller --policy.critic_chunk_length, or remove those episodes "
            "(lerobot-edit-dataset --operation.type=delete_episodes)"
        )


def check_base_trains_a_critic(base_preprocessor: Any, feature_cache: bool) -> None:
    """Refuse critic training without the feature cache over a base whose preprocessor packs frames.

    Critic training reads s_t and s_{t+K} from one lerobot-train batch (the delta indices stack them on a time
    axis). GR00T N1.7's preprocessor packs every frame of a camera into one video clip for its VLM, so the jiti
    preprocessor hands it s_t alone (`processor_jiti.CurrentFrameStep`, put in front of exactly the preprocessors
    `packs_frames` names) and s_{t+K}'s features must come from the feature cache, which encodes every dataset
    frame on its own.
    """
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiSettingsError
    from lerobot_jiti.policies.jiti.processor_jiti import packs_frames

    if packs_frames(base_preprocessor) and not feature_cache:
        raise JitiSettingsError(
            "training a critic on a GR00T N1.7 base needs the feature cache (--policy.feature_cache=true): its "
            "preprocessor packs a camera's frames into one video clip, so a training batch's s_t and s_{t+K} cannot "
            "be encoded apart on the fly; the cache encodes every dataset frame on its own"
        )


def check_dataset_fits_base(dataset_meta: Any, base_config: Any) -> None:
    """Refuse a dataset whose action or non-image observations differ in size from what the base reads and
    writes: the frozen base could not encode its frames, nor the critic score its chunks (a tensor-size error
    from deep inside the base otherwise)."""
    features = dataset_meta.features
    where = f"dataset {dataset_meta.repo_id!r} ({dataset_meta.root})"
    expected = {**base_config.input_features, **base_config.output_features}
    for key, feature in expected.items():
        if feature.type is FeatureType.VISUAL:  # stored as (H, W, C) and resized by the processors: not compared
            continue
        if key not in features:
            raise ValueError(f"{where} has no `{key}`, which the base policy reads: record it, or wrap a base "
                             "trained on this dataset's features")
        size, base_size = int(np.prod(features[key]["shape"])), int(np.prod(feature.shape))
        if size != base_size:
            raise ValueError(f"{where} has {size} values of `{key}` per frame, the base policy {base_size}: train the "
                             "critic on data with the base's robot and features, or wrap a base trained on this dataset")


def read_frame_table(dataset: Any, reward_scheme: str, binary_success_key: str | None, discount: float) -> FrameTable:
    """Read rewards, episodes and actions of every frame of a LeRobotDataset; compute rewards and MC returns."""
    columns = [ACTION, "episode_index", "frame_index", "index"]
    for key in (REWARD, binary_success_key):
        if key and key in dataset.hf_dataset.column_names:
            columns.append(key)
    table = dataset.hf_dataset.select_columns(columns).with_format("numpy")
    index = np.asarray(table["index"]).astype(np.int64)
    if not np.array_equal(index, np.arange(len(index))):
        raise ValueError(
            f"dataset {dataset.repo_id!r} frame indices are not 0..{len(index) - 1} in order; "
            "re-save it with LeRobot's dataset tools"
        )
    episode_index = np.asarray(table["episode_index"]).astype(np.int64)
    frame_index = np.asarray(table["frame_index"]).astype(np.int64)
    actions = torch.from_numpy(np.asarray(table[ACTION], dtype=np.float32))
    if reward_scheme == "segment":
        rewards = np.asarray(table[REWARD], dtype=np.float32).reshape(-1)
    else:
        flag = np.asarray(table[binary_success_key or REWARD], dtype=np.float32).reshape(-1)
        is_last = np.ones(len(episode_index), dtype=bool)
        is_last[:-1] = episode_index[1:] != episode_index[:-1]
        if binary_success_key:
            successful = {int(e) for e in episode_index[is_last & (flag > 0)]}
        else:
            successful = {int(e) for e in np.unique(episode_index[flag > 0])}
        rewards = binary_rewards(episode_index, successful)
        logger.info("Binary rewards: %d successful episodes of %d", len(successful), len(np.unique(episode_index)))
    if not np.isfinite(rewards).all():
        raise ValueError(f"dataset {dataset.repo_id!r} has non-finite rewards; fix its `{REWARD}` column")
    returns = monte_carlo_returns(rewards, episode_index, discount)
    return FrameTable(
        rewards=torch.from_numpy(rewards),
        mc_returns=torch.from_numpy(returns),
        episode_index=torch.from_numpy(episode_index),
        frame_index=torch.from_numpy(frame_index),
        actions=actions,
    )


def chunk_action_box(normalized_actions: Tensor, chunk_length: int) -> tuple[Tensor, Tensor]:
    """(K, D) box of normalized chunks: every row spans the per-dimension min..max of the dataset's actions."""
    low = normalized_actions.amin(dim=0).expand(chunk_length, -1).clone()
    high = normalized_actions.amax(dim=0).expand(chunk_length, -1).clone()
    return low, high


def split_time(batch: dict[str, Any], position: int) -> dict[str, Any]:
    """The single-time-step observation batch at delta `position` (0: s_t, 1: s_{t+K}).

    Keys with a time dimension are exactly those LeRobot gave an `_is_pad` mask; other keys (task strings,
    language tokens the preprocessor added) are shared by both ends.
    """
    out: dict[str, Any] = {}
    for key, value in batch.items():
        if key.endswith("_is_pad") or key == ACTION or key.startswith("next."):
            continue
        if f"{key}_is_pad" in batch and isinstance(value, Tensor):
            out[key] = value[:, position]
        else:
            out[key] = value
    return out


def next_state_mask(batch: dict[str, Any]) -> Tensor:
    """(B,) True where s_{t+K} lies inside the episode (any observation key's padding mask tells)."""
    for key, value in batch.items():
        if key.startswith("observation.") and key.endswith("_is_pad"):
            return ~value[:, 1].bool()
    raise ValueError(
        "the training batch has no observation padding masks: the dataset must be loaded with the jiti "
        "config's delta indices (lerobot-train does this), so that it holds s_t and s_{t+K}"
    )


def batch_rewards(batch: dict[str, Any], table: FrameTable, reward_scheme: str, discount: float, k: int) -> Tensor:
    """(B,) chunk rewards R_t: from the batch's `next.reward` rows (segment) or the binary table."""
    if reward_scheme == "segment":
        if REWARD not in batch:
            raise ValueError(f"the training batch has no `{REWARD}`: {ANNOTATION_HINT}")
        rewards = batch[REWARD].float()
        if rewards.ndim == 1:
            rewards = rewards.unsqueeze(1)
        return chunk_rewards(rewards, batch.get(f"{REWARD}_is_pad"), discount)
    index = batch["index"].long().cpu()
    rows = index.unsqueeze(1) + torch.arange(k)
    # rows past the dataset's last frame are masked before they are clamped for the lookup: clamped first, the
    # final episode's last frame (its success reward) counted once for every row past the end
    inside = rows < table.num_frames
    rows = rows.clamp(max=table.num_frames - 1)
    same_episode = inside & (table.episode_index[rows] == table.episode_index[index].unsqueeze(1))
    return chunk_rewards(table.rewards[rows], ~same_episode, discount).to(batch[ACTION].device)


def without_next_state(has_next: Tensor, current: Tensor, following: Tensor) -> Tensor:
    """`following` (B, ...) where s_{t+K} exists, else `current`: a chunk that ends its episode has no next
    state, and both training paths (feature cache and live base) then use s_t's own values in its place (the
    TD target masks them out; the CQL term over next-state actions sees the same thing either way)."""
    keep = has_next.to(following.device).reshape(-1, *([1] * (following.ndim - 1)))
    return torch.where(keep, following, current)


def batch_frame_index(batch: dict[str, Any], table: FrameTable) -> Tensor:
    """(B,) global frame indices of s_t, checked against the table the critic was prepared with."""
    if "index" not in batch:
        raise ValueError("the training batch has no `index` key: train from a LeRobotDataset (lerobot-train)")
    index = batch["index"].long().cpu().reshape(-1)
    if int(index.max()) >= table.num_frames:
        raise ValueError(
            f"frame index {int(index.max())} is outside the {table.num_frames} frames the critic was prepared "
            "for: the dataset changed since the policy was built"
        )
    return index
