"""Flow-matching VLA samplers: SmolVLA, pi0 and pi0.5.

Shared prefix: the VLM prefix (SmolVLA: images, language, state; pi0: images, language; pi0.5: images and the
language prompt that carries the discretized state) is encoded ONCE and its KV cache is expanded across the N
noises (`DynamicCache.batch_repeat_interleave`); only the action expert's Euler loop runs N times wider. The
prefix hidden states of that same pass, mean-pooled over valid tokens, are the critic's state features: no extra
forward pass.

Naive replication (any base whose `predict_action_chunk` takes `noise=`): the observation is repeated N times
and the base samples all N in one batched call. It is the reference the shared-prefix samplers must match, and
the benchmark's baseline.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from lerobot.policies.common.flow_matching import euler_integrate
from lerobot.policies.common.vla_utils import prepare_attention_masks_4d
from lerobot.policies.pi0.modeling_pi0 import PI0Policy
from lerobot.policies.pi05.modeling_pi05 import PI05Policy
from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy, make_att_2d_masks
from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS
from torch import Tensor

from lerobot_jiti.lerobot_compat import (
    pi_preprocess_images,
    pi_use_eager_attention,
    smolvla_encode_pi_aloha_actions,
    smolvla_prepare_batch,
)
from lerobot_jiti.sampling.base import CandidateSampler, Encoding, repeat_batch


class FlowMatchingSampler(CandidateSampler):
    """What the flow-matching VLA samplers share: the noise they denoise."""

    @property
    def noise_shape(self) -> tuple[int, int]:
        # Flow-matching VLAs (SmolVLA, pi0, pi0.5) denoise padded chunks: chunk_size x max_action_dim.
        return int(self.base.config.chunk_size), int(self.base.config.max_action_dim)


class NaiveReplicationSampler(FlowMatchingSampler):
    """Repeat the observation N times and call the base's own `predict_action_chunk(batch, noise=...)`."""

    name = "naive"

    def encode(self, batch: dict[str, Any]) -> Encoding:
        batch_size = _batch_size(batch)
        return Encoding(batch_size=batch_size, features=None, state={"batch": batch})

    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        self._check_noise(encoding, noise)
        batch_size, num = noise.shape[:2]
        repeated = repeat_batch(encoding.state["batch"], num)
        chunks = self.base.predict_action_chunk(repeated, noise=noise.flatten(0, 1))
        chunks = chunks[:, : self.n_action_steps]
        return chunks.reshape(batch_size, num, *chunks.shape[1:])


class SmolVLASharedPrefixSampler(FlowMatchingSampler):
    """SmolVLA: one prefix pass per decision, N noises denoised against the expanded KV cache."""

    name = "shared_prefix"
    provides_features = True

    def __init__(self, base: SmolVLAPolicy):
        super().__init__(base)
        if not base.config.use_cache:
            raise ValueError(
                "the shared-prefix sampler needs the SmolVLA KV cache (base config use_cache=true); "
                "use --policy.sampler=naive for a base saved with use_cache=false"
            )

    @property
    def feature_dim(self) -> int:
        return int(self.base.model.vlm_with_expert.config.text_config.hidden_size)

    def encode(self, batch: dict[str, Any]) -> Encoding:
        policy: SmolVLAPolicy = self.base
        model = policy.model
        batch = smolvla_prepare_batch(policy, dict(batch))
        images, img_masks = policy.prepare_images(batch)
        state = policy.prepare_state(batch)
        lang_tokens = batch[OBS_LANGUAGE_TOKENS]
        lang_masks = batch[OBS_LANGUAGE_ATTENTION_MASK]
        prefix_embs, prefix_pad_masks, prefix_att_masks = model.embed_prefix(
            images, img_masks, lang_tokens, lang_masks, state=state
        )
        prefix_att_2d_masks = make_att_2d_masks(prefix_pad_masks, prefix_att_masks)
        prefix_position_ids = torch.cumsum(prefix_pad_masks, dim=1) - 1
        (prefix_out, _), past_key_values = model.vlm_with_expert.forward(
            attention_mask=prefix_att_2d_masks,
            position_ids=prefix_position_ids,
            past_key_values=None,
            inputs_embeds=[prefix_embs, None],
            use_cache=True,
        )
        return Encoding(
            batch_size=state.shape[0],
            features=pool_valid_tokens(prefix_out, prefix_pad_masks),
            state={"pad_masks": prefix_pad_masks, "cache": past_key_values},
        )

    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        self._check_noise(encoding, noise)
        policy: SmolVLAPolicy = self.base
        model = policy.model
        batch_size, num = noise.shape[:2]
        pad_masks = encoding.state["pad_masks"]
        cache = encoding.state["cache"]
        prefix_len = pad_masks.shape[1]
        if num > 1:
            cache = _repeat_cache(cache, num)
            pad_masks = pad_masks.repeat_interleave(num, dim=0)
        try:
            actions = euler_integrate(
                lambda x_t, t: model.denoise_step(
                    prefix_pad_masks=pad_masks, past_key_values=cache, x_t=x_t, timestep=t
                ),
                noise.flatten(0, 1).to(pad_masks.device),
                model.config.num_steps,
            )
        finally:
            # denoise_step crops the cache back to the prefix; make sure a failed call leaves it clean too.
            cache.crop(prefix_len)
        actions = actions[:, : self.n_action_steps, : self.action_dim]
        if policy.config.adapt_to_pi_aloha:
            actions = smolvla_encode_pi_aloha_actions(policy, actions)
        return actions.reshape(batch_size, num, *actions.shape[1:])


class PiSharedPrefixSampler(FlowMatchingSampler):
    """pi0 / pi0.5: one PaliGemma prefix pass per decision, N noises denoised by the action expert against the
    expanded KV cache. The steps are those of LeRobot's `predict_action_chunk` / `sample_actions`, split at the
    cache; pi0 also feeds the state to every denoising step (its suffix), pi0.5 has it in the prompt already."""

    name = "shared_prefix"
    provides_features = True

    def __init__(self, base: PI0Policy | PI05Policy):
        super().__init__(base)
        refuse_real_time_chunking(base)
        self._state_in_suffix = isinstance(base, PI0Policy)

    @property
    def feature_dim(self) -> int:
        return int(self.base.model.paligemma_with_expert.paligemma.config.text_config.hidden_size)

    def encode(self, batch: dict[str, Any]) -> Encoding:
        policy = self.base
        model = policy.model
        images, img_masks = pi_preprocess_images(policy, batch)
        tokens, masks = batch[OBS_LANGUAGE_TOKENS], batch[OBS_LANGUAGE_ATTENTION_MASK]
        prefix_embs, prefix_pad_masks, prefix_att_masks = model.embed_prefix(images, img_masks, tokens, masks)
        prefix_att_2d_masks = make_att_2d_masks(prefix_pad_masks, prefix_att_masks)
        prefix_position_ids = torch.cumsum(prefix_pad_masks, dim=1) - 1
        pi_use_eager_attention(model)
        (prefix_out, _), past_key_values = model.paligemma_with_expert.forward(
            attention_mask=prepare_attention_masks_4d(prefix_att_2d_masks),
            position_ids=prefix_position_ids,
            past_key_values=None,
            inputs_embeds=[prefix_embs, None],
            use_cache=True,
        )
        state = {"pad_masks": prefix_pad_masks, "cache": past_key_values}
        if self._state_in_suffix:
            state["robot_state"] = policy.prepare_state(batch)
        return Encoding(
            batch_size=tokens.shape[0], features=pool_valid_tokens(prefix_out, prefix_pad_masks), state=state
        )

    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        self._check_noise(encoding, noise)
        model = self.base.model
        batch_size, num = noise.shape[:2]
        pad_masks = encoding.state["pad_masks"]
        cache = encoding.state["cache"]
        robot_state = encoding.state.get("robot_state")
        if num > 1:
            cache = _repeat_cache(cache, num)
            pad_masks = pad_masks.repeat_interleave(num, dim=0)
            robot_state = None if robot_state is None else robot_state.repeat_interleave(num, dim=0)
        suffix_inputs = {} if robot_state is None else {"state": robot_state}
        # denoise_step works on a clone of the cache at every step, so the prefix cache is never extended.
        actions = euler_integrate(
            lambda x_t, t: model.denoise_step(
                prefix_pad_masks=pad_masks, past_key_values=cache, x_t=x_t, timestep=t, **suffix_inputs
            ),
            noise.flatten(0, 1).to(pad_masks.device),
            model.config.num_inference_steps,
        )
        actions = actions[:, : self.n_action_steps, : self.action_dim]
        return actions.reshape(batch_size, num, *actions.shape[1:])


def refuse_real_time_chunking(base: Any) -> None:
    """Raise if `base` blends each chunk into the previous one (real-time chunking): jiti scores and executes
    candidate chunks that each stand alone."""
    rtc = getattr(base.config, "rtc_config", None)
    if rtc is not None and rtc.enabled:
        raise ValueError(
            "the base policy has real-time chunking enabled (rtc_config.enabled=true), which blends each chunk "
            "into the previous one; jiti scores candidate chunks that each stand alone. Save the base with "
            "rtc_config.enabled=false (or none) to wrap it"
        )


def pool_valid_tokens(hidden: Tensor, pad_masks: Tensor) -> Tensor:
    """(B, F) float32: the mean of the prefix hidden states (B, T, F) over its valid (unpadded) tokens."""
    valid = pad_masks.unsqueeze(-1).to(hidden.dtype)
    return ((hidden * valid).sum(dim=1) / valid.sum(dim=1).clamp(min=1.0)).float()


def _repeat_cache(cache: Any, repeats: int) -> Any:
    """A copy of a transformers DynamicCache, every layer repeated `repeats` times along the batch.

    The layers are shallow-copied before `batch_repeat_interleave` (which rebinds, not mutates, the
    tensors), so the B-row cache stays intact for decoding the default chunk of later calls.
    """
    expanded = copy.copy(cache)
    expanded.layers = [copy.copy(layer) for layer in cache.layers]
    for layer in expanded.layers:
        layer.batch_repeat_interleave(repeats)
    return expanded


def _batch_size(batch: dict[str, Any]) -> int:
    for value in batch.values():
        if isinstance(value, Tensor) and value.ndim > 0:
            return int(value.shape[0])
    raise ValueError("the observation batch holds no tensor; cannot infer its batch size")
