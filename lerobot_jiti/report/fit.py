"""`lerobot-jiti-report fit`: how closely a policy's sampled chunks match its training data, per task.

A learning-curve point costs a simulated evaluation (minutes per task on a CPU); this costs seconds. Each
checkpoint predicts its action chunk (`predict_action_chunk`, as deployed: a diffusion policy denoises with its
own inference steps from fresh noise) for the same recorded frames, with the observation history its config asks
for, and the chunk, unnormalized by the policy's own post-processor, is compared with the demonstrator's
recorded actions in the dataset's units (LIBERO's actions lie in [-1, 1] per dimension): checkpoints trained with
different normalizations compare on one scale, and frames outside a checkpoint's normalization range (a task it
was not trained on) do not blow up. Padded steps past an episode's end are left out. Reported per task and overall: the mean absolute error per action dimension, for LIBERO's 7-D layout
its position / rotation / gripper parts and how often the gripper command has the recorded sign (open / close),
and the same error of always predicting the data's mean action, the floor a policy that ignores its
observation reaches. Also the share of jerky chunks, sampled and recorded: chunks whose position actions change
by more than `JERKY_STEP_CHANGE` per step on average (the recorded noise of the collector's `jittery` style does,
in 99.9 % of its chunks; the other styles' do in 0-2 %): a policy that imitated recorded noise executes it. Why it exists: a base that fails every simulated episode can be anything from
under-trained to mis-wired; this tells them apart, and ranks training variants cheaply before the curve.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

LIBERO_PARTS = {"position": slice(0, 3), "rotation": slice(3, 6), "gripper": slice(6, 7)}  # 7-D LIBERO actions
JERKY_STEP_CHANGE = 0.15  # mean |a_t+1 - a_t| of a chunk's position actions above which it counts as jerky


def load_policy(path: Path):
    """A LeRobot policy checkpoint (`pretrained_model` folder) with its saved pre- and post-processor, in eval
    mode."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"{path} holds no config.json: pass a checkpoint's pretrained_model folder, e.g. "
                                "outputs/train/checkpoints/last/pretrained_model")
    config = PreTrainedConfig.from_pretrained(path)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(path, config=config).eval()
    preprocessor, postprocessor = make_pre_post_processors(config, pretrained_path=str(path))
    return policy, preprocessor, postprocessor


def _frames(dataset_root: Path, delta_timestamps: dict | None, frames: int, seed: int) -> tuple[dict, np.ndarray]:
    """`frames` recorded samples drawn without replacement (seeded), with the observation history and action
    chunk of `delta_timestamps`, batched; and each sample's task string."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/fit", root=dataset_root, delta_timestamps=delta_timestamps)
    chosen = np.random.default_rng(seed).choice(len(dataset), size=min(frames, len(dataset)), replace=False)
    items = [dataset[int(i)] for i in np.sort(chosen)]
    batch = {key: torch.stack([item[key] for item in items]) for key, value in items[0].items()
             if isinstance(value, torch.Tensor)}
    return batch, np.array([item["task"] for item in items])


def _errors(predicted: np.ndarray, target: np.ndarray, valid: np.ndarray) -> dict:
    """Mean |error| per action dimension over valid chunk steps, with LIBERO's parts when the action is 7-D.
    predicted, target: (B, H, D); valid: (B, H)."""
    error = np.abs(predicted - target)[valid]  # (M, D)
    figures: dict = {"steps": int(valid.sum()), "l1_per_dim": error.mean(axis=0).round(4).tolist(),
                     "l1": float(error.mean())}
    if predicted.shape[-1] == 7:
        for part, dims in LIBERO_PARTS.items():
            figures[f"l1_{part}"] = float(error[:, dims].mean())
        figures["gripper_sign_agreement"] = float(((predicted[..., 6] > 0) == (target[..., 6] > 0))[valid].mean())
    return figures


def jerky_share(chunks: np.ndarray, valid: np.ndarray) -> float:
    """Share of chunks whose position actions (the first 3 dimensions of LIBERO's 7-D layout, else all) change by
    more than `JERKY_STEP_CHANGE` per step on average over their valid consecutive steps.
    chunks: (B, H, D); valid: (B, H)."""
    dims = LIBERO_PARTS["position"] if chunks.shape[-1] == 7 else slice(None)
    change = np.abs(np.diff(chunks[..., dims], axis=1)).mean(axis=-1)  # (B, H - 1)
    pairs = valid[:, 1:] & valid[:, :-1]
    pair_counts = pairs.sum(axis=1)
    counted = pair_counts > 0
    mean_change = (change * pairs).sum(axis=1)[counted] / pair_counts[counted]
    return float((mean_change > JERKY_STEP_CHANGE).mean()) if counted.any() else float("nan")


def chunk_fit(checkpoints: dict[str, Path], dataset_root: Path, frames: int = 512, seed: int = 0) -> dict:
    """Per checkpoint name: the sampled chunks' error against the recorded ones, overall and per task, plus the
    mean-action floor (see the module docstring). The same frames and noise seed for every checkpoint."""
    import torch

    if not checkpoints:
        raise ValueError("no checkpoint given: pass --checkpoint NAME=DIR for each policy to measure")
    if not (Path(dataset_root) / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{dataset_root} is not a LeRobotDataset root (no meta/info.json): pass the "
                                "--dataset.root the data was collected to")
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata("local/fit", root=dataset_root)
    drawn: dict[str, tuple[dict, np.ndarray]] = {}  # the frames, read once per observation/chunk layout
    result: dict = {"dataset": str(dataset_root), "frames": frames, "seed": seed, "checkpoints": {}}
    for name, path in checkpoints.items():
        policy, preprocessor, postprocessor = load_policy(Path(path))
        delta_timestamps = resolve_delta_timestamps(policy.config, meta)
        layout = json.dumps(delta_timestamps, sort_keys=True)
        if layout not in drawn:
            drawn[layout] = _frames(Path(dataset_root), delta_timestamps, frames, seed)
        batch, tasks = drawn[layout]
        recorded, pad = batch["action"], batch.get("action_is_pad")
        observation = {key: value for key, value in preprocessor(batch).items() if key.startswith("observation.")}
        torch.manual_seed(seed)
        with torch.no_grad():
            predicted = postprocessor(policy.predict_action_chunk(observation)).numpy()  # (B, H, D), dataset units
        start = list(policy.config.action_delta_indices).index(0)  # the chunk's first step is the current frame
        horizon = predicted.shape[1]
        target = recorded[:, start : start + horizon].numpy()
        valid = ~pad[:, start : start + horizon].numpy() if pad is not None else np.ones(target.shape[:2], bool)
        mean_action = target[valid].mean(axis=0)
        entry = {"overall": _errors(predicted, target, valid),
                 "mean_action_floor": _errors(np.broadcast_to(mean_action, target.shape), target, valid),
                 "jerky_chunk_share": {"sampled": jerky_share(predicted, valid), "recorded": jerky_share(target, valid)},
                 "tasks": {}}
        for task in sorted(set(tasks)):
            rows = tasks == task
            entry["tasks"][task] = _errors(predicted[rows], target[rows], valid[rows])
        result["checkpoints"][name] = entry
        logger.info("%s: chunk L1 %.3f (mean-action floor %.3f)", name, entry["overall"]["l1"],
                    entry["mean_action_floor"]["l1"])
    return result


def to_markdown(result: dict) -> str:
    """One row per checkpoint: overall error (LIBERO parts when 7-D) and the mean-action floor; then one row per
    task (its language instruction), one column per checkpoint."""
    lines = ["| checkpoint | L1 | position | rotation | gripper | gripper sign % | mean-action floor L1 | jerky chunks % "
             "(recorded) |", "|---|---|---|---|---|---|---|---|"]
    for name, entry in result["checkpoints"].items():
        o, floor = entry["overall"], entry["mean_action_floor"]
        parts = [f"{o[f'l1_{p}']:.3f}" if f"l1_{p}" in o else "-" for p in LIBERO_PARTS]
        sign = f"{100 * o['gripper_sign_agreement']:.1f}" if "gripper_sign_agreement" in o else "-"
        jerky = entry["jerky_chunk_share"]
        lines.append(f"| {name} | {o['l1']:.3f} | " + " | ".join(parts) + f" | {sign} | {floor['l1']:.3f} | "
                     f"{100 * jerky['sampled']:.1f} ({100 * jerky['recorded']:.1f}) |")
    names = list(result["checkpoints"])
    tasks = sorted({t for entry in result["checkpoints"].values() for t in entry["tasks"]})
    lines += ["", "| task | " + " | ".join(f"{name} L1" for name in names) + " |", "|---|" + "---|" * len(names)]
    for task in tasks:
        cells = [f"{result['checkpoints'][n]['tasks'][task]['l1']:.3f}" if task in result["checkpoints"][n]["tasks"]
                 else "-" for n in names]
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
