"""`lerobot-jiti-bench rollout`: decision latency of a jiti policy in LeRobot's control loop, per mode.

The loop is `lerobot-rollout`'s synchronous one (LeRobot's `SyncInferenceEngine`: observation frame ->
preprocessor -> `select_action` -> postprocessor, one action per tick) on the `so100_sim` arm, for a jiti
checkpoint over a random-weight SmolVLA with the SO-100's features (6 joints, cameras `front` + `wrist`).
Per mode it times every tick's `get_action` (rendering and physics excluded): the ticks where the action
queue is empty make a decision (base sample, plus critic scores, plus N - 1 more candidates when
intervening), the others pop a queued action. A decision longer than 1/fps stalls that tick of the
synchronous loop; the amortized cost (mean over ticks) is what sets the sustainable rate.

Modes: `off` (base only), `jiti` (critic scores the default chunk every decision and intervenes when its
value fluctuates; decisions split into intervening / not), `full` (N candidates scored at every decision).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_jiti.machine import machine_label

MODES = ("off", "jiti", "full")


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _summary(values: list[float]) -> dict:
    if not values:
        return {"count": 0}
    return {"count": len(values), "median_ms": round(statistics.median(values), 2),
            "p90_ms": round(_percentile(values, 90), 2), "max_ms": round(max(values), 2)}


def _build_checkpoint(folder: Path, base_size: str, num_candidates: int, device: str) -> Path:
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    base = build_tiny_smolvla(folder / "base", state_dim=6, action_dim=6, camera_names=("front", "wrist"),
                              image_size=128, vlm_size="tiny" if base_size == "tiny" else "smolvla")
    config = JitiConfig(base_policy_path=str(base), device=device, push_to_hub=False, seed=0,
                        num_candidates=num_candidates, critic_errors="raise")  # a fault is no timing
    JitiPolicy(config).save_pretrained(folder / "jiti")
    return folder / "jiti"


def _time_mode(checkpoint: Path, mode: str, decisions: int, device: str, camera_size: tuple[int, int]) -> dict:
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies import make_pre_post_processors
    from lerobot.rollout.inference.sync import SyncInferenceEngine
    from lerobot.utils.feature_utils import build_dataset_frame, hw_to_dataset_features

    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
    from lerobot_jiti.robots.so100_sim import SO100Sim, SO100SimCameraConfig, SO100SimConfig

    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.mode = mode  # what --policy.mode=<mode> does on lerobot-rollout's command line
    if mode == "off":
        config.num_candidates = 1  # jiti refuses a candidate count that mode off would ignore
    policy = JitiPolicy.from_pretrained(checkpoint, config=config).eval()
    preprocessor, postprocessor = make_pre_post_processors(policy_cfg=policy.config, pretrained_path=str(checkpoint),
                                                           preprocessor_overrides={"device_processor": {"device": device}})
    width, height = camera_size
    robot = SO100Sim(SO100SimConfig(cameras={"front": SO100SimCameraConfig(width, height),
                                             "wrist": SO100SimCameraConfig(width, height, view="wrist")}))
    robot.connect()
    features = {**hw_to_dataset_features(robot.action_features, "action"),
                **hw_to_dataset_features(robot.observation_features, "observation")}
    action_keys = list(robot.action_features)
    engine = SyncInferenceEngine(policy, preprocessor, postprocessor, features, action_keys,
                                 task="Put the red cube on the green target", device=device, robot_type=robot.name)
    engine.reset()
    steps = policy.sampler.n_action_steps
    ticks = (decisions + 1) * steps  # the first decision warms up and is not counted
    decision_ms: dict[str, list[float]] = {"all": [], "intervening": [], "not_intervening": []}
    queued_ms: list[float] = []
    try:
        for tick in range(ticks):
            frame = build_dataset_frame(features, robot.get_observation(), prefix="observation")
            start = time.perf_counter()
            action = engine.get_action(frame)
            elapsed = (time.perf_counter() - start) * 1000.0
            robot.send_action(dict(zip(action_keys, action.tolist(), strict=True)))
            if tick < steps:
                continue
            if tick % steps == 0:
                decision_ms["all"].append(elapsed)
                intervened = bool(policy.last_decision.intervene.any())
                decision_ms["intervening" if intervened else "not_intervening"].append(elapsed)
            else:
                queued_ms.append(elapsed)
    finally:
        robot.disconnect()
    all_ticks = decision_ms["all"] + queued_ms
    return {
        "decision": _summary(decision_ms["all"]),
        "decision_intervening": _summary(decision_ms["intervening"]),
        "decision_not_intervening": _summary(decision_ms["not_intervening"]),
        "queued_tick": _summary(queued_ms),
        "mean_tick_ms": round(statistics.fmean(all_ticks), 2),
        "intervention_rate": round(len(decision_ms["intervening"]) / max(len(decision_ms["all"]), 1), 3),
        "n_action_steps": steps,
    }


def bench_rollout(decisions: int, base_size: str, num_candidates: int, device: str, fps: float,
                  camera_size: tuple[int, int]) -> dict:
    """The latency table; see the module docstring."""
    torch.manual_seed(0)
    budget_ms = 1000.0 / fps
    results: dict = {
        "benchmark": "rollout",
        "loop": "lerobot SyncInferenceEngine on so100_sim (one action per tick)",
        "base": f"SmolVLA, random weights, {'tiny' if base_size == 'tiny' else 'real SmolVLA dimensions'}",
        "cameras": {"front": list(camera_size), "wrist": list(camera_size)},
        "num_candidates": num_candidates,
        "decisions_per_mode": decisions,
        "device": device,
        "machine": machine_label(device),
        "torch_threads": torch.get_num_threads(),
        "fps": fps,
        "tick_budget_ms": round(budget_ms, 2),
        "modes": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint = _build_checkpoint(Path(tmp), base_size, num_candidates, device)
        for mode in MODES:
            figures = _time_mode(checkpoint, mode, decisions, device, camera_size)
            figures["decision_fits_tick"] = figures["decision"]["median_ms"] <= budget_ms
            figures["sustains_fps_amortized"] = figures["mean_tick_ms"] <= budget_ms
            results["n_action_steps"] = figures.pop("n_action_steps")
            results["modes"][mode] = figures
    off = results["modes"]["off"]["decision"]["median_ms"]
    results["decision_over_off"] = {mode: round(results["modes"][mode]["decision"]["median_ms"] / off, 3)
                                    for mode in MODES}
    return results

