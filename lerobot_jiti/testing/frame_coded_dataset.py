"""A tiny LeRobotDataset whose camera frames show their own (episode, frame) index, for frame-accuracy tests.

Every image is split into a top band of `FRAME_BITS` vertical stripes (bit i of the episode-relative frame
index, white = 1) and a bottom band of `EPISODE_BITS` stripes (the episode index). The stripes are wide and
black/white, so they survive lossy video coding: a browser test can draw the `<video>` element onto a canvas,
read the stripe centres and know exactly which frame of which episode is on screen. Cameras differ only in
the tint of their dark stripes (so screenshots tell them apart).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 128, 96
FRAME_BITS = 8
EPISODE_BITS = 4
CAMERA_TINTS = ((0, 0, 90), (90, 0, 0), (0, 70, 0))


def coded_frame(episode: int, frame: int, camera: int = 0) -> np.ndarray:
    """(HEIGHT, WIDTH, 3) uint8 image encoding `episode` and `frame`."""
    image = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    image[:] = CAMERA_TINTS[camera % len(CAMERA_TINTS)]
    for band, (value, bits) in enumerate(((frame, FRAME_BITS), (episode, EPISODE_BITS))):
        rows = slice(band * HEIGHT // 2, (band + 1) * HEIGHT // 2)
        width = WIDTH // bits
        for bit in range(bits):
            if value >> bit & 1:
                image[rows, bit * width : (bit + 1) * width] = 255
    return image


def decode_frame(image: np.ndarray) -> tuple[int, int]:
    """(episode, frame) read back from an image made by `coded_frame` (possibly after lossy coding)."""
    image = np.asarray(image)
    values = []
    for band, bits in enumerate((FRAME_BITS, EPISODE_BITS)):
        row = (2 * band + 1) * HEIGHT // 4
        width = WIDTH // bits
        values.append(sum(1 << bit for bit in range(bits) if image[row, bit * width + width // 2, 1] > 128))
    frame, episode = values
    return episode, frame


def build_frame_coded_dataset(
    root: Path,
    *,
    repo_id: str = "local/frame_coded",
    episode_lengths: tuple[int, ...] = (30, 24),
    cameras: tuple[str, ...] = ("front", "wrist"),
    use_videos: bool = True,
    fps: int = 10,
    task: str = "put the carrot in the basket",
) -> Path:
    """Write the dataset to `root` (must not exist); with videos, all episodes share one mp4 per camera."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features: dict = {
        "observation.state": {"dtype": "float32", "shape": (6,), "names": None},
        "action": {"dtype": "float32", "shape": (6,), "names": None},
    }
    for name in cameras:
        features[f"observation.images.{name}"] = {
            "dtype": "video" if use_videos else "image",
            "shape": (HEIGHT, WIDTH, 3),
            "names": ["height", "width", "channels"],
        }
    dataset = LeRobotDataset.create(repo_id, fps=fps, features=features, root=root, use_videos=use_videos,
                                    robot_type="so100_follower")
    for episode, length in enumerate(episode_lengths):
        for frame in range(length):
            row = {
                "observation.state": np.full(6, frame / length, dtype=np.float32),
                "action": np.full(6, episode, dtype=np.float32),
                "task": task,
            }
            for camera, name in enumerate(cameras):
                row[f"observation.images.{name}"] = coded_frame(episode, frame, camera)
            dataset.add_frame(row)
        dataset.save_episode()
    dataset.finalize()
    return Path(root)
