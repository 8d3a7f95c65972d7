"""`lerobot-eval` (unchanged) drives the jiti policy on the plugin's `jiti_reach` env, in every mode."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lerobot.scripts.lerobot_eval import main as lerobot_eval_main

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from tests.cli_calls import call_lerobot_script

LEROBOT_EVAL = str(Path(sys.executable).with_name("lerobot-eval"))


def lerobot_eval(output_dir: Path, *policy_args: str, seed: int = 1000, in_process: bool = True
                 ) -> tuple[dict, list[dict]]:
    """`lerobot-eval` on 2 synchronous jiti_reach episodes; in this process unless `in_process=False` (the
    installed script, which must find the plugin by itself)."""
    args = [
        *policy_args,
        "--policy.device=cpu",
        f"--policy.stats_dir={output_dir}",
        "--env.type=jiti_reach",
        "--env.episode_length=20",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=false",  # worker processes would re-import torch and LeRobot (~11 s)
        f"--seed={seed}",
        f"--output_dir={output_dir}",
    ]
    if in_process:
        result = call_lerobot_script(lerobot_eval_main, *args)
    else:
        env = {**os.environ, "HF_HUB_OFFLINE": "1"}
        result = subprocess.run([LEROBOT_EVAL, *args], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    info = json.loads((output_dir / "eval_info.json").read_text())
    episodes = [json.loads(line) for line in (output_dir / "jiti_episodes.jsonl").read_text().splitlines()]
    return info, episodes


@pytest.mark.parametrize(
    ("mode_args", "check"),
    [
        (["--policy.mode=off", "--policy.num_candidates=1"], "off"),
        (["--policy.mode=full", "--policy.num_candidates=4"], "full"),
        (["--policy.mode=jiti", "--policy.threshold=0.0", "--policy.num_candidates=4"], "jiti"),
    ],
)
def test_eval_runs_every_mode(tiny_smolvla, tmp_path, mode_args, check):
    info, episodes = lerobot_eval(
        tmp_path, "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}", *mode_args,
        in_process=check != "jiti",
    )
    assert info["overall"]["n_episodes"] == 2
    assert len(episodes) == 2
    for episode in episodes:
        assert episode["decisions"] == 2  # 20 steps, n_action_steps = 10
        assert episode["steps"] == [0, 10]
        if check == "off":
            assert episode["interventions"] == 0 and episode["chosen_index"] == [0, 0]
        elif check == "full":
            assert episode["interventions"] == 2
            assert all(0 <= i < 4 for i in episode["chosen_index"])
        else:
            assert episode["intervened"] == [dq > 0.0 for dq in episode["dq"]]
            assert episode["intervened"][0] is False


def test_saved_checkpoint_reloads_through_policy_path(tiny_smolvla, tmp_path):
    policy = JitiPolicy(
        JitiConfig(
            base_policy_path=str(tiny_smolvla), mode="full", num_candidates=4, device="cpu", push_to_hub=False
        )
    )
    checkpoint = tmp_path / "jiti_checkpoint"
    policy.save_pretrained(checkpoint)
    first_info, first = lerobot_eval(tmp_path / "run1", f"--policy.path={checkpoint}")
    second_info, second = lerobot_eval(tmp_path / "run2", f"--policy.path={checkpoint}")
    rewards = [t["metrics"]["sum_rewards"] for t in first_info["per_task"]]
    assert rewards == [t["metrics"]["sum_rewards"] for t in second_info["per_task"]]
    assert [e["chosen_index"] for e in first] == [e["chosen_index"] for e in second]
    assert [e["q"] for e in first] == [e["q"] for e in second]
    assert all(e["interventions"] == 2 for e in first)  # the saved mode (full) came back


def test_rollout_loader_builds_the_checkpoint(tiny_smolvla, tmp_path):
    """lerobot-rollout loads `--policy.path` through `_load_pretrained_policy`; it must give a JitiPolicy."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.rollout.context import _load_pretrained_policy

    JitiPolicy(
        JitiConfig(base_policy_path=str(tiny_smolvla), device="cpu", push_to_hub=False)
    ).save_pretrained(tmp_path / "ckpt")
    config = PreTrainedConfig.from_pretrained(tmp_path / "ckpt")
    config.pretrained_path = tmp_path / "ckpt"
    policy = _load_pretrained_policy(config)
    assert isinstance(policy, JitiPolicy) and policy.config.mode == "jiti"
