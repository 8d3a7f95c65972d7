"""GR00T N1.7 sampler: the Qwen3-VL backbone runs once per decision, the flow-matching DiT denoises N noises in one
batch.

GR00T N1.7 (LeRobot's `groot`) encodes the images and the instruction with its Qwen3-VL backbone, projects those
tokens through the action head's VL LayerNorm and self-attention, embeds the state, and then integrates a velocity
field (a DiT cross-attending to the tokens) from Gaussian noise over `num_inference_timesteps` Euler steps. The
sampler runs everything before the integration once (`encode`) and the integration for the N candidates in one
batch against the tokens repeated N times (`decode`). The integration is LeRobot's own
`get_action_with_features`; the candidates' noises reach it through `lerobot_compat.groot_actions_from_noise`
(LeRobot draws the noise inside the loop and has no argument for it). The projected backbone tokens, mean-pooled
over the attended ones, are the critic's state features.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any

import torch
from lerobot.policies.groot.modeling_groot import GrootPolicy
from torch import Tensor
from transformers.feature_extraction_utils import BatchFeature

from lerobot_jiti.lerobot_compat import (
    groot_actions_from_noise,
    groot_encode_features,
    groot_executed_steps,
    groot_inputs,
    groot_model,
    groot_prediction_horizon,
)
from lerobot_jiti.sampling.base import CandidateSampler, Encoding
from lerobot_jiti.sampling.flow_matching import pool_valid_tokens, refuse_real_time_chunking


class GrootSharedBackboneSampler(CandidateSampler):
    """GR00T N1.7: one backbone pass per decision, N noises through the action head's denoising loop at once."""

    name = "shared_prefix"
    provides_features = True

    def __init__(self, base: GrootPolicy):
        super().__init__(base)
        refuse_real_time_chunking(base)
        if base.config.use_relative_actions:
            raise ValueError(
                "the GR00T base predicts actions relative to the state it observed (use_relative_actions=true); "
                "LeRobot's own GrootPolicy.select_action refuses to queue such chunks, because each queued action "
                "would be decoded against a newer state, and jiti executes queued chunks the same way. Wrap a GR00T "
                "checkpoint with absolute actions"
            )
        self._model = groot_model(base)
        self._head = self._model.action_head

    @property
    def n_action_steps(self) -> int:
        # GrootPolicy executes fewer rows than n_action_steps when the checkpoint's horizons are shorter
        return groot_executed_steps(self.base)

    @property
    def noise_shape(self) -> tuple[int, int]:
        # the action head denoises its own horizon and padded action width (N1.7: 40 x 132)
        return int(self._head.action_horizon), int(self._head.action_dim)

    @property
    def feature_dim(self) -> int:
        return int(self._model.config.backbone_embedding_dim)

    def _autocast(self, device: torch.device) -> AbstractContextManager:
        # predict_action_chunk runs the model under bf16 autocast when the config asks for it; so does the sampler
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=bool(self.base.config.use_bf16))

    def encode(self, batch: dict[str, Any]) -> Encoding:
        device = self._model.device
        with torch.no_grad(), self._autocast(device):
            backbone_inputs, action_inputs = self._model.prepare_input(groot_inputs(self.base, batch))
            backbone_output = self._model.backbone(backbone_inputs)
            encoded = groot_encode_features(self._head, backbone_output, action_inputs)
        attention_mask = backbone_output["backbone_attention_mask"]
        return Encoding(
            batch_size=int(attention_mask.shape[0]),
            features=pool_valid_tokens(encoded["backbone_features"], attention_mask),
            state={
                "backbone_features": encoded["backbone_features"],  # (B, L, E) projected backbone tokens
                "state_features": encoded["state_features"],  # (B, 1, E') state embedding
                "embodiment_id": action_inputs["embodiment_id"],  # (B,)
                "backbone_attention_mask": attention_mask,  # (B, L) bool
                "image_mask": backbone_output["image_mask"],  # (B, L) bool, the image tokens
            },
        )

    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        self._check_noise(encoding, noise)
        batch_size, num = noise.shape[:2]
        state = {key: value.repeat_interleave(num, dim=0) for key, value in encoding.state.items()}
        device = state["backbone_features"].device
        with torch.no_grad(), self._autocast(device):
            actions = groot_actions_from_noise(
                self._head,
                noise.flatten(0, 1).to(device),
                backbone_features=state["backbone_features"],
                state_features=state["state_features"],
                embodiment_id=state["embodiment_id"],
                backbone_output=BatchFeature(data={"backbone_attention_mask": state["backbone_attention_mask"],
                                                   "image_mask": state["image_mask"]}),
                action_input=BatchFeature(data={}),
            )
        horizon = min(groot_prediction_horizon(self.base, actions), self.n_action_steps)
        actions = actions[:, :horizon, : self.action_dim].float()
        return actions.reshape(batch_size, num, *actions.shape[1:])
