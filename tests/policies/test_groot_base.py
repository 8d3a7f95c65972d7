"""GR00T N1.7 as a base: LeRobot's own `groot` policy over a tiny offline Qwen3-VL, sampled through one backbone
pass whose projected tokens are the critic's features, with LeRobot's own denoising loop run on given noises."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from lerobot.policies.groot import groot_n1_7
from lerobot.policies.groot.groot_n1_7 import GR00TN17ActionHead
from lerobot.policies.groot.modeling_groot import GrootPolicy

from lerobot_jiti.lerobot_compat import LeRobotInternalsChanged, groot_model
from lerobot_jiti.policies.jiti.base_loading import load_base_policy, load_processors
from lerobot_jiti.sampling import make_sampler
from lerobot_jiti.sampling.groot import GrootSharedBackboneSampler
from tests.policies.test_pi_bases import (
    check_save_and_reload_give_identical_actions,
    check_the_critic_scores_the_sampling_pass,
)
from tests.sampling.test_samplers import smolvla_batch as camera_batch


def test_the_tiny_groot_is_lerobots_own_model_at_tiny_size(tiny_groot):
    base = load_base_policy(str(tiny_groot), None, "cpu")
    assert isinstance(base, GrootPolicy) and base.config.type == "groot"
    assert sum(p.numel() for p in base.parameters()) < 1_000_000
    backbone = groot_model(base).backbone.model
    assert backbone.config.text_config.hidden_size == 64 and backbone.config.vision_config.hidden_size == 32
    assert Path(base.config.base_model_path) == tiny_groot / "gr00t_n1_7"
    batch = camera_batch(tiny_groot)  # the saved preprocessor tokenizes with the local Qwen3-VL folder, offline
    image_tokens = (batch["input_ids"] == backbone.config.image_token_id).sum(dim=1)
    assert image_tokens.tolist() == [8, 8]  # two 64 px cameras, 4 merged 32 px patches each


def test_the_shared_backbone_sampler_matches_the_base(tiny_groot):
    """Candidate 0 is the chunk GrootPolicy.predict_action_chunk returns when its internal noise draw yields the same
    noise; the candidates differ by noise only, and a batch of N decodes as N single ones."""
    base = load_base_policy(str(tiny_groot), None, "cpu")
    sampler = make_sampler(base, "auto", allow_fallback=False, perturbation_scale=0.1)
    assert isinstance(sampler, GrootSharedBackboneSampler)
    assert sampler.noise_shape == (10, 16) and sampler.n_action_steps == 10
    batch = camera_batch(tiny_groot)
    encoding = sampler.encode(batch)
    assert encoding.features.shape == (2, sampler.feature_dim) == (2, 64)

    torch.manual_seed(7)
    own = base.predict_action_chunk(dict(batch))
    torch.manual_seed(7)
    same_noise = torch.randn(2, *sampler.noise_shape)  # the draw predict_action_chunk made
    torch.testing.assert_close(sampler.decode_default(encoding, same_noise), own, atol=1e-5, rtol=1e-4)

    noise = sampler.draw_noise(2, 6, torch.device("cpu"), torch.Generator().manual_seed(1))
    candidates = sampler.decode(encoding, noise)
    assert candidates.shape == (2, 6, 10, 7)  # (B, N, H, D)
    assert (candidates[:, 0] - candidates[:, 1]).abs().max() > 1e-4
    one_by_one = torch.stack([sampler.decode_default(encoding, noise[:, i]) for i in range(6)], dim=1)
    torch.testing.assert_close(candidates, one_by_one, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(sampler.decode(encoding, noise), candidates)  # the encoding is left intact


def test_the_sampler_runs_under_the_bases_bf16_autocast(tiny_groot):
    """The published GR00T recipe runs the model under bf16 autocast (`use_bf16`, the config's default); the
    sampler does too, so candidate 0 is still the base's own chunk for the same noise."""
    base = load_base_policy(str(tiny_groot), None, "cpu")
    base.config.use_bf16 = True
    sampler = GrootSharedBackboneSampler(base)
    batch = camera_batch(tiny_groot)
    torch.manual_seed(11)
    own = base.predict_action_chunk(dict(batch))
    torch.manual_seed(11)
    same_noise = torch.randn(2, *sampler.noise_shape)
    candidate = sampler.decode_default(sampler.encode(batch), same_noise)
    assert candidate.dtype == torch.float32
    torch.testing.assert_close(candidate, own.float(), atol=1e-5, rtol=1e-4)
    base.config.use_bf16 = False
    fp32 = sampler.decode_default(sampler.encode(batch), same_noise)
    assert (fp32 - candidate).abs().max() > 1e-4  # the autocast did change the arithmetic


def test_the_state_and_the_images_reach_the_chunks(tiny_groot):
    base = load_base_policy(str(tiny_groot), None, "cpu")
    sampler = GrootSharedBackboneSampler(base)
    batch, other = camera_batch(tiny_groot, seed=0), camera_batch(tiny_groot, seed=5)
    other_state = {**batch, "state": other["state"]}  # GR00T's padded state, read by the action head
    other_images = {**batch, "pixel_values": other["pixel_values"]}  # the backbone's image patches
    noise = sampler.draw_noise(2, 3, torch.device("cpu"), torch.Generator().manual_seed(2))
    reference = sampler.decode(sampler.encode(batch), noise)
    assert (sampler.decode(sampler.encode(other_state), noise) - reference).abs().max() > 1e-4
    assert (sampler.decode(sampler.encode(other_images), noise) - reference).abs().max() > 1e-4


def test_the_critic_scores_the_features_of_the_sampling_pass(tiny_groot, monkeypatch):
    """GR00T: the projected backbone tokens of the sampling pass."""
    check_the_critic_scores_the_sampling_pass(tiny_groot, monkeypatch)


def test_save_and_reload_give_identical_actions(tiny_groot, tmp_path):
    check_save_and_reload_give_identical_actions(tiny_groot, tmp_path)


def test_a_relative_action_base_is_refused(tiny_groot):
    base = load_base_policy(str(tiny_groot), None, "cpu")
    base.config.use_relative_actions = True
    with pytest.raises(ValueError, match="use_relative_actions=true"):
        make_sampler(base, "auto", allow_fallback=False, perturbation_scale=0.1)


def test_a_lerobot_that_draws_the_noise_otherwise_is_refused(tiny_groot, monkeypatch):
    """The sampler hands LeRobot's loop its noise by answering the loop's one torch.randn; a LeRobot whose loop
    draws twice (or never) would mix in noise the sampler did not choose, so it stops with a clear error."""
    base = load_base_policy(str(tiny_groot), None, "cpu")
    sampler = GrootSharedBackboneSampler(base)
    encoding = sampler.encode(camera_batch(tiny_groot))
    loop = GR00TN17ActionHead.get_action_with_features

    def draws_twice(self, backbone_features, **kwargs):  # a loop of LeRobot's module that draws once more
        groot_n1_7.torch.randn(size=(backbone_features.shape[0], self.config.action_horizon, self.action_dim))
        return loop(self, backbone_features, **kwargs)

    monkeypatch.setattr(GR00TN17ActionHead, "get_action_with_features", draws_twice)
    with pytest.raises(LeRobotInternalsChanged, match="made 2 draws"):
        sampler.decode(encoding, torch.randn(2, 3, *sampler.noise_shape))
    assert groot_n1_7.torch is torch  # the module has its torch back


def test_make_tiny_groot_writes_a_base_that_loads_and_acts(tmp_path):
    """`lerobot-jiti-make-tiny-groot` with another robot's layout (one camera, 6 joints, 4 of 8 steps executed)."""
    from lerobot_jiti.testing.tiny_groot import main
    from tests.cli_calls import call_main

    result = call_main(main, str(tmp_path / "groot"), "--cameras", "front", "--state_dim", "6", "--action_dim", "6",
                       "--chunk_size", "8", "--n_action_steps", "4")
    assert result.returncode == 0, result.stderr
    base = load_base_policy(str(tmp_path / "groot"), None, "cpu")
    assert list(base.config.image_features) == ["observation.images.front"]
    preprocessor, postprocessor = load_processors(tmp_path / "groot", device="cpu")
    batch = preprocessor({"observation.state": torch.zeros(1, 6), "observation.images.front": torch.rand(1, 3, 64, 64),
                          "task": ["put the cube on the target"]})
    sampler = GrootSharedBackboneSampler(base)
    chunk = sampler.decode_default(sampler.encode(batch), torch.randn(1, 8, 16))
    assert chunk.shape == (1, 4, 6) and torch.isfinite(chunk).all()
    assert postprocessor(chunk[:, 0]).shape == (1, 6)


def test_the_current_frame_step_hands_a_packing_base_s_t_alone():
    """A critic-training batch stacks s_t and s_{t+K}; GR00T's preprocessor sees frame 0 of each stacked entry and no
    `_is_pad` masks among the observations (it would take `observation.images.*_is_pad` for cameras), while the
    masks stay in the complementary data. An inference observation passes untouched."""
    from lerobot.processor import TransitionKey
    from lerobot.processor.converters import batch_to_transition

    from lerobot_jiti.policies.jiti.processor_jiti import CurrentFrameStep

    batch = {"observation.state": torch.randn(4, 2, 8), "observation.state_is_pad": torch.tensor([[0, 1]] * 4).bool(),
             "observation.images.image": torch.rand(4, 2, 3, 16, 16),
             "observation.images.image_is_pad": torch.tensor([[0, 1]] * 4).bool(), "task": ["reach"] * 4,
             "action": torch.randn(4, 3, 7)}
    transition = CurrentFrameStep()(batch_to_transition(batch))
    observation = transition[TransitionKey.OBSERVATION]
    assert sorted(observation) == ["observation.images.image", "observation.state"]
    torch.testing.assert_close(observation["observation.state"], batch["observation.state"][:, 0])
    torch.testing.assert_close(observation["observation.images.image"], batch["observation.images.image"][:, 0])
    assert transition[TransitionKey.COMPLEMENTARY_DATA]["observation.state_is_pad"].shape == (4, 2)
    assert transition[TransitionKey.ACTION].shape == (4, 3, 7)  # the chunk's actions are untouched
    inference = batch_to_transition({"observation.state": torch.randn(1, 8), "task": ["reach"]})
    assert CurrentFrameStep()(inference) is inference


def test_groot_normalizes_the_critics_actions_with_its_own_packing_step(tiny_groot):
    """The critic's action space is the base's normalized one; for GR00T that is its packing step's min-max map to
    [-1, 1] (clipped), not the raw actions (GR00T has no NormalizerProcessorStep)."""
    from lerobot_jiti.lerobot_compat import normalize_actions

    from lerobot_jiti.lerobot_compat import is_groot_packing_step

    preprocessor, _ = load_processors(tiny_groot, device="cpu")
    (packing,) = [step for step in preprocessor.steps if is_groot_packing_step(step)]
    packing.stats["action"] = {**packing.stats["action"], "min": torch.full((7,), -2.0), "max": torch.full((7,), 4.0)}
    raw = torch.linspace(-3, 5, 70).reshape(10, 7)
    expected = (2 * (raw + 2) / 6 - 1).clamp(-1, 1)  # min-max onto [-1, 1], outliers clipped
    torch.testing.assert_close(normalize_actions(preprocessor, raw), expected)
