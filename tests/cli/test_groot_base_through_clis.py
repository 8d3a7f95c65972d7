"""GR00T N1.7 as a base through the user's entry points, with LeRobot's unchanged scripts and the tiny offline
GR00T: `lerobot-eval` (jiti_reach in every mode; libero_elegant with both cameras) and `lerobot-rollout` on `so100_sim`;
`lerobot-train` trains a critic on the backbone features through the feature cache (and refuses to without it)."""

from __future__ import annotations

import pytest
import torch
from lerobot.scripts.lerobot_train import main as lerobot_train_main

from lerobot_jiti.policies.jiti.configuration_jiti import JitiSettingsError
from lerobot_jiti.policies.jiti.base_loading import load_processors
from tests.cli.test_lerobot_train import jiti_train_args
from tests.cli.test_pi_bases_through_clis import (
    MODES,
    check_jiti_reach_eval,
    check_libero_camera_eval,
    check_so100_sim_rollout,
    train_critic_on_base_features,
)
from tests.cli_calls import call_lerobot_script


@pytest.mark.parametrize("mode", list(MODES))
def test_lerobot_eval_on_jiti_reach_with_groot_in_every_mode(tiny_groot, tmp_path, mode):
    check_jiti_reach_eval(tiny_groot, tmp_path, mode)


def test_lerobot_eval_on_libero_elegant_cameras_with_groot(tiny_groot, tmp_path):
    check_libero_camera_eval(tiny_groot, tmp_path, "jiti")


def test_lerobot_train_trains_a_critic_on_groot_backbone_features(tiny_groot, reward_dataset, tmp_path):
    """Through the feature cache (every frame encoded on its own); the training batches reach GR00T's preprocessor
    as s_t alone (`CurrentFrameStep`), their actions normalized and cut back from its padded layout. The trained
    checkpoint acts on an inference observation."""
    from lerobot_jiti.policies.jiti.processor_jiti import CurrentFrameStep

    policy = train_critic_on_base_features(tiny_groot, reward_dataset, tmp_path)
    checkpoint = tmp_path / "train" / "checkpoints" / "000004" / "pretrained_model"
    low, high = policy.calql.box.low, policy.calql.box.high
    assert low.shape == high.shape == (3, 7) and low.min() >= -1.05 and high.max() <= 1.05  # GR00T's [-1, 1] space
    preprocessor, _ = load_processors(checkpoint, device="cpu")  # what lerobot-eval --policy.path loads
    assert isinstance(preprocessor.steps[0], CurrentFrameStep)
    raw = {"observation.state": torch.randn(2, 8), "observation.images.image": torch.rand(2, 3, 64, 64),
           "observation.images.image2": torch.rand(2, 3, 64, 64), "task": ["pick up the ketchup"] * 2}
    batch = preprocessor(raw)
    torch.testing.assert_close(batch["pixel_values"], load_processors(tiny_groot, device="cpu")[0](raw)["pixel_values"])
    policy.reset()
    chunk = policy.predict_action_chunk(batch)
    assert chunk.shape == (2, 10, 7) and torch.isfinite(chunk).all()


def test_lerobot_train_refuses_a_groot_critic_without_the_feature_cache(tiny_groot, reward_dataset, tmp_path):
    """Without the cache, s_{t+K} would have to be encoded from the packed batch: refused before any update, in the
    one line lerobot-* CLIs print for a refused jiti setting."""
    with pytest.raises(JitiSettingsError, match="needs the feature cache"):
        call_lerobot_script(lerobot_train_main, "--policy.type=jiti", *jiti_train_args(tiny_groot, reward_dataset, tmp_path),
                            "--policy.feature_cache=false", f"--output_dir={tmp_path / 'train'}", "--batch_size=8",
                            "--steps=4")
    assert not (tmp_path / "train" / "checkpoints").exists()


def test_lerobot_rollout_runs_jiti_over_groot_on_so100_sim(tmp_path, monkeypatch):
    from lerobot_jiti.testing.tiny_groot import build_tiny_groot

    base = build_tiny_groot(tmp_path / "base", state_dim=6, action_dim=6, camera_names=("front", "wrist"))
    check_so100_sim_rollout(base, tmp_path, monkeypatch)
