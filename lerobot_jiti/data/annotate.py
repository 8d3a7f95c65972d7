"""`lerobot-jiti-annotate`: apply an elegance segments file to ANY LeRobotDataset, writing a new copy.

The segments file (see `segments.py`) is validated against the dataset (episodes exist, bounds, labels,
overlaps; the offending entry is named), then a new dataset is written with the `next.reward` column generated
from it (`segment`: 1 inside elegant segments; `binary`: 1 on the last frame of episodes holding one), numeric
statistics recomputed, and the segments file stored as its `meta/elegance_segments.json`. The source is only
read. Re-annotating an annotated dataset replaces its reward column.
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.data import segments as seg

logger = logging.getLogger(__name__)

REWARD = "next.reward"
SCHEMES = ("segment", "binary")
COPIED_META = ("meta/elegance_episodes.json",)


def annotate(
    source_root: Path,
    segments_path: Path,
    output_root: Path,
    repo_id: str = "local/annotated",
    reward_scheme: str = "segment",
) -> Path:
    """Write the annotated copy of `source_root` to `output_root` (which must not exist)."""
    from lerobot.datasets.dataset_tools import modify_features, recompute_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    source_root, output_root = Path(source_root).resolve(), Path(output_root).resolve()
    if reward_scheme not in SCHEMES:
        raise ValueError(f"--reward_scheme must be one of {SCHEMES}, got {reward_scheme!r}")
    if not (source_root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{source_root} is not a LeRobotDataset folder (no meta/info.json)")
    if output_root == source_root or source_root in output_root.parents:
        raise ValueError("the output must be a new folder outside the source dataset: the source is never edited")
    if output_root.exists():
        raise FileExistsError(f"{output_root} already exists; choose a new --new_root (nothing was written)")
    segments = seg.load(segments_path)
    source = LeRobotDataset(repo_id, root=source_root)
    lengths = {int(e): int(n) for e, n in zip(source.meta.episodes["episode_index"], source.meta.episodes["length"], strict=True)}
    seg.validate(segments, lengths, where=str(segments_path))
    per_episode = seg.scheme_rewards(segments, lengths, reward_scheme)
    index = source.hf_dataset.select_columns(["episode_index", "frame_index"]).with_format("numpy")
    episode_index, frame_index = np.asarray(index["episode_index"]), np.asarray(index["frame_index"])
    values = np.array([per_episode[int(e)][int(f)] for e, f in zip(episode_index, frame_index, strict=True)],
                      dtype=np.float32).reshape(-1, 1)
    # Everything is written under a temporary sibling folder, renamed into place only when complete.
    partial = output_root.with_name(f".{output_root.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    try:
        if REWARD in source.meta.features:  # re-annotation: drop the old column first (LeRobot adds before it removes)
            source = modify_features(source, remove_features=[REWARD], output_dir=partial / "without_reward",
                                     repo_id=repo_id)
        annotated = modify_features(
            dataset=source,
            add_features={REWARD: (values, {"dtype": "float32", "shape": [1], "names": None})},
            output_dir=partial / "dataset",
            repo_id=repo_id,
        )
        recompute_stats(annotated)
        seg.dump(segments, partial / "dataset" / seg.SEGMENTS_FILE)
        for name in COPIED_META:
            if (source_root / name).is_file():
                shutil.copy2(source_root / name, partial / "dataset" / name)
        (partial / "dataset").rename(output_root)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    logger.info(
        "Annotated %s -> %s: %d segments, %d rewarded frames (%s rewards)",
        source_root, output_root, len(segments), int((values > 0).sum()), reward_scheme,
    )
    return output_root


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-annotate",
        description="Apply an elegance segments file to a LeRobotDataset: writes a NEW dataset with a next.reward "
        "column generated from the segments (the source is never modified).",
        renamed={"--root": "--dataset.root", "--output-root": "--new_root", "--repo-id": "--new_repo_id"},
    )
    parser.add_argument("--dataset.root", dest="root", type=Path, required=True,
                        help="source dataset folder, the one holding meta/info.json (read only)")
    parser.add_argument("--dataset.repo_id", dest="repo_id", default=None,
                        help="the source's repo id (default: local/<folder name of --dataset.root>)")
    parser.add_argument("--segments", type=Path, default=None,
                        help="segments JSON file (default: the source's meta/elegance_segments.json)")
    parser.add_argument("--new_root", type=Path, required=True, help="the new dataset's folder (must not exist)")
    parser.add_argument("--new_repo_id", default=None,
                        help="repo id of the new dataset (default: the source's with _rewarded appended)")
    parser.add_argument("--reward_scheme", choices=SCHEMES, default="segment",
                        help="segment: 1 inside elegant segments; binary: 1 on the last frame of episodes holding one")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    segments_path = args.segments or args.root / seg.SEGMENTS_FILE
    source_repo_id = args.repo_id or f"local/{Path(args.root).resolve().name}"
    try:
        out = annotate(args.root, segments_path, args.new_root, args.new_repo_id or f"{source_repo_id}_rewarded",
                       args.reward_scheme)
    except (seg.SegmentsError, ValueError, FileNotFoundError, FileExistsError) as err:
        parser.error(str(err))
    print(json.dumps({"output_root": str(out), "segments": str(segments_path)}))


if __name__ == "__main__":
    main()
