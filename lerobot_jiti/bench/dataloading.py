"""`lerobot-jiti-bench dataloading`: time per training sample, LeRobot's dataset reader vs in-memory columns.

The samples are what `lerobot-train` asks a LeRobotDataset for when it trains a diffusion policy with
n_obs_steps = 2 and horizon = 16 (2 observation rows + 16 action rows per sample), read once with LeRobot's
own `DatasetReader` and once with `lerobot-jiti-train`'s `InMemoryColumnsReader`, from the same dataset and
at the same random indices. On `--dataset.root` (any local LeRobot dataset), or by default on a synthetic
state-only dataset built in a temporary folder (so the benchmark runs offline on a fresh machine).
"""

from __future__ import annotations

import random
import tempfile
from pathlib import Path

from lerobot_jiti.bench.timing import median_ms
from lerobot_jiti.machine import machine_label

#: random items read per timed pass (the sub-command's default, and what `bench all` reads)
DEFAULT_SAMPLES = 200


def _delta_timestamps(features: dict, fps: float) -> dict[str, list[float]]:
    """Diffusion's windows (n_obs_steps 2, horizon 16) over the dataset's state-like keys and its action."""
    observation = [-1 / fps, 0.0]
    deltas = {key: observation for key in features if key.startswith("observation.") and "image" not in key}
    deltas["action"] = [t / fps for t in range(-1, 15)]
    return deltas


def bench_dataloading(samples: int, repeats: int, dataset_root: Path | None = None) -> dict:
    """Median ms per sample (over `repeats` passes of `samples` random items) for both readers, and the ratio."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.dataset_reader import DatasetReader
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_jiti.data.in_memory_columns import read_from_memory

    with tempfile.TemporaryDirectory(prefix="lerobot_jiti_bench_data_") as scratch:
        if dataset_root is None:
            from lerobot_jiti.testing.synthetic_dataset import build_reward_dataset

            dataset_root = build_reward_dataset(Path(scratch) / "state_only", num_episodes=20, episode_length=100,
                                                camera_names=(), repo_id="local/bench_state_only")
            source = "synthetic state-only dataset (20 episodes x 100 frames, 8-D state, 7-D action)"
        else:
            source = str(dataset_root)
        meta = LeRobotDatasetMetadata("local/bench", root=dataset_root)
        deltas = _delta_timestamps(meta.features, meta.fps)
        dataset = LeRobotDataset("local/bench", root=dataset_root, delta_timestamps=deltas)
        indices = random.Random(0).sample(range(len(dataset)), min(samples, len(dataset)))

        def read_all() -> None:
            for index in indices:
                dataset[index]

        if type(dataset.reader) is not DatasetReader:
            raise RuntimeError("LeRobot's DatasetReader is replaced in this process (lerobot-jiti-train's install()); "
                               "run the benchmark in a fresh process")
        lerobot_ms = median_ms(read_all, repeats, warmup=1) / len(indices)
        read_from_memory(dataset.reader)  # the same reader object, its queries from memory
        in_memory_ms = median_ms(read_all, repeats, warmup=1) / len(indices)
        frames = len(dataset)
    return {
        "benchmark": "dataloading",
        "machine": machine_label(),
        "dataset": source,
        "frames": frames,
        "delta_keys": {key: len(values) for key, values in deltas.items()},
        "samples": len(indices),
        "repeats": repeats,
        "lerobot_reader_ms_per_sample": lerobot_ms,
        "in_memory_columns_ms_per_sample": in_memory_ms,
        "speedup": lerobot_ms / in_memory_ms,
    }
