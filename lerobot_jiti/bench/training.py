"""`lerobot-jiti-bench training`: critic update steps per second with and without the feature cache.

One critic update is what `lerobot-train` does per step for `--policy.type=jiti`: `policy.forward(batch)`
(frozen features of s_t and s_{t+K} + the Cal-QL loss), backward, optimizer step, soft target update. The
batch is preprocessed once beforehand, so the figures isolate the update from data loading (which the cache
does not change).

Bases (random weights, built offline): `tiny`, the sampling benchmark's tiny SmolVLA (2 cameras x 64 image
tokens at 128 px, 4-layer 64-wide LM), on 4 episodes x 40 frames; `smolvla`, the real SmolVLA's dimensions
(SigLIP 768 x 12 layers at 512 px, a 960-wide 16-layer LM, ~356 M parameters without the vocabulary), on
2 episodes x 12 frames, so the uncached cost is that of a real SmolVLA (slow on a CPU: ~3 s per frame).
`--base pi05` / `pi0`: LeRobot's pi0.5 / pi0 at tiny sizes (2 cameras x 64 image tokens at 128 px), on 4 x 40
frames; their published sizes are not offered here: one uncached update runs 2 x batch prefix passes of a 3.5 B
model, an hour on a laptop CPU.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

from lerobot_jiti.bench.timing import median_ms
from lerobot_jiti.machine import machine_label


BASE_SIZES = {
    # base size: (build_tiny_smolvla kwargs, episodes, frames per episode, image size)
    "tiny": ({"image_size": 128, "patch_size": 16, "scale_factor": 1}, 4, 40, 128),
    "smolvla": ({"vlm_size": "smolvla"}, 2, 12, 512),
}


def check_base(base: str, base_size: str) -> None:
    """Refuse a pi0 / pi0.5 base at other than tiny sizes (see the module docstring)."""
    if base != "smolvla" and base_size != "tiny":
        raise ValueError(f"--base {base} is benchmarked at tiny sizes only (--base_size tiny): one uncached update "
                         "at its published size runs 2 x batch prefix passes of a 3.5 B model")


def bench_training(repeats: int, batch_size: int, base_size: str = "tiny", device: str = "cpu",
                   base: str = "smolvla") -> dict:
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from torch.utils.data import DataLoader

    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
    from lerobot_jiti.policies.jiti.processor_jiti import make_jiti_pre_post_processors
    from lerobot_jiti.testing.synthetic_dataset import build_reward_dataset
    from lerobot_jiti.testing.tiny_pi.build import build_tiny_pi
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    check_base(base, base_size)
    torch.manual_seed(0)
    base_kwargs, episodes, frames, image_size = BASE_SIZES[base_size]
    name = {"smolvla": "SmolVLA", "pi05": "pi0.5", "pi0": "pi0"}[base]
    results: dict = {
        "benchmark": "training",
        "base": base,
        "base_size": base_size,
        "model": f"{name} base, {base_size} dimensions (random weights, offline), 2 cameras x 64 image tokens",
        "device": device,
        "critic_chunk_length": 10,
        "batch_size": batch_size,
        "repeats": repeats,
        "machine": machine_label(),
        "torch_threads": torch.get_num_threads(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        if base == "smolvla":
            base_folder = build_tiny_smolvla(Path(tmp) / "smolvla", **base_kwargs)
        else:
            base_folder = build_tiny_pi(Path(tmp) / base, kind=base, image_size=image_size)
        root = build_reward_dataset(
            Path(tmp) / "dataset", num_episodes=episodes, episode_length=frames, image_size=image_size
        )
        meta = LeRobotDatasetMetadata("local/jiti_synthetic", root=root)
        for cached in (True, False):
            config = JitiConfig(base_policy_path=str(base_folder), device=device, seed=0, feature_cache=cached,
                                feature_cache_dir=str(Path(tmp) / "cache"))
            start = time.perf_counter()
            policy = JitiPolicy(config, dataset_meta=meta)
            setup_s = time.perf_counter() - start
            data = LeRobotDataset(meta.repo_id, root=root, delta_timestamps=resolve_delta_timestamps(config, meta))
            loader = DataLoader(data, batch_size=batch_size, shuffle=True, generator=torch.Generator().manual_seed(0))
            preprocessor, _ = make_jiti_pre_post_processors(config)
            batch = preprocessor(next(iter(loader)))
            results["num_parameters_base"] = sum(p.numel() for p in policy.base.parameters())
            optimizer = config.get_optimizer_preset().build(policy.get_optim_params())
            policy.train()

            def step(policy=policy, batch=batch, optimizer=optimizer):
                loss, _ = policy.forward(batch)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                policy.update()

            step_ms = median_ms(step, repeats, warmup=1)
            name = "cached" if cached else "uncached"
            results[f"{name}_step_ms"] = round(step_ms, 3)
            results[f"{name}_steps_per_s"] = round(1000.0 / step_ms, 2)
            results[f"{name}_setup_s"] = round(setup_s, 2)
        results["num_frames"] = meta.total_frames
    results["cache_speedup"] = round(results["uncached_step_ms"] / results["cached_step_ms"], 2)
    return results
