"""Elegance segments: the source of truth for rewards, stored as `meta/elegance_segments.json`.

    {
      "format": "lerobot-jiti/elegance-segments@1",
      "segments": [
        {"episode": 3, "start": 120, "end": 145, "label": "elegant", "criterion": "placement",
         "labelled_by": "monitor:libero_elegant"},
        {"episode": 5, "start": 88, "end": 89, "label": "violation", "criterion": "task_sequence",
         "labelled_by": "human:alice", "note": "dropped the bottle"}
      ]
    }

Frames are episode-relative indices, `end` exclusive. `elegant` segments carry reward 1 (every other frame 0);
`violation` segments mark where a criterion failed (reward 0, for statistics and review). Elegant segments of
one episode must not overlap each other. `validate` names the offending entry for every problem.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lerobot_jiti.atomic import atomic_write_text

FORMAT = "lerobot-jiti/elegance-segments@1"
SEGMENTS_FILE = "meta/elegance_segments.json"
LABELS = {"elegant": 1.0, "violation": 0.0}


class SegmentsError(ValueError):
    """A segments file that cannot be applied; the message names the entry and what is wrong."""


@dataclass(frozen=True)
class Segment:
    """One labelled window of an episode (frames `start` .. `end - 1`)."""

    episode: int
    start: int
    end: int
    label: str
    criterion: str = ""
    labelled_by: str = ""
    note: str = ""

    @property
    def reward(self) -> float:
        return LABELS[self.label]


def parse(payload: dict, where: str = "segments file") -> list[Segment]:
    """Segments from the JSON payload, refusing malformed entries with their index."""
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise SegmentsError(f"{where}: expected a JSON object with \"format\": \"{FORMAT}\"")
    entries = payload.get("segments")
    if not isinstance(entries, list):
        raise SegmentsError(f"{where}: \"segments\" must be a list")
    segments = []
    fields = set(Segment.__dataclass_fields__)
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise SegmentsError(f"{where}: segment #{i} is not an object: {entry!r}")
        unknown = set(entry) - fields
        missing = {"episode", "start", "end", "label"} - set(entry)
        if unknown or missing:
            raise SegmentsError(
                f"{where}: segment #{i} {entry!r}: "
                + (f"unknown keys {sorted(unknown)} " if unknown else "")
                + (f"missing keys {sorted(missing)}" if missing else "")
            )
        for key in ("episode", "start", "end"):
            if not isinstance(entry[key], int) or isinstance(entry[key], bool):
                raise SegmentsError(f"{where}: segment #{i} {entry!r}: {key} must be an integer")
        segments.append(Segment(**entry))
    return segments


def validate(segments: list[Segment], episode_lengths: dict[int, int], where: str = "segments file") -> None:
    """Episodes exist, bounds within the episode, known labels, no overlapping elegant segments."""
    for i, seg in enumerate(segments):
        name = f"{where}: segment #{i} (episode {seg.episode}, frames {seg.start}..{seg.end})"
        if seg.label not in LABELS:
            raise SegmentsError(f"{name}: label {seg.label!r} is not one of {sorted(LABELS)}")
        if seg.episode not in episode_lengths:
            raise SegmentsError(f"{name}: the dataset has no episode {seg.episode} (it has {len(episode_lengths)})")
        length = episode_lengths[seg.episode]
        if not 0 <= seg.start < seg.end <= length:
            raise SegmentsError(f"{name}: needs 0 <= start < end <= {length} (the episode's length)")
    elegant = sorted(
        ((seg.episode, seg.start, seg.end, i) for i, seg in enumerate(segments) if seg.label == "elegant")
    )
    for (ep_a, _, end_a, i), (ep_b, start_b, _, j) in zip(elegant, elegant[1:], strict=False):
        if ep_a == ep_b and start_b < end_a:
            raise SegmentsError(f"{where}: elegant segments #{i} and #{j} of episode {ep_a} overlap")


def load(path: Path) -> list[Segment]:
    path = Path(path)
    try:
        payload = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise SegmentsError(f"segments file {path} does not exist") from err
    except json.JSONDecodeError as err:
        raise SegmentsError(f"segments file {path} is not valid JSON: {err}") from err
    return parse(payload, where=str(path))


def dump(segments: list[Segment], path: Path) -> None:
    """Write atomically (temporary file, then rename)."""
    payload = {"format": FORMAT, "segments": [{k: v for k, v in asdict(s).items() if v != ""} for s in segments]}
    atomic_write_text(path, json.dumps(payload, indent=2) + "\n")


def segment_rewards(segments: list[Segment], episode_lengths: dict[int, int]) -> dict[int, np.ndarray]:
    """Per-episode reward arrays: 1 inside elegant segments, 0 elsewhere."""
    rewards = {ep: np.zeros(length, dtype=np.float32) for ep, length in episode_lengths.items()}
    for seg in segments:
        if seg.label == "elegant":
            rewards[seg.episode][seg.start : seg.end] = 1.0
    return rewards


def binary_rewards(segments: list[Segment], episode_lengths: dict[int, int]) -> dict[int, np.ndarray]:
    """The binary variant: 1 on the last frame of every episode that holds an elegant segment."""
    rewards = {ep: np.zeros(length, dtype=np.float32) for ep, length in episode_lengths.items()}
    for seg in segments:
        if seg.label == "elegant":
            rewards[seg.episode][-1] = 1.0
    return rewards


def scheme_rewards(segments: list[Segment], episode_lengths: dict[int, int], scheme: str) -> dict[int, np.ndarray]:
    """Per-episode rewards of a reward scheme: "segment" (`segment_rewards`) or "binary" (`binary_rewards`)."""
    return (segment_rewards if scheme == "segment" else binary_rewards)(segments, episode_lengths)


def segments_from_rewards(rewards: dict[int, np.ndarray], labelled_by: str = "") -> list[Segment]:
    """Elegant segments reconstructed from a reward column (maximal runs of positive rewards)."""
    segments = []
    for episode in sorted(rewards):
        positive = np.concatenate([[False], rewards[episode] > 0, [False]])
        edges = np.flatnonzero(positive[1:] != positive[:-1])
        for start, end in zip(edges[::2], edges[1::2], strict=True):
            segments.append(Segment(int(episode), int(start), int(end), "elegant", labelled_by=labelled_by))
    return segments
