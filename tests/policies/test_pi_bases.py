"""pi0 and pi0.5 as bases: LeRobot's own classes at tiny sizes, sampled through one shared PaliGemma prefix pass
whose hidden states are the critic's features."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from lerobot.policies.pi0 import modeling_pi0
from lerobot.policies.pi0.modeling_pi0 import PI0Policy
from lerobot.policies.pi05 import modeling_pi05
from lerobot.policies.pi05.modeling_pi05 import PI05Policy

from lerobot_jiti.policies.jiti.base_loading import load_base_policy
from lerobot_jiti.sampling import make_sampler
from lerobot_jiti.sampling.flow_matching import NaiveReplicationSampler, PiSharedPrefixSampler
from tests.policies.test_jiti_policy import make_policy, run_decisions
from tests.sampling.test_samplers import smolvla_batch as camera_batch

LEROBOT_CLASS = {"pi05": (PI05Policy, modeling_pi05), "pi0": (PI0Policy, modeling_pi0)}


@pytest.fixture(params=["pi05", "pi0"])
def tiny_pi(request):
    """(kind, checkpoint folder) of each tiny pi base."""
    return request.param, request.getfixturevalue(f"tiny_{request.param}")


def test_the_tiny_pi_is_lerobots_own_model_at_tiny_size(tiny_pi):
    kind, folder = tiny_pi
    policy_class, modeling = LEROBOT_CLASS[kind]
    base = load_base_policy(str(folder), None, "cpu")
    assert isinstance(base, policy_class) and base.config.type == f"{kind}_tiny"
    assert sum(p.numel() for p in base.parameters()) < 500_000
    vlm = base.model.paligemma_with_expert.paligemma
    assert vlm.config.text_config.hidden_size == 64 and vlm.config.vision_config.hidden_size == 32
    assert vlm.model.language_model.embed_tokens.num_embeddings == base.config.sizes.vocab_size < 1000
    # the sizes were LeRobot's only while the tiny model was built: its module is back to the published ones
    assert modeling.get_gemma_config("gemma_2b").width == 2048
    assert modeling.PaliGemmaForConditionalGenerationWithPiGemma.__name__ == "PaliGemmaForConditionalGenerationWithPiGemma"


def test_shared_prefix_matches_naive_replication_and_the_base(tiny_pi):
    kind, folder = tiny_pi
    base = load_base_policy(str(folder), None, "cpu")
    shared = make_sampler(base, "auto", allow_fallback=False, perturbation_scale=0.1)
    assert isinstance(shared, PiSharedPrefixSampler)
    naive = make_sampler(base, "naive", allow_fallback=False, perturbation_scale=0.1)
    assert isinstance(naive, NaiveReplicationSampler)
    batch = camera_batch(folder)
    noise = shared.draw_noise(2, 8, torch.device("cpu"), torch.Generator().manual_seed(1))
    assert noise.shape == (2, 8, base.config.chunk_size, base.config.max_action_dim)

    encoding = shared.encode(batch)
    assert encoding.features.shape == (2, shared.feature_dim) == (2, 64)
    candidates = shared.decode(encoding, noise)
    assert candidates.shape == (2, 8, base.config.n_action_steps, 7)  # (B, N, H, D)
    torch.testing.assert_close(candidates, naive.decode(naive.encode(batch), noise), atol=1e-5, rtol=1e-4)
    base.reset()
    own = base.predict_action_chunk(dict(batch), noise=noise[:, 0])[:, : base.config.n_action_steps]
    torch.testing.assert_close(shared.decode_default(encoding, noise[:, 0]), own, atol=1e-5, rtol=1e-4)
    assert (candidates[:, 0] - candidates[:, 1]).abs().max() > 1e-4
    torch.testing.assert_close(shared.decode(encoding, noise), candidates)  # the prefix cache is left intact


def test_the_state_reaches_the_chunks(tiny_pi):
    """pi0.5 reads the state from its prompt (discretized tokens), pi0 from its suffix: either way another state
    gives other candidates for the same noise, so the shared pass keeps what each model conditions on."""
    kind, folder = tiny_pi
    base = load_base_policy(str(folder), None, "cpu")
    shared = PiSharedPrefixSampler(base)
    batch, other = camera_batch(folder, seed=0), camera_batch(folder, seed=0)
    other_state = camera_batch(folder, seed=5)
    for key in [k for k in batch if k.startswith("observation.images")]:
        other_state[key] = batch[key]
    noise = shared.draw_noise(2, 3, torch.device("cpu"), torch.Generator().manual_seed(2))
    same = shared.decode(shared.encode(other), noise)
    torch.testing.assert_close(shared.decode(shared.encode(batch), noise), same)
    assert (shared.decode(shared.encode(other_state), noise) - same).abs().max() > 1e-4


def check_the_critic_scores_the_sampling_pass(folder, monkeypatch) -> None:
    """At a decision the critic sees the features of the pass that sampled the candidates (64 wide for the tiny
    bases), and training computes the same features for the same frame."""
    policy = make_policy(folder, mode="full", num_candidates=4, critic_feature_source="base")
    assert policy.features.dim == 64 and policy.features.source_name == "shared_prefix"
    seen = []
    score = policy.critic.score
    monkeypatch.setattr(policy.critic, "score", lambda features, candidates: seen.append(features) or score(
        features, candidates))
    batch = camera_batch(folder)
    policy.reset()
    policy.predict_action_chunk(dict(batch))
    assert len(seen) == 1
    torch.testing.assert_close(seen[0], policy.features.of_frame(dict(batch)))
    torch.testing.assert_close(seen[0], policy.sampler.encode(batch).features)


def test_the_critic_scores_the_features_of_the_sampling_pass(tiny_pi, monkeypatch):
    """pi0 / pi0.5: the PaliGemma prefix hidden states of the sampling pass."""
    check_the_critic_scores_the_sampling_pass(tiny_pi[1], monkeypatch)


def test_the_language_model_refinement_head_learns_on_pi05_features(tiny_pi05, tiny_language_model, tmp_path):
    """The paper's critic head (features projected into tokens, refined by a small language model) over pi0.5's
    prefix features: the gradient of Q reaches the language model and the projection, and it saves and reloads."""
    policy = make_policy(tiny_pi05, mode="full", num_candidates=3, critic_feature_source="base",
                         critic_refinement="vlm", critic_refinement_model=str(tiny_language_model))
    refinement = policy.critic.refinement
    assert refinement.projection.in_features == 64  # the PaliGemma width of the tiny pi0.5
    batch = camera_batch(tiny_pi05)
    policy.reset()
    chunk = policy.predict_action_chunk(dict(batch))
    decision = policy.last_decision
    features = policy.features.of_frame(dict(batch))
    policy.critic.score(features, decision.candidates).sum().backward()
    for name in ("projection.weight", "backbone.layers.0.self_attn.q_proj.weight"):
        grad = refinement.get_parameter(name).grad
        assert grad is not None and grad.abs().sum() > 0, f"no gradient reached refinement.{name}"
    policy.save_pretrained(tmp_path / "ckpt")
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    reloaded = JitiPolicy.from_pretrained(tmp_path / "ckpt")
    reloaded.reset()
    torch.testing.assert_close(reloaded.predict_action_chunk(dict(batch)), chunk)


def check_save_and_reload_give_identical_actions(folder, tmp_path) -> None:
    """A jiti policy over `folder` (base embedded) acts the same over 20 steps after save and reload."""
    policy = make_policy(folder, mode="full", num_candidates=4, seed=3, embed_base_policy=True)
    batch = camera_batch(folder)
    before = run_decisions(policy, batch, 20)
    policy.save_pretrained(tmp_path / "ckpt")
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    reloaded = JitiPolicy.from_pretrained(tmp_path / "ckpt")
    assert Path(reloaded.config.base_policy_path) == tmp_path / "ckpt" / "base_policy"  # the embedded copy
    torch.testing.assert_close(run_decisions(reloaded, batch, 20), before)
    assert reloaded.episode_statistics[-1]["chosen_index"] == policy.episode_statistics[-1]["chosen_index"]


def test_save_and_reload_give_identical_actions(tiny_pi05, tmp_path):
    check_save_and_reload_give_identical_actions(tiny_pi05, tmp_path)


def test_a_base_whose_weights_did_not_load_is_refused(tiny_pi05, monkeypatch):
    """LeRobot's pi0.5 loader returns the randomly initialised model when it cannot read model.safetensors; jiti
    refuses to wrap that instead of running a random policy."""
    import safetensors.torch

    def unreadable(*args, **kwargs):
        raise OSError("simulated unreadable weights file")

    monkeypatch.setattr(safetensors.torch, "load_file", unreadable)
    with pytest.raises(ValueError, match="does not hold the weights of its model.safetensors"):
        load_base_policy(str(tiny_pi05), None, "cpu")


def test_a_real_time_chunking_base_is_refused(tiny_pi05):
    from lerobot.policies.rtc.configuration_rtc import RTCConfig

    base = load_base_policy(str(tiny_pi05), None, "cpu")
    base.config.rtc_config = RTCConfig(enabled=True)
    with pytest.raises(ValueError, match="rtc_config.enabled=false"):
        make_sampler(base, "auto", allow_fallback=False, perturbation_scale=0.1)


def test_make_tiny_pi_writes_a_base_that_loads_and_acts(tmp_path):
    """`lerobot-jiti-make-tiny-pi` with another robot's layout (one camera, 6 joints)."""
    from lerobot_jiti.policies.jiti.base_loading import load_processors
    from lerobot_jiti.testing.tiny_pi.build import main
    from tests.cli_calls import call_main

    result = call_main(main, str(tmp_path / "pi0"), "--kind", "pi0", "--cameras", "front", "--state_dim", "6",
                       "--action_dim", "6", "--chunk_size", "8", "--n_action_steps", "4")
    assert result.returncode == 0, result.stderr
    base = load_base_policy(str(tmp_path / "pi0"), None, "cpu")
    assert base.config.type == "pi0_tiny" and list(base.config.image_features) == ["observation.images.front"]
    preprocessor, postprocessor = load_processors(tmp_path / "pi0", device="cpu")
    batch = preprocessor({"observation.state": torch.zeros(1, 6), "observation.images.front": torch.rand(1, 3, 64, 64),
                          "task": ["put the cube on the target"]})
    chunk = PiSharedPrefixSampler(base).decode_default(PiSharedPrefixSampler(base).encode(batch), torch.randn(1, 8, 8))
    assert chunk.shape == (1, 4, 6) and torch.isfinite(chunk).all()
