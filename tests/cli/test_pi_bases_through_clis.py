"""pi0 / pi0.5 bases through the user's entry points: `lerobot-eval` (jiti_reach, and libero_elegant with cameras)
in every mode, `lerobot-train` (a critic on the PaliGemma prefix features, through the feature cache) and
`lerobot-rollout` on `so100_sim`, all with LeRobot's unchanged scripts and the tiny offline pi bases."""

from __future__ import annotations

import json

import pytest
import torch
from lerobot.scripts.lerobot_train import main as lerobot_train_main
from safetensors.torch import load_file

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from tests.cli.test_lerobot_eval import lerobot_eval
from tests.cli.test_libero_elegant_eval import camera_eval
from tests.cli.test_lerobot_train import jiti_train_args
from tests.cli_calls import call_lerobot_script

MODES = {
    "off": ["--policy.mode=off"],
    "full": ["--policy.mode=full", "--policy.num_candidates=4"],
    "jiti": ["--policy.mode=jiti", "--policy.threshold=0.0", "--policy.num_candidates=4"],
}


def check_decisions(episodes: list[dict], mode: str, num_candidates: int = 4) -> None:
    for episode in episodes:
        if mode == "off":
            assert episode["interventions"] == 0 and set(episode["chosen_index"]) == {0}
        elif mode == "full":
            assert episode["interventions"] == episode["decisions"]
            assert all(0 <= i < num_candidates for i in episode["chosen_index"])
        else:
            assert episode["intervened"] == [dq > 0.0 for dq in episode["dq"]] and not episode["intervened"][0]


def check_jiti_reach_eval(base, tmp_path, mode: str) -> None:
    """`lerobot-eval --policy.type=jiti` over `base` on jiti_reach: 2 episodes of 20 steps, chunks of 10."""
    info, episodes = lerobot_eval(tmp_path, "--policy.type=jiti", f"--policy.base_policy_path={base}", *MODES[mode])
    assert info["overall"]["n_episodes"] == 2
    assert [e["decisions"] for e in episodes] == [2, 2]
    check_decisions(episodes, mode)


@pytest.mark.parametrize("mode", list(MODES))
def test_lerobot_eval_on_jiti_reach_with_pi05_in_every_mode(tiny_pi05, tmp_path, mode):
    check_jiti_reach_eval(tiny_pi05, tmp_path, mode)


def test_lerobot_eval_on_jiti_reach_with_pi0(tiny_pi0, tmp_path):
    info, episodes = lerobot_eval(tmp_path, "--policy.type=jiti", f"--policy.base_policy_path={tiny_pi0}",
                                  *MODES["full"])
    assert info["overall"]["n_episodes"] == 2
    check_decisions(episodes, "full")


def check_libero_camera_eval(base, tmp_path, mode: str) -> None:
    """One short LIBERO-Elegant episode over `base`: the two 64 px cameras, the 8-D state and the task prompt reach
    it (12 steps, chunks of 10)."""
    evaluated = camera_eval(base, tmp_path, *MODES[mode], "--policy.critic_errors=raise")
    assert evaluated.returncode == 0, evaluated.stderr[-4000:]
    assert json.loads((tmp_path / "eval_info.json").read_text())["overall"]["n_episodes"] == 1
    episodes = [json.loads(line) for line in (tmp_path / "jiti_episodes.jsonl").read_text().splitlines()]
    assert [e["decisions"] for e in episodes] == [2]
    check_decisions(episodes, mode)


@pytest.mark.parametrize("mode", list(MODES))
def test_lerobot_eval_on_libero_elegant_cameras_with_pi05(tiny_pi05, tmp_path, mode):
    check_libero_camera_eval(tiny_pi05, tmp_path, mode)


def train_critic_on_base_features(base, dataset, tmp_path) -> JitiPolicy:
    """`lerobot-train --policy.type=jiti` over `base` for 4 updates through the feature cache: one 64-wide base feature
    per frame of the 4 x 24-frame dataset, all varying; returns the reloaded checkpoint."""
    output_dir = tmp_path / "train"
    trained = call_lerobot_script(
        lerobot_train_main,
        "--policy.type=jiti",
        *jiti_train_args(base, dataset, tmp_path),
        "--policy.critic_feature_source=base",
        f"--output_dir={output_dir}",
        "--batch_size=8",
        "--steps=4",
        "--save_freq=4",
        "--log_freq=2",
    )
    assert trained.returncode == 0, trained.stderr[-4000:]
    caches = list((tmp_path / "cache").glob("*.safetensors"))
    assert len(caches) == 1, "the feature cache was not built"
    features = load_file(caches[0])["features"]
    assert features.shape == (96, 64), "not one base feature (width 64) per frame (4 x 24)"
    assert features.std(dim=0).min() > 0, "a feature does not vary over the frames"
    policy = JitiPolicy.from_pretrained(output_dir / "checkpoints" / "000004" / "pretrained_model")
    assert policy.features.source_name == "shared_prefix" and policy.features.dim == 64
    return policy


def test_lerobot_train_trains_a_critic_on_pi05_prefix_features(tiny_pi05, reward_dataset, tmp_path):
    train_critic_on_base_features(tiny_pi05, reward_dataset, tmp_path)


def check_so100_sim_rollout(base, tmp_path, monkeypatch) -> None:
    """`lerobot-rollout --robot.type=so100_sim` with jiti (mode full, N = 8) over a 6-joint `base` with front and
    wrist cameras: every executed chunk is one of the base's candidates."""
    import sys

    from lerobot.scripts.lerobot_rollout import main

    from tests.robots.test_so100 import SIM_CAMERAS, TASK, record_decisions

    JitiPolicy(JitiConfig(base_policy_path=str(base), device="cpu", push_to_hub=False, seed=0,
                          critic_errors="raise")).save_pretrained(tmp_path / "jiti")
    decisions = record_decisions(monkeypatch)
    monkeypatch.setattr(sys, "argv", [
        "lerobot-rollout", "--robot.type=so100_sim", f"--robot.cameras={SIM_CAMERAS}",
        f"--policy.path={tmp_path / 'jiti'}", "--policy.mode=full", "--strategy.type=base", "--duration=2",
        "--fps=10", f"--task={TASK}", "--device=cpu", "--play_sounds=false",
    ])
    main()
    assert decisions and all(c.shape == (1, 8, 10, 6) for _, c in decisions)
    for chosen, candidates in decisions:
        assert any(torch.equal(chosen[0], candidates[0, i]) for i in range(candidates.shape[1]))


def test_lerobot_rollout_runs_jiti_over_pi05_on_so100_sim(tmp_path, monkeypatch):
    from lerobot_jiti.testing.tiny_pi.build import build_tiny_pi

    base = build_tiny_pi(tmp_path / "base", kind="pi05", state_dim=6, action_dim=6, camera_names=("front", "wrist"))
    check_so100_sim_rollout(base, tmp_path, monkeypatch)
