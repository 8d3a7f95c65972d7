"""Diffusion Policy sampler: encode the observation history once, denoise N noises against it.

The global conditioning vector (image features + state over `n_obs_steps`) is computed once per decision,
repeated N times, and fed to the U-Net sampling loop; it doubles as the critic's state features.
DDPM adds per-step noise from torch's RNG inside the scheduler: with the same RNG state, candidate 0 equals
the base's own chunk because the default chunk is always decoded alone, before the other candidates. That noise
is not drawn from jiti's per-episode streams (the scheduler takes one generator for the whole batch), so a DDPM
base's episodes are the same across runs only with the same batch layout and RNG history; a warning says so.
DDIM (`noise_scheduler_type=DDIM`) is deterministic given the initial noise, which the streams do give.
"""

from __future__ import annotations

import logging
from collections import deque
from typing import Any

import torch
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from lerobot.policies.utils import populate_queues
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE
from torch import Tensor

from lerobot_jiti.lerobot_compat import diffusion_global_conditioning, diffusion_global_conditioning_dim
from lerobot_jiti.sampling.base import CandidateSampler, Encoding

logger = logging.getLogger(__name__)


class DiffusionSampler(CandidateSampler):
    """Shared observation encoding for LeRobot's DiffusionPolicy."""

    name = "diffusion"
    provides_features = True

    def __init__(self, base: DiffusionPolicy):
        super().__init__(base)
        if base.config.noise_scheduler_type == "DDPM":
            logger.warning(
                "This diffusion base samples with DDPM, whose per-step noise comes from torch's global RNG, not from "
                "jiti's per-episode noise streams: an episode's candidates (and paired comparisons between runs) "
                "repeat only with the same batch layout and RNG history. A DDIM base (noise_scheduler_type=DDIM) "
                "is deterministic given the streams' initial noise."
            )
        self.reset()

    @property
    def noise_shape(self) -> tuple[int, int]:
        return int(self.base.config.horizon), self.action_dim

    @property
    def feature_dim(self) -> int:
        """Size of the U-Net's global conditioning (what `encode` returns as features)."""
        return diffusion_global_conditioning_dim(self.base)

    def reset(self) -> None:
        super().reset()
        config = self.base.config
        self._history: dict[str, deque] = {OBS_STATE: deque(maxlen=config.n_obs_steps)}
        if config.image_features:
            self._history[OBS_IMAGES] = deque(maxlen=config.n_obs_steps)
        if config.env_state_feature:
            self._history["observation.environment_state"] = deque(maxlen=config.n_obs_steps)

    def observe(self, batch: dict[str, Any]) -> dict[str, Any]:
        batch = {k: v for k, v in batch.items() if k != ACTION}
        if self.base.config.image_features:
            batch[OBS_IMAGES] = torch.stack([batch[key] for key in self.base.config.image_features], dim=-4)
        self._history = populate_queues(self._history, batch)
        return {key: torch.stack(list(queue), dim=1) for key, queue in self._history.items()}

    def encode_frame(self, batch: dict[str, Any]) -> Encoding:
        """The frame repeated over the `n_obs_steps` history, as at an episode's first step (LeRobot's own
        behaviour when its queues are empty). Frames later in an episode saw real history at inference: with
        n_obs_steps > 1 the training features approximate those."""
        batch = {k: v for k, v in batch.items() if k != ACTION}
        if self.base.config.image_features:
            batch[OBS_IMAGES] = torch.stack([batch[key] for key in self.base.config.image_features], dim=-4)
        steps = self.base.config.n_obs_steps
        stacked = {key: torch.stack([batch[key]] * steps, dim=1) for key in self._history}
        return self.encode(stacked)

    def encode(self, batch: dict[str, Any]) -> Encoding:
        global_cond = diffusion_global_conditioning(self.base, batch)
        return Encoding(batch_size=global_cond.shape[0], features=global_cond.float(), state={})

    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        self._check_noise(encoding, noise)
        batch_size, num = noise.shape[:2]
        global_cond = encoding.features.repeat_interleave(num, dim=0)
        diffusion = self.base.diffusion
        sample = diffusion.conditional_sample(
            batch_size * num, global_cond=global_cond, noise=noise.flatten(0, 1).to(global_cond.device)
        )
        start = self.base.config.n_obs_steps - 1
        chunks = sample[:, start : start + self.n_action_steps]
        return chunks.reshape(batch_size, num, *chunks.shape[1:])
