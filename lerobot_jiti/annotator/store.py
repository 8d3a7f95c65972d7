"""The annotator's segments file: one writer at a time, validated edits, atomic writes, nothing clobbered.

- A second annotator on the same file is refused (`fcntl.flock` on `<file>.lock`, released by the OS even
  when a server is killed); the lock file names the holder's pid and URL for the error message.
- An existing file is loaded and validated against the dataset before the server starts; a corrupt or
  mismatching file is reported and left untouched (`SegmentsError`).
- Every edit replaces one episode's segments, is validated with the whole file (bounds, labels, overlaps),
  then written atomically. A stale client revision (another browser tab) or a file changed on disk by
  someone else since the last read/write is refused (`StoreConflict`), never overwritten.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import threading
from dataclasses import asdict
from pathlib import Path

from lerobot_jiti.data import segments as seg
from lerobot_jiti.user_dirs import data_home, per_dataset_name

SEGMENT_FIELDS = ("start", "end", "label", "criterion", "labelled_by", "note")


class AnnotatorBusy(RuntimeError):
    """Another annotator process is writing this segments file."""


class StoreConflict(RuntimeError):
    """An edit was based on an outdated state; nothing was written."""


def default_segments_path(dataset_root: Path) -> Path:
    """`<data home>/annotations/<dataset folder>-<hash of its path>.elegance_segments.json`: in this user's data
    folder (see `user_dirs`), neither inside the dataset nor beside it (a Hub dataset sits in the Hugging Face
    cache, a committed one inside a repository), and not in a cache folder that may be cleared."""
    return data_home() / "annotations" / f"{per_dataset_name(dataset_root)}.elegance_segments.json"


def _digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except FileNotFoundError:
        return None


class WriterLock:
    """An exclusive, non-blocking lock on `<segments file>.lock` for the server's lifetime."""

    def __init__(self, segments_path: Path):
        self.path = segments_path.with_name(segments_path.name + ".lock")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 4096, 0).decode(errors="replace").strip() or "{}"
            os.close(self._fd)
            try:
                holder_info = json.loads(holder)
            except json.JSONDecodeError:
                holder_info = {}
            raise AnnotatorBusy(
                f"another annotator (pid {holder_info.get('pid', '?')}, {holder_info.get('url', 'url unknown')}) "
                f"is already writing {segments_path}: open that one in your browser, or stop it first"
            ) from None
        self.describe(url="")

    def describe(self, url: str) -> None:
        """Record who holds the lock (read by a refused second server)."""
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, json.dumps({"pid": os.getpid(), "url": url}).encode(), 0)

    def release(self) -> None:
        # The file stays (deleting it would let two later servers lock two different inodes).
        if self._fd >= 0:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1


class SegmentStore:
    """The working segments of a dataset, persisted to `path`.

    Args:
        path: the segments file (need not exist yet: it is written at the first edit).
        episode_lengths: the dataset's episodes, for validation.
        initial: the segments to start from when `path` does not exist (the dataset's own labels).
        labeller: written as `labelled_by="human:<labeller>"` on segments the annotator creates.
    """

    def __init__(self, path: Path, episode_lengths: dict[int, int], initial: list[seg.Segment], labeller: str):
        self.path = Path(path)
        self.episode_lengths = episode_lengths
        self.labeller = labeller
        self._lock = threading.Lock()
        self._disk_digest = _digest(self.path)
        if self._disk_digest is not None:
            segments = seg.load(self.path)  # SegmentsError for a corrupt file: reported by the caller, not touched
            seg.validate(segments, episode_lengths, where=str(self.path))
            self.origin = "file"
        else:
            segments = list(initial)
            seg.validate(segments, episode_lengths, where="the dataset's own labels")
            self.origin = "dataset" if segments else "empty"
        self.segments = sorted(segments, key=lambda s: (s.episode, s.start, s.end))
        self.revision = 0

    def episode_segments(self, episode: int) -> list[dict]:
        return [_public(s) for s in self.segments if s.episode == episode]

    def replace_episode(self, episode: int, entries: list[dict], base_revision: int) -> int:
        """Replace `episode`'s segments by `entries` (start/end/label/criterion/note); returns the new revision."""
        if episode not in self.episode_lengths:
            raise seg.SegmentsError(f"the dataset has no episode {episode}")
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise seg.SegmentsError("segments must be a list of objects")
        payload = []
        for entry in entries:
            unknown = set(entry) - set(SEGMENT_FIELDS)
            if unknown:
                raise seg.SegmentsError(f"segment {entry!r}: unknown keys {sorted(unknown)}")
            row = {k: v for k, v in entry.items() if v not in ("", None)}
            row.setdefault("labelled_by", f"human:{self.labeller}")
            payload.append({"episode": episode, **row})
        new = seg.parse({"format": seg.FORMAT, "segments": payload}, where=f"episode {episode}")
        with self._lock:
            if base_revision != self.revision:
                raise StoreConflict(
                    f"the segments changed since this page loaded them (revision {base_revision}, now "
                    f"{self.revision}), probably in another tab: reload the page"
                )
            merged = sorted([s for s in self.segments if s.episode != episode] + new,
                            key=lambda s: (s.episode, s.start, s.end))
            seg.validate(merged, self.episode_lengths, where=f"episode {episode}")
            self._write(merged)
            self.segments = merged
            self.revision += 1
            return self.revision

    def ensure_written(self) -> Path:
        """Write the current segments if the file does not exist yet (e.g. before an export)."""
        with self._lock:
            if self._disk_digest is None:
                self._write(self.segments)
        return self.path

    def _write(self, segments: list[seg.Segment]) -> None:
        if _digest(self.path) != self._disk_digest:
            raise StoreConflict(
                f"{self.path} was changed on disk by something else since the annotator read it; nothing was "
                "written. Restart the annotator to load that version (or move it aside to keep this one)"
            )
        seg.dump(segments, self.path)
        self._disk_digest = _digest(self.path)


def _public(segment: seg.Segment) -> dict:
    return {k: v for k, v in asdict(segment).items() if k != "episode" and v != ""}
