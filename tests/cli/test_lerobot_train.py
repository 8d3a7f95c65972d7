"""`lerobot-train` (unchanged) trains the jiti critic; the checkpoint resumes and loads in `lerobot-eval`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from lerobot.scripts.lerobot_eval import main as lerobot_eval_main
from lerobot.scripts.lerobot_train import main as lerobot_train_main
from safetensors.torch import load_file

from tests.cli_calls import call_lerobot_script

BIN = Path(sys.executable).parent
TRAIN_CONFIG = Path(__file__).resolve().parents[2] / "policies" / "jiti_critic_train.json"


def run(command: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    return result


def jiti_train_args(base: Path, dataset: Path, tmp_path: Path) -> list[str]:
    """The lerobot-train arguments every run here shares: tiny base, local dataset, offline, CPU."""
    return [
        f"--policy.base_policy_path={base}",
        "--policy.critic_chunk_length=3",
        f"--policy.feature_cache_dir={tmp_path / 'cache'}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        "--dataset.repo_id=local/jiti_synthetic",
        f"--dataset.root={dataset}",
        "--wandb.enable=false",
        "--num_workers=0",
    ]


def test_train_resume_and_evaluate(tiny_smolvla, reward_dataset, tmp_path):
    """Train from the shipped config, resume, evaluate, and check the checkpoint holds the training state."""
    output_dir = tmp_path / "train"
    result = run([
        str(BIN / "lerobot-train"),
        f"--config_path={TRAIN_CONFIG}",  # the shipped config with the paper's settings
        *jiti_train_args(tiny_smolvla, reward_dataset, tmp_path),
        "--policy.optimizer_lr=1e-3",
        f"--output_dir={output_dir}",
        "--batch_size=8",
        "--steps=6",
        "--log_freq=3",
        "--save_freq=6",
    ])
    log = result.stdout + result.stderr
    for diagnostic in ("td_loss", "cql_diff", "bound_rate", "q_data", "q_ood_random", "q_policy", "actor_entropy"):
        assert diagnostic in log
    checkpoint = output_dir / "checkpoints" / "000006" / "pretrained_model"
    first = load_file(checkpoint / "model.safetensors")
    assert any(key.startswith("calql.target_critic.") for key in first)
    assert (checkpoint / "policy_preprocessor.json").is_file()
    assert list((tmp_path / "cache").glob("*.safetensors")), "the feature cache was not built"

    # resumed and evaluated in this process (the first run above is the installed script)
    resumed_run = call_lerobot_script(lerobot_train_main, f"--config_path={checkpoint / 'train_config.json'}",
                                      "--resume=true", "--steps=10")
    assert resumed_run.returncode == 0, resumed_run.stderr[-4000:]
    resumed = output_dir / "checkpoints" / "last"
    assert json.loads((resumed / "training_state" / "training_step.json").read_text())["step"] == 10
    second = load_file(resumed / "pretrained_model" / "model.safetensors")
    key = "critic.q_heads.0.0.weight"
    assert not (first[key] == second[key]).all(), "resuming did not keep training the critic"

    eval_dir = tmp_path / "eval"
    evaluated = call_lerobot_script(
        lerobot_eval_main,
        f"--policy.path={resumed / 'pretrained_model'}",
        "--policy.device=cpu",
        f"--policy.stats_dir={eval_dir}",
        "--env.type=jiti_reach",
        "--env.episode_length=20",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=false",
        f"--output_dir={eval_dir}",
    )
    assert evaluated.returncode == 0, evaluated.stderr[-4000:]
    assert json.loads((eval_dir / "eval_info.json").read_text())["overall"]["n_episodes"] == 2
    episodes = [json.loads(line) for line in (eval_dir / "jiti_episodes.jsonl").read_text().splitlines()]
    assert all(len(e["q"]) == e["decisions"] == 2 for e in episodes)


def test_two_processes_share_one_feature_cache(tiny_smolvla, reward_dataset, tmp_path):
    """LeRobot's documented multi-GPU launch, here with 2 CPU processes (gloo): the cache is built once."""
    result = run([
        str(BIN / "accelerate"),
        "launch",
        "--multi_gpu",
        "--num_processes=2",
        "--num_machines=1",
        "--mixed_precision=no",
        "--dynamo_backend=no",
        str(BIN / "lerobot-train"),
        "--policy.type=jiti",
        *jiti_train_args(tiny_smolvla, reward_dataset, tmp_path),
        f"--output_dir={tmp_path / 'train'}",
        "--batch_size=4",
        "--steps=4",
        "--save_freq=4",
    ])
    log = result.stdout + result.stderr
    assert "Effective batch size: 4 x 2 = 8" in log
    assert log.count("jiti feature cache:   0%") == 1, "the feature cache was built more than once"
    assert (tmp_path / "train" / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors").is_file()
