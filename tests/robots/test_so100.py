"""The SO-100 workflow with LeRobot's unchanged CLIs, without hardware.

- `lerobot-rollout --robot.type=so100_follower --policy.path=<jiti checkpoint>` on a fake Feetech bus and
  fake cameras (patched in-process): the chosen chunks' actions reach the bus, within max_relative_target;
- `examples/so100/sim_workflow.sh`, the README's SO-100 example: `lerobot-rollout --strategy.type=episodic
  --robot.type=so100_sim` records demos (a subprocess: the plugin's robot type needs no patching), labels,
  `lerobot-train` trains a critic, `lerobot-rollout` runs it;
- `lerobot-record --robot.type=so100_sim --teleop.type=so100_leader` (leader on a fake bus replaying a
  scripted motion) records demos, which `lerobot-jiti-annotate` turns into a rewarded dataset;
- `--inference.type=rtc` is refused with a clear message.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from lerobot_jiti.robots.so100_sim.so100_sim import MOTORS
from lerobot_jiti.testing.fake_so100 import fake_so100_hardware

BIN = Path(sys.executable).parent
TASK = "Put the red cube on the green target"
SIM_CAMERAS = "{front: {width: 64, height: 48}, wrist: {width: 64, height: 48, view: wrist}}"


@pytest.fixture(scope="module")
def so100_jiti(tmp_path_factory) -> Path:
    """A jiti checkpoint over a tiny SmolVLA with the SO-100's features (6 joints, cameras front + wrist)."""
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    root = tmp_path_factory.mktemp("so100_jiti")
    base = build_tiny_smolvla(root / "base", state_dim=6, action_dim=6, camera_names=("front", "wrist"))
    JitiPolicy(JitiConfig(base_policy_path=str(base), device="cpu", push_to_hub=False, seed=0,
                          critic_errors="raise")).save_pretrained(
        root / "jiti")
    return root / "jiti"


def run_in_process(main, argv: list[str], monkeypatch) -> None:
    monkeypatch.setattr(sys, "argv", argv)
    main()


def record_decisions(monkeypatch) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """A list that fills with (executed chunk, candidates) at every jiti decision of the test."""
    decisions: list[tuple[torch.Tensor, torch.Tensor]] = []
    original = JitiPolicy._decide

    def spy(self, batch):
        chosen = original(self, batch)
        decisions.append((chosen.clone(), self.last_decision.candidates.clone()))
        return chosen

    monkeypatch.setattr(JitiPolicy, "_decide", spy)
    return decisions


def test_rollout_on_so100_follower_sends_the_chosen_chunks_to_the_bus(so100_jiti, tmp_path, monkeypatch):
    from lerobot.scripts.lerobot_rollout import main

    decisions = record_decisions(monkeypatch)
    cap = 4.0
    cameras = ("{front: {type: opencv, index_or_path: 0, width: 64, height: 48, fps: 30}, "
               "wrist: {type: opencv, index_or_path: 1, width: 64, height: 48, fps: 30}}")
    with fake_so100_hardware() as hardware:
        run_in_process(main, [
            "lerobot-rollout", "--robot.type=so100_follower", "--robot.port=/dev/fake_follower",
            "--robot.id=test_follower", f"--robot.calibration_dir={tmp_path / 'calibration'}",
            f"--robot.cameras={cameras}", f"--robot.max_relative_target={cap}",
            f"--policy.path={so100_jiti}", "--policy.mode=full", "--strategy.type=base",
            "--duration=1.5", "--fps=10", f"--task={TASK}", "--device=cpu", "--play_sounds=false",
            "--return_to_initial_position=false",
        ], monkeypatch)
    bus = hardware.bus("/dev/fake_follower")
    writes = bus.goal_writes
    assert len(writes) >= 5, f"only {len(writes)} actions reached the bus"  # 15 ticks unless the CPU is loaded
    assert all(set(w) == set(MOTORS) and all(math.isfinite(v) for v in w.values()) for w in writes)
    assert len({tuple(round(v, 3) for v in w.values()) for w in writes}) > 1  # the policy moved the arm
    previous = dict.fromkeys(MOTORS, 0.0)  # the fake servos start at 0 and reach every goal
    for goal in writes:
        assert all(abs(goal[m] - previous[m]) <= cap + 1e-6 for m in MOTORS)
        previous = goal
    assert decisions and all(c.shape == (1, 8, 10, 6) for _, c in decisions)
    for chosen, candidates in decisions:  # every executed chunk is one of the base's candidates
        assert any(torch.equal(chosen[0], candidates[0, i]) for i in range(candidates.shape[1]))
    assert all(camera.frames > 0 for camera in hardware.cameras)


def test_record_teleop_demos_on_so100_sim_and_annotate(tmp_path, monkeypatch):
    from lerobot.scripts.lerobot_record import main

    def leader(read: int) -> dict[str, float]:
        """A person moving the leader arm: reach forward and down, close the gripper, lift."""
        phase = min(read / 25.0, 1.0)
        return {"shoulder_pan": 10.0 * phase, "shoulder_lift": 35.0 * phase, "elbow_flex": 20.0 * phase,
                "wrist_flex": 40.0 * phase, "wrist_roll": 0.0, "gripper": 60.0 - 50.0 * phase}

    root = tmp_path / "demos"
    with fake_so100_hardware({"/dev/fake_leader": leader}):
        run_in_process(main, [
            "lerobot-record", "--robot.type=so100_sim", f"--robot.cameras={SIM_CAMERAS}", "--robot.control_fps=10",
            "--teleop.type=so100_leader", "--teleop.port=/dev/fake_leader", "--teleop.id=test_leader",
            f"--teleop.calibration_dir={tmp_path / 'calibration'}",
            "--dataset.repo_id=local/so100_sim_demos", f"--dataset.root={root}", "--dataset.num_episodes=2",
            "--dataset.episode_time_s=2", "--dataset.reset_time_s=0", "--dataset.fps=10",
            f"--dataset.single_task={TASK}", "--dataset.push_to_hub=false", "--play_sounds=false",
        ], monkeypatch)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    demos = LeRobotDataset("local/so100_sim_demos", root=root, video_backend="pyav")
    assert demos.meta.total_episodes == 2 and demos.meta.robot_type == "so100_sim"
    columns = demos.hf_dataset.select_columns(["episode_index", "action", "observation.state"]).with_format("numpy")
    actions, states = np.stack(columns["action"]), np.stack(columns["observation.state"])
    lift = MOTORS.index("shoulder_lift")
    assert actions[:, lift].max() > 20.0  # the leader's motion was recorded as the action ...
    assert states[:, lift].max() > 15.0   # ... and the simulated arm followed it

    lengths = list(demos.meta.episodes["length"])
    assert all(n >= 3 for n in lengths)  # 20 ticks per episode unless the CPU is loaded (real-time loop)
    start, end = lengths[0] // 3, 2 * lengths[0] // 3 + 1
    segments = tmp_path / "segments.json"
    segments.write_text(json.dumps({"format": "lerobot-jiti/elegance-segments@1", "segments": [
        {"episode": 0, "start": start, "end": end, "label": "elegant", "criterion": "task_sequence",
         "labelled_by": "human:test"},
        {"episode": 1, "start": 0, "end": 1, "label": "violation", "criterion": "collision_free"}]}))
    subprocess.run([str(BIN / "lerobot-jiti-annotate"), f"--dataset.root={root}", f"--segments={segments}",
                    f"--new_root={tmp_path / 'rewarded'}"], check=True, capture_output=True, timeout=300)
    rewarded = LeRobotDataset("local/so100_sim_demos_rewarded", root=tmp_path / "rewarded", video_backend="pyav")
    reward = np.asarray(rewarded.hf_dataset.with_format("numpy")["next.reward"]).reshape(-1)
    expected = np.zeros(sum(lengths), dtype=np.float32)
    expected[start:end] = 1.0
    np.testing.assert_array_equal(reward, expected)


def test_rtc_inference_is_refused_with_a_clear_message(so100_jiti):
    result = subprocess.run([
        str(BIN / "lerobot-rollout"), "--robot.type=so100_sim", f"--robot.cameras={SIM_CAMERAS}",
        f"--policy.path={so100_jiti}", "--inference.type=rtc", "--strategy.type=base", "--duration=1",
        f"--task={TASK}", "--device=cpu", "--play_sounds=false",
    ], capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
    assert "RTC inference is not supported by policy type 'jiti'" in result.stderr
    assert "--inference.type=sync" in result.stderr


@pytest.mark.slow  # the README's whole SO-100 example (~2.5 min on the 2-core CPU), in the default run
def test_sim_workflow_example_runs_end_to_end(tmp_path):
    """examples/so100/sim_workflow.sh: demos -> labels -> lerobot-train (critic) -> lerobot-rollout with jiti.

    Both rollouts are `lerobot-rollout --strategy.type=episodic` on so100_sim: the recorded datasets have the
    SO-100's features, and their episodes their intended length (4 s at 10 Hz = 40 frames). The loop is real
    time, so a slow decision drops ticks: idle, the 2-core CPU records 38 / 38 demo frames and 32 with jiti (its
    N = 8 decisions take 0.3-0.45 s). At least half is asked for (a loaded machine drops more); with the cameras'
    shadows on (215 ms per image, before `shadows: bool = False`) the first episode had one frame."""
    import os

    work = tmp_path / "workflow"
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}", DEMO_EPISODES="2", TRAIN_STEPS="20",
               JITI_EPISODES="1")
    example = Path(__file__).resolve().parents[2] / "examples" / "so100" / "sim_workflow.sh"
    result = subprocess.run(["bash", str(example), str(work)], capture_output=True, text=True, env=env, timeout=1500)
    assert result.returncode == 0, result.stderr[-4000:]
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    intended = 40  # --dataset.episode_time_s=4 at --dataset.fps=10
    demos = LeRobotDataset("local/rollout_so100_sim_demos", root=work / "demos", video_backend="pyav")
    assert demos.meta.total_episodes == 2 and demos.meta.robot_type == "so100_sim"
    assert all(intended // 2 <= n <= intended for n in demos.meta.episodes["length"]), demos.meta.episodes["length"]
    features = demos.meta.features
    assert features["observation.state"]["names"] == [f"{m}.pos" for m in MOTORS]
    assert features["action"]["names"] == [f"{m}.pos" for m in MOTORS]
    assert features["observation.images.front"]["dtype"] == "video"
    assert tuple(features["observation.images.wrist"]["shape"]) == (96, 128, 3)
    assert "next.reward" not in features  # a rollout records no reward: the labels add it
    frame = demos[3]
    assert frame["observation.images.front"].shape == (3, 96, 128) and frame["task"] == TASK

    rewarded = LeRobotDataset("local/so100_sim_rewarded", root=work / "rewarded", video_backend="pyav")
    assert float(np.asarray(rewarded.hf_dataset.with_format("numpy")["next.reward"]).sum()) > 0
    assert (work / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
    episodes = [json.loads(line) for line in (work / "jiti_stats" / "jiti_episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 1 and episodes[0]["decisions"] > 0
    jiti_rollout = LeRobotDataset("local/rollout_so100_sim_jiti", root=work / "jiti_rollout", video_backend="pyav")
    assert jiti_rollout.meta.total_episodes == 1 and "next.reward" not in jiti_rollout.meta.features
    assert intended // 2 <= jiti_rollout.meta.episodes["length"][0] <= intended
    assert sorted(p.name for p in (work / "plots").iterdir())[-1] == "summary.png"
