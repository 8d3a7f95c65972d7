"""GR00T N1.7 as a base through the user's entry points, with LeRobot's unchanged scripts and the tiny offline
GR00T: `lerobot-eval` (jiti_reach in every mode; libero_elegant with both cameras) and `lerobot-rollout` on `so100_sim`;
`lerobot-train` refuses a critic over a GR00T base with the reason."""

from __future__ import annotations

import pytest
from lerobot.scripts.lerobot_train import main as lerobot_train_main

from lerobot_jiti.policies.jiti.configuration_jiti import JitiSettingsError
from tests.cli.test_lerobot_train import jiti_train_args
from tests.cli.test_pi_bases_through_clis import (
    MODES,
    check_jiti_reach_eval,
    check_libero_camera_eval,
    check_so100_sim_rollout,
)
from tests.cli_calls import call_lerobot_script


@pytest.mark.parametrize("mode", list(MODES))
def test_lerobot_eval_on_jiti_reach_with_groot_in_every_mode(tiny_groot, tmp_path, mode):
    check_jiti_reach_eval(tiny_groot, tmp_path, mode)


def test_lerobot_eval_on_libero_elegant_cameras_with_groot(tiny_groot, tmp_path):
    check_libero_camera_eval(tiny_groot, tmp_path, "jiti")


def test_lerobot_train_refuses_a_critic_on_a_groot_base(tiny_groot, reward_dataset, tmp_path):
    """GR00T's preprocessor packs s_t and s_{t+K} into one clip: training is refused before any update, in the one
    line lerobot-* CLIs print for a refused jiti setting."""
    with pytest.raises(JitiSettingsError, match="training a critic on a GR00T N1.7 base is not supported yet"):
        call_lerobot_script(lerobot_train_main, "--policy.type=jiti", *jiti_train_args(tiny_groot, reward_dataset, tmp_path),
                            f"--output_dir={tmp_path / 'train'}", "--batch_size=8", "--steps=4")
    assert not (tmp_path / "train" / "checkpoints").exists()


def test_lerobot_rollout_runs_jiti_over_groot_on_so100_sim(tmp_path, monkeypatch):
    from lerobot_jiti.testing.tiny_groot import build_tiny_groot

    base = build_tiny_groot(tmp_path / "base", state_dim=6, action_dim=6, camera_names=("front", "wrist"))
    check_so100_sim_rollout(base, tmp_path, monkeypatch)
