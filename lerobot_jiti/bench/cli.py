"""`lerobot-jiti-bench`: benchmark figures as one JSON object per sub-command (keys say what they measure).

    lerobot-jiti-bench sampling [--repeats R] [--output FILE]

`sampling` builds a tiny offline SmolVLA with realistic token counts (2 cameras x 64 image tokens: 128 px
images, 16 px patches, no pixel shuffle) and measures, for N = 1, 4, 8, 16 candidates, the decision latency
of naive replication (the observation repeated N times through the whole model) vs the shared prefix
(prefix once, KV cache expanded across N noises); and the critic's overhead on a non-intervening decision
(scoring the default chunk) as a fraction of the base policy's own decision. Times are medians in
milliseconds on this machine; ratios are computed within the run.
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

CANDIDATE_COUNTS = (1, 4, 8, 16)


def _median_ms(fn: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(samples)


def bench_sampling(repeats: int) -> dict:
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
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "torch_threads": torch.get_num_threads(),
        "naive_ms": {},
        "shared_prefix_ms": {},
        "naive_over_shared": {},
    }
    with torch.inference_mode():
        for num in CANDIDATE_COUNTS:
            noise = torch.randn(1, num, *shared.noise_shape)
            naive_ms = _median_ms(lambda noise=noise: naive.decode(naive.encode(batch), noise), repeats)
            shared_ms = _median_ms(lambda noise=noise: shared.decode(shared.encode(batch), noise), repeats)
            results["naive_ms"][str(num)] = round(naive_ms, 3)
            results["shared_prefix_ms"][str(num)] = round(shared_ms, 3)
            results["naive_over_shared"][str(num)] = round(naive_ms / shared_ms, 3)

        default_noise = torch.randn(1, *shared.noise_shape)

        def base_decision():
            return shared.decode_default(shared.encode(batch), default_noise)

        encoding = shared.encode(batch)
        default = shared.decode_default(encoding, default_noise).unsqueeze(1)
        base_ms = _median_ms(base_decision, repeats)
        critic_ms = _median_ms(lambda: critic.score(encoding.features, default), repeats * 5)
    results["base_decision_ms"] = round(base_ms, 3)
    results["critic_default_chunk_ms"] = round(critic_ms, 4)
    results["critic_overhead_fraction_of_base_decision"] = round(critic_ms / base_ms, 5)
    return results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="lerobot-jiti-bench",
        description="Measure lerobot-jiti's speed figures; each sub-command prints one JSON object.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sampling = sub.add_parser(
        "sampling",
        help="decision latency for N = 1, 4, 8, 16: naive replication vs shared prefix, and critic overhead",
    )
    sampling.add_argument("--repeats", type=int, default=10, help="timed repetitions per figure (median)")
    sampling.add_argument("--output", type=Path, default=None, help="also write the JSON to this file")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    result = bench_sampling(args.repeats)
    text = json.dumps(result, indent=2)
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
