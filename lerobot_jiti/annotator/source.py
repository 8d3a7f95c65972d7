"""The annotated dataset, opened read-only: episodes, cameras, where each episode's frames live.

LeRobot v3 concatenates many episodes into one mp4 per camera; the episodes table says, per camera, which
file and which time range (`from_timestamp` .. `to_timestamp`) hold an episode. Frame f of an episode is
shown at `from_timestamp + (f + 0.5) / fps` in that file (the middle of the frame's display interval, so a
seek never lands on the previous frame through rounding). Image-only datasets keep encoded PNG/JPEG frames in
the parquet files; those are served one by one. Nothing here writes to the dataset.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_jiti.data import segments as seg
from lerobot_jiti.data.annotate import REWARD


class DatasetOpenError(RuntimeError):
    """The dataset cannot be opened; the message says what to pass instead."""


@dataclass(frozen=True)
class VideoSpan:
    """Where one camera's frames of one episode are: a file of the dataset and a time range in it."""

    path: str  # relative to the dataset root
    from_timestamp: float
    to_timestamp: float


@dataclass(frozen=True)
class Episode:
    index: int
    length: int
    task: str
    from_index: int  # row of the episode's first frame in the dataset
    videos: dict[str, VideoSpan]


class DatasetSource:
    """Read-only view of a LeRobotDataset for the annotator.

    Args:
        repo_id: the dataset's repo id (downloaded from the Hub into LeRobot's cache when `root` is None).
        root: a local dataset folder (the one holding `meta/info.json`).
    """

    def __init__(self, repo_id: str, root: Path | None = None):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        if root is not None:
            root = Path(root).expanduser().resolve()
            if not (root / "meta" / "info.json").is_file():
                raise DatasetOpenError(
                    f"--dataset.root={root} is not a LeRobotDataset folder (no meta/info.json): pass the folder "
                    "that holds meta/ and data/"
                )
        try:
            dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav")
        except Exception as err:  # LeRobot/Hub raise many types; the user needs the one actionable hint
            where = f"the folder {root}" if root else "the Hugging Face Hub"
            raise DatasetOpenError(
                f"could not open dataset {repo_id!r} from {where}: {type(err).__name__}: {err}. Check the repo id "
                "and network access (HF_HUB_OFFLINE), or pass --dataset.root=<local copy>"
            ) from err
        self.repo_id = repo_id
        self.root = Path(dataset.root).resolve()
        self.fps = int(dataset.meta.fps)
        self.video_keys = list(dataset.meta.video_keys)
        self.image_keys = [key for key in dataset.meta.camera_keys if key not in self.video_keys]
        self.has_reward_column = REWARD in dataset.meta.features
        self._hf_dataset = dataset.hf_dataset
        self._images = None
        self._stored_rewards: dict[int, np.ndarray] | None = None
        self._image_lock = threading.Lock()
        self.episodes = self._read_episodes(dataset)
        if not self.episodes:
            raise DatasetOpenError(f"dataset {repo_id!r} ({self.root}) has no episodes: nothing to annotate")
        self.video_files = {span.path for ep in self.episodes.values() for span in ep.videos.values()}

    def _read_episodes(self, dataset) -> dict[int, Episode]:
        table = dataset.meta.episodes
        episodes = {}
        for row in range(len(table)):
            entry = table[row]
            videos = {}
            for key in self.video_keys:
                path = dataset.meta.video_path.format(
                    video_key=key,
                    chunk_index=entry[f"videos/{key}/chunk_index"],
                    file_index=entry[f"videos/{key}/file_index"],
                )
                videos[key] = VideoSpan(path, float(entry[f"videos/{key}/from_timestamp"]),
                                        float(entry[f"videos/{key}/to_timestamp"]))
            index = int(entry["episode_index"])
            tasks = entry["tasks"]
            episodes[index] = Episode(index, int(entry["length"]), " / ".join(tasks) if tasks else "",
                                      int(entry["dataset_from_index"]), videos)
        return episodes

    @property
    def cameras(self) -> list[str]:
        return self.video_keys + self.image_keys

    @property
    def episode_lengths(self) -> dict[int, int]:
        return {index: ep.length for index, ep in self.episodes.items()}

    def video_file(self, relative: str) -> Path:
        """The absolute path of one of the dataset's video files; anything else is refused (KeyError)."""
        if relative not in self.video_files:
            raise KeyError(relative)
        return self.root / relative

    def frame_image(self, episode: int, camera: str, frame: int) -> tuple[bytes, str]:
        """The stored encoded image of an image (non-video) camera: (bytes, content type)."""
        if camera not in self.image_keys:
            raise KeyError(f"{camera!r} is not an image camera of this dataset (cameras: {self.cameras})")
        ep = self.episodes[episode]
        if not 0 <= frame < ep.length:
            raise KeyError(f"frame {frame} is outside episode {episode} (0..{ep.length - 1})")
        with self._image_lock:
            if self._images is None:
                self._images = self._hf_dataset.with_format("arrow").select_columns(self.image_keys)
            value = self._images[ep.from_index + frame].column(camera)[0].as_py()
        data = value["bytes"] if value.get("bytes") else (self.root / value["path"]).read_bytes()
        return data, "image/png" if data[:8] == b"\x89PNG\r\n\x1a\n" else "image/jpeg"

    def stored_rewards(self) -> dict[int, np.ndarray] | None:
        """The dataset's own `next.reward` column per episode (read once), or None when it has none."""
        if not self.has_reward_column:
            return None
        if self._stored_rewards is None:
            columns = self._hf_dataset.select_columns(["episode_index", REWARD]).with_format("numpy")
            episode_index = np.asarray(columns["episode_index"]).reshape(-1)
            rewards = np.asarray(columns[REWARD], dtype=np.float32).reshape(-1)
            self._stored_rewards = {ep: rewards[episode_index == ep] for ep in self.episodes}
        return self._stored_rewards

    def stored_segments(self) -> list[seg.Segment] | None:
        """The dataset's own segments file (`meta/elegance_segments.json`), validated, or None."""
        path = self.root / seg.SEGMENTS_FILE
        if not path.is_file():
            return None
        segments = seg.load(path)
        seg.validate(segments, self.episode_lengths, where=str(path))
        return segments
