"""`lerobot-jiti-stats`: the paper's dataset table for an Elegance-Enriched LeRobotDataset.

Per task: episodes, frames, task successes, elegant episodes, rewarded frames and per-criterion failure
counts. Rewards come from the `next.reward` column; verdicts from `meta/elegance_episodes.json` (written by
`lerobot-jiti-collect`) or, for datasets annotated by hand, from the `violation` segments of
`meta/elegance_segments.json`.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.data import segments as seg
from lerobot_jiti.data.collect import EPISODES_FILE
from lerobot_jiti.envs.libero_elegant.constraints import CRITERIA


def _frames(root: Path) -> dict[str, np.ndarray]:
    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root} has no data/*.parquet: not a LeRobotDataset v3 folder")
    columns = ["episode_index", "task_index"]
    schema = pq.read_schema(files[0])
    if "next.reward" in schema.names:
        columns.append("next.reward")
    tables = [pq.read_table(f, columns=columns) for f in files]
    return {c: np.concatenate([t.column(c).to_numpy(zero_copy_only=False) for t in tables]) for c in columns}


def dataset_stats(root: Path) -> dict:
    root = Path(root)
    frames = _frames(root)
    tasks = {}
    tasks_file = root / "meta" / "tasks.parquet"
    if tasks_file.is_file():
        table = pq.read_table(tasks_file).to_pandas()
        tasks = {int(row["task_index"]): str(name) for name, row in table.iterrows()}
    records = json.loads((root / EPISODES_FILE).read_text()) if (root / EPISODES_FILE).is_file() else None
    segments = seg.load(root / seg.SEGMENTS_FILE) if (root / seg.SEGMENTS_FILE).is_file() else []
    episode_task = {}
    for episode, task_index in zip(frames["episode_index"], frames["task_index"], strict=True):
        episode_task.setdefault(int(episode), tasks.get(int(task_index), str(task_index)))
    if records is not None:  # the collector's short task names read better than instructions
        episode_task.update({r["episode"]: r["task"] for r in records})
    rewards = frames.get("next.reward")
    table: dict[str, dict] = defaultdict(lambda: defaultdict(float))
    for episode, task in episode_task.items():
        row = table[task]
        row["episodes"] += 1
        mask = frames["episode_index"] == episode
        row["frames"] += int(mask.sum())
        if rewards is not None:
            row["rewarded_frames"] += int((rewards[mask] > 0).sum())
            row["elegant_episodes"] += int((rewards[mask] > 0).any())
    if records is not None:
        for record in records:
            row = table[record["task"]]
            row["task_successes"] += int(record["task_success"])
            for criterion, ok in record["criteria"].items():
                row[f"failures_{criterion}"] += int(not ok)
    else:
        for s in segments:
            if s.label == "violation" and s.criterion in CRITERIA:
                table[episode_task[s.episode]][f"failures_{s.criterion}"] += 1
    result = {task: {k: int(v) for k, v in row.items()} for task, row in sorted(table.items())}
    total = defaultdict(int)
    for row in result.values():
        for key, value in row.items():
            total[key] += value
    result["total"] = dict(total)
    return result


def dataset_table(root: Path) -> str:
    stats = dataset_stats(root)
    columns = ["episodes", "frames", "task_successes", "elegant_episodes", "rewarded_frames",
               *(f"failures_{c}" for c in CRITERIA)]
    lines = ["| task | " + " | ".join(columns) + " |", "|" + "---|" * (len(columns) + 1)]
    for task, row in stats.items():
        lines.append(f"| {task} | " + " | ".join(str(row.get(c, 0)) for c in columns) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-stats",
        description="Dataset table of an Elegance-Enriched LeRobotDataset: tasks, episodes, frames, task successes, "
        "elegant episodes, rewarded frames and per-criterion failure counts.",
    )
    parser.add_argument("root", type=Path, help="the dataset folder")
    parser.add_switch("--json", help="print JSON instead of a Markdown table")
    args = parser.parse_args(argv)
    try:
        print(json.dumps(dataset_stats(args.root), indent=2) if args.json else dataset_table(args.root))
    except (FileNotFoundError, seg.SegmentsError) as err:
        parser.error(str(err))


if __name__ == "__main__":
    main()
