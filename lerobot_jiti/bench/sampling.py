"""`lerobot-jiti-bench sampling`: naive replication vs shared prefix for N candidates, and the critic's overhead."""

from __future__ import annotations

import tempfile
from pathlib import Path

import torch

from lerobot_jiti.bench.timing import median_ms
from lerobot_jiti.machine import machine_label

CANDIDATE_COUNTS = (1, 4, 8, 16)


def bench_sampling(repeats: int) -> dict:
    """Figures for a tiny offline SmolVLA with realistic token counts (2 cameras x 64 image tokens: 128 px
    images, 16 px patches, no pixel shuffle): for N = 1, 4, 8, 16 the decision latency of naive replication
    (the observation repeated N times through the whole model) vs the shared prefix (prefix once, KV cache
    expanded across N noises), and the critic's overhead on a non-intervening decision (scoring the default
    chunk) as a fraction of the base's own decision. Medians in milliseconds; ratios within the run."""
    from lerobot_jiti.critic.networks import EleganceCritic
    from lerobot_jiti.policies.jiti.base_loading import load_base_policy, load_processors
    from lerobot_jiti.sampling.flow_matching import NaiveReplicationSampler, SmolVLASharedPrefixSampler
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = build_tiny_smolvla(Path(tmp) / "smolvla", image_size=128, patch_size=16, scale_factor=1)
        base = load_base_policy(str(folder), None, "cpu")
        preprocessor, _ = load_processors(folder, device="cpu")
    raw = {
        "observation.state": torch.randn(1, 8),
        "observation.images.image": torch.rand(1, 3, 128, 128),
        "observation.images.image2": torch.rand(1, 3, 128, 128),
        "task": ["pick up the ketchup and place it in the basket"],
    }
    batch = preprocessor(raw)
    shared = SmolVLASharedPrefixSampler(base)
    naive = NaiveReplicationSampler(base)
    critic = EleganceCritic(shared.feature_dim, shared.action_dim, chunk_length=10).eval()
    image_tokens = base.model.vlm_with_expert.get_vlm_model().vision_model.embeddings.num_patches // (
        base.model.vlm_with_expert.config.scale_factor**2
    )

    results: dict = {
        "benchmark": "sampling",
        "model": "tiny SmolVLA (random weights, offline)",
        "num_parameters": sum(p.numel() for p in base.parameters()),
        "image_tokens_per_camera": int(image_tokens),
        "cameras": 2,
        "chunk_size": base.config.chunk_size,
        "flow_steps": base.config.num_steps,
        "repeats": repeats,
        "machine": machine_label(),
        "torch_threads": torch.get_num_threads(),
        "naive_ms": {},
        "shared_prefix_ms": {},
        "naive_over_shared": {},
    }
    with torch.inference_mode():
        for num in CANDIDATE_COUNTS:
            noise = torch.randn(1, num, *shared.noise_shape)
            naive_ms = median_ms(lambda noise=noise: naive.decode(naive.encode(batch), noise), repeats)
            shared_ms = median_ms(lambda noise=noise: shared.decode(shared.encode(batch), noise), repeats)
            results["naive_ms"][str(num)] = round(naive_ms, 3)
            results["shared_prefix_ms"][str(num)] = round(shared_ms, 3)
            results["naive_over_shared"][str(num)] = round(naive_ms / shared_ms, 3)

        default_noise = torch.randn(1, *shared.noise_shape)

        def base_decision():
            return shared.decode_default(shared.encode(batch), default_noise)

        encoding = shared.encode(batch)
        default = shared.decode_default(encoding, default_noise).unsqueeze(1)
        base_ms = median_ms(base_decision, repeats)
        critic_ms = median_ms(lambda: critic.score(encoding.features, default), repeats * 5)
    results["base_decision_ms"] = round(base_ms, 3)
    results["critic_default_chunk_ms"] = round(critic_ms, 4)
    results["critic_overhead_fraction_of_base_decision"] = round(critic_ms / base_ms, 5)
    return results
