"""A tiny local LeRobotDataset with segment rewards, for tests and benchmarks of critic training (no Hub).

Episodes follow a noisy straight-line reach; every other episode is "elegant" and carries one rewarded
window of `segment_length` frames (reward 1) near its end, all other frames reward 0, mirroring the layout
of the paper's Elegance-Enriched data. Features match the tiny SmolVLA of `tiny_smolvla.py` (8-D state,
7-D action, cameras `image`/`image2`) unless told otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def build_reward_dataset(
    root: Path,
    *,
    repo_id: str = "local/jiti_synthetic",
    num_episodes: int = 4,
    episode_length: int = 24,
    segment_length: int = 5,
    state_dim: int = 8,
    action_dim: int = 7,
    camera_names: tuple[str, ...] = ("image", "image2"),
    image_size: int = 32,
    with_reward: bool = True,
    fps: int = 10,
    seed: int = 0,
) -> Path:
    """Write the dataset to `root` (must not exist) and return it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features: dict = {
        "observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (action_dim,), "names": None},
    }
    for name in camera_names:
        features[f"observation.images.{name}"] = {
            "dtype": "image",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channel"],
        }
    if with_reward:
        features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    dataset = LeRobotDataset.create(repo_id, fps=fps, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(seed)
    for episode in range(num_episodes):
        elegant = episode % 2 == 0
        goal = rng.uniform(-1, 1, size=state_dim).astype(np.float32)
        state = rng.uniform(-1, 1, size=state_dim).astype(np.float32)
        window_start = episode_length - segment_length - 2
        for t in range(episode_length):
            action = np.zeros(action_dim, dtype=np.float32)
            step = (goal - state)[:action_dim] * 0.2
            action[: len(step)] = step
            action += rng.normal(0, 0.02 if elegant else 0.3, size=action_dim).astype(np.float32)
            frame = {"observation.state": state.copy(), "action": action, "task": "reach the red target"}
            for name in camera_names:
                frame[f"observation.images.{name}"] = rng.integers(0, 255, (image_size, image_size, 3), dtype=np.uint8)
            if with_reward:
                rewarded = elegant and window_start <= t < window_start + segment_length
                frame["next.reward"] = np.array([1.0 if rewarded else 0.0], dtype=np.float32)
            dataset.add_frame(frame)
            state[: min(action_dim, state_dim)] += action[: min(action_dim, state_dim)]
        dataset.save_episode()
    dataset.finalize()
    return Path(root)
