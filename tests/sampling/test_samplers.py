"""Samplers: shared encoding equals naive replication, and candidate 0 is the base policy's own chunk."""

from __future__ import annotations

import logging

import pytest
import torch

from lerobot_jiti.policies.jiti.base_loading import load_base_policy, load_processors
from lerobot_jiti.sampling import make_sampler
from lerobot_jiti.sampling.flow_matching import NaiveReplicationSampler, SmolVLASharedPrefixSampler


def smolvla_batch(folder, batch_size: int = 2, seed: int = 0) -> dict:
    generator = torch.Generator().manual_seed(seed)
    preprocessor, _ = load_processors(folder, device="cpu")
    raw = {
        "observation.state": torch.randn(batch_size, 8, generator=generator),
        "observation.images.image": torch.rand(batch_size, 3, 64, 64, generator=generator),
        "observation.images.image2": torch.rand(batch_size, 3, 64, 64, generator=generator),
        "task": ["pick up the ketchup"] * batch_size,
    }
    return preprocessor(raw)


def state_batch(batch_size: int = 2, seed: int = 0) -> dict:
    generator = torch.Generator().manual_seed(seed)
    return {
        "observation.state": torch.randn(batch_size, 8, generator=generator),
        "observation.environment_state": torch.randn(batch_size, 6, generator=generator),
    }


def test_smolvla_shared_prefix_matches_naive_and_base(tiny_smolvla):
    base = load_base_policy(str(tiny_smolvla), None, "cpu")
    shared = SmolVLASharedPrefixSampler(base)
    naive = NaiveReplicationSampler(base)
    batch = smolvla_batch(tiny_smolvla)
    noise = shared.draw_noise(2, 8, torch.device("cpu"), torch.Generator().manual_seed(1))
    assert noise.shape == (2, 8, base.config.chunk_size, base.config.max_action_dim)

    encoding = shared.encode(batch)
    assert encoding.features.shape == (2, shared.feature_dim)
    candidates = shared.decode(encoding, noise)
    assert candidates.shape == (2, 8, base.config.n_action_steps, 7)  # (B, N, H, D)
    reference = naive.decode(naive.encode(batch), noise)
    torch.testing.assert_close(candidates, reference, atol=1e-5, rtol=1e-4)

    # Candidate 0 is exactly what the base policy would execute with that noise.
    base.reset()
    own = base.predict_action_chunk(dict(batch), noise=noise[:, 0])[:, : base.config.n_action_steps]
    torch.testing.assert_close(shared.decode_default(encoding, noise[:, 0]), own, atol=1e-5, rtol=1e-4)
    # Candidates differ from each other (the noise matters), and decoding twice is repeatable.
    assert (candidates[:, 0] - candidates[:, 1]).abs().max() > 1e-4
    torch.testing.assert_close(shared.decode(encoding, noise), candidates)


def test_diffusion_shared_encoding_matches_naive_and_base(tiny_diffusion):
    base = load_base_policy(str(tiny_diffusion), None, "cpu")
    sampler = make_sampler(base, "auto", allow_fallback=False, perturbation_scale=0.05)
    assert sampler.name == "diffusion"
    batch = sampler.observe(state_batch())
    encoding = sampler.encode(batch)
    assert encoding.features.shape == (2, sampler.feature_dim)
    noise = torch.randn(2, 4, *sampler.noise_shape, generator=torch.Generator().manual_seed(3))

    torch.manual_seed(11)
    candidates = sampler.decode(encoding, noise)
    assert candidates.shape == (2, 4, base.config.n_action_steps, 7)
    # Naive: replicate the observation history 4 times, same global RNG state (DDPM draws per-step noise).
    torch.manual_seed(11)
    repeated = {k: v.repeat_interleave(4, dim=0) for k, v in batch.items()}
    naive = base.diffusion.generate_actions(repeated, noise=noise.flatten(0, 1)).reshape(candidates.shape)
    torch.testing.assert_close(candidates, naive, atol=1e-5, rtol=1e-4)

    torch.manual_seed(5)
    default = sampler.decode_default(encoding, noise[:, 0])
    torch.manual_seed(5)
    own = base.diffusion.generate_actions(batch, noise=noise[:, 0])
    torch.testing.assert_close(default, own, atol=1e-5, rtol=1e-4)


def test_perturbation_fallback_keeps_candidate_zero(tiny_act, caplog):
    base = load_base_policy(str(tiny_act), None, "cpu")
    with caplog.at_level("WARNING"):
        sampler = make_sampler(base, "auto", allow_fallback=True, perturbation_scale=0.1)
    assert sampler.name == "perturbation"
    assert "no stochastic sampler" in caplog.text
    batch = state_batch()
    encoding = sampler.encode(batch)
    noise = sampler.draw_noise(2, 5, torch.device("cpu"), torch.Generator().manual_seed(0))
    candidates = sampler.decode(encoding, noise)
    assert candidates.shape == (2, 5, base.config.n_action_steps, 7)
    base.reset()
    own = base.predict_action_chunk(batch)[:, : base.config.n_action_steps]
    torch.testing.assert_close(sampler.decode_default(encoding, noise[:, 0]), own)
    spread = (candidates - own.unsqueeze(1)).std()
    assert 0.05 < float(spread) < 0.2


def test_deterministic_base_without_fallback_is_refused(tiny_act):
    base = load_base_policy(str(tiny_act), None, "cpu")
    with pytest.raises(ValueError, match="no candidate sampler.*allow_fallback_sampler"):
        make_sampler(base, "auto", allow_fallback=False, perturbation_scale=0.1)


def test_a_ddpm_base_is_warned_about_a_ddim_one_is_not(tiny_diffusion, tmp_path, caplog):
    from lerobot_jiti.sampling.diffusion import DiffusionSampler
    from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy

    ddim = build_tiny_state_policy("diffusion", tmp_path / "ddim", noise_scheduler_type="DDIM")
    with caplog.at_level(logging.WARNING, logger="lerobot_jiti.sampling.diffusion"):
        DiffusionSampler(load_base_policy(str(ddim), None, "cpu"))
        assert "DDPM" not in caplog.text
        DiffusionSampler(load_base_policy(str(tiny_diffusion), None, "cpu"))
    assert "samples with DDPM" in caplog.text and "noise_scheduler_type=DDIM" in caplog.text


def test_sampler_choice_must_fit_the_base(tiny_diffusion):
    base = load_base_policy(str(tiny_diffusion), None, "cpu")
    with pytest.raises(ValueError, match="does not apply to base policy type 'diffusion'"):
        make_sampler(base, "shared_prefix", allow_fallback=True, perturbation_scale=0.1)


def test_noise_shape_is_checked(tiny_smolvla):
    base = load_base_policy(str(tiny_smolvla), None, "cpu")
    sampler = SmolVLASharedPrefixSampler(base)
    encoding = sampler.encode(smolvla_batch(tiny_smolvla))
    with pytest.raises(ValueError, match="expects noise shaped"):
        sampler.decode(encoding, torch.randn(2, 3, 5, 5))
