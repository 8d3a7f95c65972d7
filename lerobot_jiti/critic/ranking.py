"""Does the Elegance Critic rank what it should? A check on held-out episodes with the monitors' verdicts.

JITI only helps if Q(s, A) is higher for chunks that continue a task elegantly than for chunks that lead into
a violation. This measures exactly that on episodes written by `lerobot-jiti-collect` (or any dataset with its
`meta/elegance_episodes.json`), ideally ones the critic was not trained on:

- each episode's key moment is its first violation (a violation episode) or its release (an elegant one:
  task-successful, every criterion met); episodes with neither are left out;
- the recorded chunks starting in the `window` frames before that moment (each `critic_chunk_length` long,
  inside the episode) are scored by the critic on the frozen base's features of their first frame (with its
  `frame_index` as the elapsed time, for a critic with `critic_time_scale`), exactly as at training
  (`JitiPolicy.features.of_frame` and `critic_input`, the critic's min-ensemble);
- per task, the AUC is the probability that an elegant episode's mean Q over its window exceeds a violation
  episode's (Mann-Whitney, ties count half): 1.0 ranks every elegant episode first, 0.5 is chance. The same
  over single chunks (`auc_chunks`) and per violated criterion are reported too.

Both classes are scored just before their key moment, so the comparison is not between early and late
states of an episode, whose values differ by discounting alone.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lerobot_jiti.report.curve import DEMONSTRATOR_EPISODES as EPISODES_FILE  # the monitors' verdicts per episode

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class KeyWindow:
    """The chunk starts (global frame indices) scored for one episode, before its key moment."""

    episode: int
    task: str
    label: str  # "elegant" or "violation"
    criterion: str | None  # the first violation's criterion (violation episodes)
    starts: tuple[int, ...]


def auc(positive: np.ndarray, negative: np.ndarray) -> float | None:
    """P(a positive value > a negative value), ties counting half (the Mann-Whitney U / (n_pos n_neg));
    None if either side is empty."""
    positive, negative = np.asarray(positive, float), np.asarray(negative, float)
    if not len(positive) or not len(negative):
        return None
    greater = (positive[:, None] > negative[None, :]).mean()
    ties = (positive[:, None] == negative[None, :]).mean()
    return float(greater + 0.5 * ties)


def key_windows(records: list[dict], episode_starts: dict[int, int], episode_lengths: dict[int, int],
                window: int, chunk_length: int) -> list[KeyWindow]:
    """One `KeyWindow` per episode that has a key moment (see the module docstring), in record order."""
    windows = []
    for record in records:
        episode = record["episode"]
        if record["violations"]:
            first = min(record["violations"], key=lambda v: v["step"])
            label, key, criterion = "violation", int(first["step"]), first["criterion"]
        elif record["elegant_success"] and record.get("release_step") is not None:
            label, key, criterion = "elegant", int(record["release_step"]), None
        else:
            continue
        last_start = episode_lengths[episode] - chunk_length  # the chunk stays inside the episode
        frames = range(max(0, key - window), min(key, last_start + 1))
        if len(frames):
            windows.append(KeyWindow(episode, record["task"], label, criterion,
                                     tuple(episode_starts[episode] + t for t in frames)))
    return windows


def _batches(items: list[int], size: int):
    for start in range(0, len(items), size):
        yield items[start : start + size]


@torch.no_grad()
def critic_values(policy, preprocessor, dataset, starts: list[int], batch_size: int = 64) -> dict[int, float]:
    """Q of the recorded chunk starting at each global frame index in `starts` (the critic's min-ensemble)."""
    from torch.utils.data import default_collate

    from lerobot_jiti.lerobot_compat import normalize_actions

    chunk_length = policy.config.critic_chunk_length
    actions = torch.as_tensor(np.asarray(dataset.hf_dataset.with_format("numpy")["action"]), dtype=torch.float32)
    normalized = normalize_actions(preprocessor, actions)  # (T, D) in the base's action space
    values: dict[int, float] = {}
    for chunk_starts in _batches(sorted(set(starts)), batch_size):
        frames = default_collate([dataset[i] for i in chunk_starts])
        elapsed = frames["frame_index"].reshape(-1)  # (B,) steps since the episode began, as in training
        features = policy.features.critic_input(policy.features.of_frame(preprocessor(frames)), elapsed)
        chunks = torch.stack([normalized[i : i + chunk_length] for i in chunk_starts]).unsqueeze(1)  # (B, 1, K, D)
        scores = policy.critic.score(features, chunks.to(features.device))[:, 0]
        values.update(zip(chunk_starts, scores.cpu().tolist(), strict=True))
    return values


def _summary(windows: list[KeyWindow], values: dict[int, float]) -> dict:
    by_label = {label: [w for w in windows if w.label == label] for label in ("elegant", "violation")}
    episode_q = {label: np.array([np.mean([values[s] for s in w.starts]) for w in rows])
                 for label, rows in by_label.items()}
    chunk_q = {label: np.array([values[s] for w in rows for s in w.starts]) for label, rows in by_label.items()}
    return {
        "episodes_elegant": len(by_label["elegant"]), "episodes_violation": len(by_label["violation"]),
        "auc": auc(episode_q["elegant"], episode_q["violation"]),
        "auc_chunks": auc(chunk_q["elegant"], chunk_q["violation"]),
        "mean_q_elegant": float(episode_q["elegant"].mean()) if len(episode_q["elegant"]) else None,
        "mean_q_violation": float(episode_q["violation"].mean()) if len(episode_q["violation"]) else None,
    }


def _criterion_windows(windows: list[KeyWindow], criterion: str) -> list[KeyWindow]:
    """The episodes whose first violation is of `criterion`, with the elegant episodes of the same tasks."""
    tasks = {w.task for w in windows if w.criterion == criterion}
    return [w for w in windows if w.criterion == criterion or (w.label == "elegant" and w.task in tasks)]


def ranking_check(policy_path: Path, dataset_root: Path, window: int = 20, batch_size: int = 64) -> dict:
    """The critic's ranking of elegant vs violating chunks, per task, per criterion and overall (the per-episode
    windows and their mean Q included, so every figure can be recomputed)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_jiti.policies.jiti.base_loading import load_processors, resolve_checkpoint_folder
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    if window < 1:
        raise ValueError(f"--window must be at least 1 frame, got {window}")
    dataset_root = Path(dataset_root)
    records_path = dataset_root / EPISODES_FILE
    if not records_path.is_file():
        raise FileNotFoundError(f"{records_path} is missing: the ranking check needs the monitors' verdicts per "
                                "episode, written by lerobot-jiti-collect")
    policy = JitiPolicy.from_pretrained(policy_path).eval()
    config = policy.config
    preprocessor, _ = load_processors(resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision),
                                      device=str(config.device))
    dataset = LeRobotDataset("local/ranking", root=dataset_root)
    episodes = dataset.meta.episodes
    starts = {int(e): int(s) for e, s in zip(episodes["episode_index"], episodes["dataset_from_index"], strict=True)}
    lengths = {int(e): int(n) for e, n in zip(episodes["episode_index"], episodes["length"], strict=True)}
    windows = key_windows(json.loads(records_path.read_text()), starts, lengths, window, config.critic_chunk_length)
    if not windows:
        raise ValueError(f"no episode of {dataset_root} has a release or a violation to rank chunks before")
    values = critic_values(policy, preprocessor, dataset, [s for w in windows for s in w.starts], batch_size)
    tasks = sorted({w.task for w in windows})
    criteria = sorted({w.criterion for w in windows if w.criterion})
    result = {
        "policy": str(policy_path), "dataset": str(dataset_root), "window": window,
        "chunk_length": config.critic_chunk_length,
        "overall": _summary(windows, values),
        "tasks": {task: _summary([w for w in windows if w.task == task], values) for task in tasks},
        "criteria": {c: _summary(_criterion_windows(windows, c), values) for c in criteria},
        "episodes": [{"episode": w.episode, "task": w.task, "label": w.label, "criterion": w.criterion,
                      "frames": len(w.starts), "mean_q": float(np.mean([values[s] for s in w.starts]))}
                     for w in windows],
    }
    task_aucs = [figures["auc"] for figures in result["tasks"].values() if figures["auc"] is not None]
    result["overall"]["mean_task_auc"] = float(np.mean(task_aucs)) if task_aucs else None
    logger.info("critic ranking: AUC %s over %d episodes", result["overall"]["auc"], len(windows))
    return result


def to_markdown(result: dict) -> str:
    """Per task (then per criterion, then overall): episodes of each class, AUC over episodes and chunks, mean Q."""
    def cell(value, digits=2):
        return "-" if value is None else f"{value:.{digits}f}"

    lines = [f"Critic ranking, {result['window']} frames before each episode's release / first violation "
             f"(chunks of {result['chunk_length']}):", "",
             "| | elegant episodes | violation episodes | AUC | AUC (chunks) | mean Q elegant | mean Q violation |",
             "|---|---|---|---|---|---|---|"]
    rows = [*result["tasks"].items(), *((f"criterion {c}", f) for c, f in result["criteria"].items()),
            ("overall", result["overall"])]
    for name, f in rows:
        lines.append(f"| {name} | {f['episodes_elegant']} | {f['episodes_violation']} | {cell(f['auc'])} | "
                     f"{cell(f['auc_chunks'])} | {cell(f['mean_q_elegant'], 3)} | {cell(f['mean_q_violation'], 3)} |")
    if result["overall"].get("mean_task_auc") is not None:
        lines.append(f"\nMean of the per-task AUCs: {result['overall']['mean_task_auc']:.2f}.")
    return "\n".join(lines) + "\n"
