"""Rewards and returns for K-step chunk transitions.

Reward convention (declared in `JitiConfig.reward_scheme`):

- rewards are per-frame values `r_t` (the dataset's `next.reward`, 1 inside an annotated elegant segment and
  0 elsewhere, or the `binary` variant: 1 on the last frame of successful episodes only);
- an episode's last frame is terminal: nothing is bootstrapped past it;
- a chunk transition (s_t, A_t = a[t..t+K-1], R_t, s_{t+K}) carries R_t = sum_{i<K} gamma^i r_{t+i} (rows past
  the episode end contribute nothing) and discounts its bootstrap by gamma^K;
- the Monte-Carlo return of the behaviour data, Cal-QL's calibration bound, uses the same discounting:
  V_mu(s_t) = sum_j gamma^{jK} R_{t+jK} = sum_{n>=0} gamma^n r_{t+n} within the episode. (Chunking changes
  which states are bootstrapped, not the value of a return: gamma^{jK} * gamma^i = gamma^{jK+i}.)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # torch is imported where a tensor is computed: the annotator reads returns without it
    from torch import Tensor

# gamma per environment step, the critic's default (`JitiConfig.discount`) and that of the annotator's curves.
DEFAULT_DISCOUNT = 0.98


def chunk_rewards(rewards: Tensor, is_pad: Tensor | None, discount: float) -> Tensor:
    """R_t = sum_i gamma^i r_{t+i} over the K rows of each chunk, padding rows excluded.

    Args:
        rewards: (B, K) per-frame rewards r_t .. r_{t+K-1}.
        is_pad: (B, K) True where the row lies past the episode end (LeRobot's `next.reward_is_pad`).
        discount: gamma per environment step.

    Returns:
        (B,) chunk rewards.
    """
    import torch

    if rewards.ndim != 2:
        raise ValueError(f"rewards must be shaped (B, K), got {tuple(rewards.shape)}")
    weights = discount ** torch.arange(rewards.shape[1], device=rewards.device, dtype=torch.float32)
    rewards = rewards.float()
    if is_pad is not None:
        rewards = rewards.masked_fill(is_pad.bool(), 0.0)
    return (rewards * weights).sum(dim=1)


def monte_carlo_returns(rewards: np.ndarray, episode_index: np.ndarray, discount: float) -> np.ndarray:
    """V_mu(s_t) = sum_{n>=0} gamma^n r_{t+n} within each episode, for every frame.

    Args:
        rewards: (T,) per-frame rewards in dataset order.
        episode_index: (T,) episode of each frame; frames of one episode must be contiguous and in order.
        discount: gamma per environment step.

    Returns:
        (T,) float32 returns.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    episode_index = np.asarray(episode_index)
    if rewards.shape != episode_index.shape or rewards.ndim != 1:
        raise ValueError("rewards and episode_index must be 1-D arrays of the same length")
    returns = np.zeros_like(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        if t == len(rewards) - 1 or episode_index[t + 1] != episode_index[t]:
            running = 0.0  # the episode's last frame: nothing after it
        running = rewards[t] + discount * running
        returns[t] = running
    return returns.astype(np.float32)


def binary_rewards(episode_index: np.ndarray, successful_episodes: set[int]) -> np.ndarray:
    """1 on the last frame of every successful episode, 0 elsewhere (the paper's binary-reward ablation)."""
    episode_index = np.asarray(episode_index)
    is_last = np.ones(len(episode_index), dtype=bool)
    is_last[:-1] = episode_index[1:] != episode_index[:-1]
    successful = np.isin(episode_index, np.fromiter(successful_episodes, dtype=episode_index.dtype))
    return (is_last & successful).astype(np.float32)
