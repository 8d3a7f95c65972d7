"""`lerobot-jiti-bench sampling`: naive replication vs shared prefix for N candidates, the critic's overhead, and
an intervening decision over the base's own decision; for SmolVLA, pi0.5 and pi0, tiny or at published sizes, and
GR00T N1.7, tiny."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import torch

from lerobot_jiti.bench.timing import median_ms
from lerobot_jiti.lerobot_compat import groot_model
from lerobot_jiti.machine import machine_label

BASES = ("smolvla", "pi05", "pi0", "groot")
#: bases benchmarked at tiny sizes only (no published-size offline build)
TINY_ONLY = ("groot",)
SIZES = ("tiny", "real")
CANDIDATE_COUNTS = (1, 4, 8, 16)
#: N of the intervening decision compared with the base decision (the paper's N)
INTERVENING_N = 8


def _build_base(base: str, size: str, folder: Path) -> tuple[Any, Any, int, int, str]:
    """(policy, preprocessor, image side, image tokens per camera, description) of a random-weight base with
    realistic token counts.

    Tiny SmolVLA: 128 px images, 16 px patches, no pixel shuffle (64 image tokens per camera); real SmolVLA:
    SmolVLM2-500M's dimensions (512 px, 64 tokens per camera). Tiny pi0 / pi0.5: `pi0_tiny` / `pi05_tiny` at 128 px
    (64 tokens per camera); real: LeRobot's own pi0 / pi0.5 at the published sizes (PaliGemma 2B + 300M expert,
    SigLIP So400m at 224 px: 256 tokens per camera, chunk 50, fp32). Tiny GR00T N1.7: LeRobot's `groot` over a tiny
    Qwen3-VL at 128 px (16 px patches merged 2 x 2: 16 tokens per camera), chunk 10.
    """
    from lerobot_jiti.policies.jiti.base_loading import load_base_policy, load_processors

    if base == "smolvla":
        from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

        kwargs = dict(image_size=128, patch_size=16, scale_factor=1) if size == "tiny" else dict(vlm_size="smolvla")
        built = build_tiny_smolvla(folder, **kwargs)
        policy = load_base_policy(str(built), None, "cpu")
        preprocessor, _ = load_processors(built, device="cpu")
        side = policy.config.resize_imgs_with_padding[0]
        vlm = policy.model.vlm_with_expert
        tokens = vlm.get_vlm_model().vision_model.embeddings.num_patches // vlm.config.scale_factor**2
        return policy, preprocessor, side, int(tokens), f"{size} SmolVLA (random weights, offline)"
    if base == "groot":
        from lerobot_jiti.testing.tiny_groot import make_tiny_groot

        side = 128
        policy, preprocessor, _ = make_tiny_groot(folder, image_size=side)
        policy.eval().requires_grad_(False)
        vision = groot_model(policy).backbone.model.config.vision_config
        tokens = (side // vision.patch_size) ** 2 // vision.spatial_merge_size**2
        return policy, preprocessor, side, tokens, "tiny GR00T N1.7 (LeRobot's class, random weights, offline)"
    from lerobot_jiti.testing.tiny_pi.build import make_pi_base

    side = 128 if size == "tiny" else 224
    policy, preprocessor, _ = make_pi_base(folder, kind=base, size=size, image_size=side)
    policy.eval().requires_grad_(False)
    name = {"pi05": "pi0.5", "pi0": "pi0"}[base]
    tokens = (side // policy.model.paligemma_with_expert.paligemma.config.vision_config.patch_size) ** 2
    return policy, preprocessor, side, tokens, f"{size} {name} (LeRobot's class, random weights, offline)"


def bench_sampling(repeats: int, base: str = "smolvla", size: str = "tiny",
                   candidate_counts: tuple[int, ...] = CANDIDATE_COUNTS) -> dict:
    """For each N: the decision latency of naive replication (the observation repeated N times through the whole
    model; for GR00T, whose `predict_action_chunk` takes no noise, its own call on the repeated batch) vs the shared
    prefix (prefix once, KV cache or backbone tokens expanded across N noises). Then the critic's overhead on a
    non-intervening decision (scoring the default chunk) and an intervening N = 8 decision (shared prefix, N chunks,
    critic scores them) as fractions / multiples of the base's own decision (prefix + one chunk). Medians in
    milliseconds; ratios within the run."""
    from lerobot_jiti.critic.networks import EleganceCritic
    from lerobot_jiti.sampling import make_sampler
    from lerobot_jiti.sampling.base import repeat_batch
    from lerobot_jiti.sampling.flow_matching import NaiveReplicationSampler

    if base not in BASES or size not in SIZES:
        raise ValueError(f"base must be one of {BASES} and size one of {SIZES}, got {base!r}, {size!r}")
    if base in TINY_ONLY and size != "tiny":
        raise ValueError(f"--base {base} is benchmarked at --size tiny only: no published-size {base} is built offline")
    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        policy, preprocessor, side, image_tokens, description = _build_base(base, size, Path(tmp) / base)
        raw = {
            "observation.state": torch.randn(1, 8),
            "observation.images.image": torch.rand(1, 3, side, side),
            "observation.images.image2": torch.rand(1, 3, side, side),
            "task": ["pick up the ketchup and place it in the basket"],
        }
        batch = preprocessor(raw)
    shared = make_sampler(policy, "shared_prefix", allow_fallback=False, perturbation_scale=0.0)
    if base == "groot":
        def naive_decision(noise: torch.Tensor) -> torch.Tensor:
            return policy.predict_action_chunk(repeat_batch(batch, noise.shape[1]))
    else:
        naive = NaiveReplicationSampler(policy)

        def naive_decision(noise: torch.Tensor) -> torch.Tensor:
            return naive.decode(naive.encode(batch), noise)
    critic = EleganceCritic(shared.feature_dim, shared.action_dim, chunk_length=10).eval()
    with torch.inference_mode():  # one encoding for the prefix size and the critic's timing (minutes at real size)
        encoding = shared.encode(batch)
    mask = encoding.state["backbone_attention_mask" if base == "groot" else "pad_masks"]
    prefix_tokens = int(mask.shape[1])

    results: dict = {
        "benchmark": "sampling",
        "base": base,
        "base_size": size,
        "model": description,
        "num_parameters": sum(p.numel() for p in policy.parameters()),
        "prefix_tokens": prefix_tokens,
        "image_tokens_per_camera": image_tokens,
        "cameras": 2,
        "image_side_px": side,
        "chunk_size": policy.config.chunk_size,
        "flow_steps": _flow_steps(policy),
        "repeats": repeats,
        "machine": machine_label(),
        "torch_threads": torch.get_num_threads(),
        "naive_ms": {},
        "shared_prefix_ms": {},
        "naive_over_shared": {},
    }
    # untimed calls before each figure; one at the published sizes, where a single pi0.5 call takes minutes on a CPU
    warmup = 2 if size == "tiny" else 1
    results["warmup_calls"] = warmup
    with torch.inference_mode():
        for num in candidate_counts:
            noise = torch.randn(1, num, *shared.noise_shape)
            naive_ms = median_ms(lambda noise=noise: naive_decision(noise), repeats, warmup)
            shared_ms = median_ms(lambda noise=noise: shared.decode(shared.encode(batch), noise), repeats, warmup)
            results["naive_ms"][str(num)] = round(naive_ms, 3)
            results["shared_prefix_ms"][str(num)] = round(shared_ms, 3)
            results["naive_over_shared"][str(num)] = round(naive_ms / shared_ms, 3)

        default_noise = torch.randn(1, *shared.noise_shape)
        candidate_noise = torch.randn(1, INTERVENING_N, *shared.noise_shape)

        def base_decision() -> torch.Tensor:
            return shared.decode_default(shared.encode(batch), default_noise)

        def intervening_decision() -> torch.Tensor:
            encoding = shared.encode(batch)
            candidates = shared.decode(encoding, candidate_noise)
            return candidates[0, critic.score(encoding.features, candidates).argmax(dim=1)[0]]

        default = shared.decode_default(encoding, default_noise).unsqueeze(1)
        base_ms = median_ms(base_decision, repeats, warmup)
        intervening_ms = median_ms(intervening_decision, repeats, warmup)
        critic_ms = median_ms(lambda: critic.score(encoding.features, default), repeats * 5)
    results["base_decision_ms"] = round(base_ms, 3)
    results["critic_default_chunk_ms"] = round(critic_ms, 4)
    results["critic_overhead_fraction_of_base_decision"] = round(critic_ms / base_ms, 5)
    results["intervening_n"] = INTERVENING_N
    results["intervening_decision_ms"] = round(intervening_ms, 3)
    results["intervening_over_base_decision"] = round(intervening_ms / base_ms, 3)
    return results


def _flow_steps(policy: Any) -> int:
    """The Euler steps of one chunk: SmolVLA `num_steps`, pi0 / pi0.5 `num_inference_steps`, GR00T its model's
    `num_inference_timesteps`."""
    if policy.config.type == "groot":
        return int(groot_model(policy).config.num_inference_timesteps)
    return int(getattr(policy.config, "num_steps", None) or policy.config.num_inference_steps)
