"""Critic training inside the policy: dataset checks, rewards, feature cache, optimizer groups, Hub push."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest
import torch
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from torch.utils.data import DataLoader

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig, JitiSettingsError
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from lerobot_jiti.policies.jiti.processor_jiti import make_jiti_pre_post_processors
from lerobot_jiti.policies.jiti.training import split_time

REPO_ID = "local/jiti_synthetic"


def make_policy(base: Path, dataset: Path | None, cache_dir: Path | None = None, **overrides) -> JitiPolicy:
    settings = {"critic_chunk_length": 3, "device": "cpu", "seed": 0, "critic_errors": "raise", **overrides}
    if cache_dir is not None:
        settings["feature_cache_dir"] = str(cache_dir)
    config = JitiConfig(base_policy_path=str(base), **settings)
    meta = LeRobotDatasetMetadata(REPO_ID, root=dataset) if dataset is not None else None
    return JitiPolicy(config, dataset_meta=meta)


def training_batch(policy: JitiPolicy, dataset: Path, batch_size: int = 8, seed: int = 0) -> dict:
    """One batch exactly as lerobot-train builds it: delta timestamps from the config, then the preprocessor."""
    meta = LeRobotDatasetMetadata(REPO_ID, root=dataset)
    data = LeRobotDataset(REPO_ID, root=dataset, delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    loader = DataLoader(data, batch_size=batch_size, shuffle=True, generator=torch.Generator().manual_seed(seed))
    preprocessor, _ = make_jiti_pre_post_processors(policy.config)
    return preprocessor(next(iter(loader)))


def test_cached_features_equal_live_features(tiny_smolvla, reward_dataset, tmp_path):
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache")
    batch = training_batch(policy, reward_dataset)
    live, _ = policy.features.with_base_candidates(split_time(batch, 0), 0, 3, None)
    cached = policy.training_data.feature_cache.features[batch["index"].long()]
    torch.testing.assert_close(live, cached, atol=1e-5, rtol=1e-5)
    next_live, _ = policy.features.with_base_candidates(split_time(batch, 1), 0, 3, None)
    has_next = ~batch["observation.state_is_pad"][:, 1]
    assert has_next.any()
    cached_next = policy.training_data.feature_cache.features[batch["index"].long()[has_next] + 3]
    torch.testing.assert_close(next_live[has_next], cached_next, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("cached", [True, False], ids=["feature-cache", "live-base"])
def test_forward_trains_only_the_critic_side(cached, tiny_smolvla, reward_dataset, tmp_path):
    """The base gets no gradient: trivially with the cache (it does not run), and on the live path, where its
    forward pass builds the features of every step."""
    policy = (make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache") if cached
              else make_policy(tiny_smolvla, reward_dataset, feature_cache=False))
    policy.train()
    loss, info = policy.forward(training_batch(policy, reward_dataset))
    loss.backward()
    for key in ("td_loss", "cql_diff", "bound_rate", "q_data", "q_ood_random", "q_policy", "cql_alpha", "actor_entropy"):
        assert key in info and isinstance(info[key], float)
    assert all(p.grad is None for p in policy.base.parameters())
    assert any(p.grad is not None for p in policy.critic.q_heads.parameters())
    assert policy.base.training is False


def test_segment_rewards_and_mc_returns_come_from_the_dataset(tiny_smolvla, reward_dataset, tmp_path):
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", discount=0.5)
    table = policy.training_data.frame_table
    assert int((table.rewards > 0).sum()) == 2 * 5  # two elegant episodes, one 5-frame window each
    window_start = 24 - 5 - 2  # see build_reward_dataset
    assert table.mc_returns[window_start].item() == pytest.approx(sum(0.5**i for i in range(5)))
    assert table.mc_returns[window_start - 1].item() == pytest.approx(0.5 * table.mc_returns[window_start].item())
    assert table.mc_returns[24 + window_start].item() == 0.0  # episode 1 is not elegant


def test_binary_scheme_rewards_only_the_last_frame_of_successful_episodes(tiny_smolvla, reward_dataset, tmp_path):
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", reward_scheme="binary")
    rewards = policy.training_data.frame_table.rewards
    assert torch.nonzero(rewards).flatten().tolist() == [23, 71]  # last frames of episodes 0 and 2
    batch = training_batch(policy, reward_dataset, batch_size=96)
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)


def test_base_candidate_source_is_cached(tiny_smolvla, reward_dataset, tmp_path):
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", policy_samples="base", cql_num_samples=2)
    candidates = policy.training_data.feature_cache.candidates
    assert candidates.shape == (96, 2, 3, 7)
    assert policy.calql.actor is None
    loss, info = policy.forward(training_batch(policy, reward_dataset))
    assert torch.isfinite(loss) and "actor_entropy" not in info


def test_uncached_training_gives_the_cached_loss(tiny_smolvla, reward_dataset, tmp_path):
    """The live-base path (feature_cache=False) and the cache give one loss on one batch: the same features,
    the same s' where there is no next state (s_t in both), the same OOD draws (same RNG state)."""
    cached = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache")
    uncached = make_policy(tiny_smolvla, reward_dataset, feature_cache=False)
    assert uncached.training_data.feature_cache is None and cached.training_data.feature_cache is not None
    uncached.load_state_dict(cached.state_dict())
    batch = training_batch(cached, reward_dataset, batch_size=16)
    assert bool(batch["observation.state_is_pad"][:, 1].any()), "the batch should hold a frame with no next state"
    losses = []
    for policy in (cached, uncached):
        torch.manual_seed(7)
        loss, info = policy.forward({k: v.clone() if torch.is_tensor(v) else v for k, v in batch.items()})
        losses.append((loss, info))
    (cached_loss, cached_info), (live_loss, live_info) = losses
    assert torch.isfinite(cached_loss)
    torch.testing.assert_close(live_loss, cached_loss, atol=1e-4, rtol=1e-4)
    for key in ("td_loss", "cql_diff", "q_data", "td_target", "mc_return", "bound_rate"):
        assert abs(live_info[key] - cached_info[key]) <= 1e-4 * max(1.0, abs(cached_info[key])), key


def test_stale_cache_is_rebuilt_not_read(tiny_smolvla, reward_dataset, tmp_path, caplog):
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    base = tmp_path / "base"
    shutil.copytree(tiny_smolvla, base)
    first = make_policy(base, reward_dataset, tmp_path / "cache")
    old = first.training_data.feature_cache
    build_tiny_smolvla(tmp_path / "retrained", seed=1)  # same architecture, other weights
    shutil.copy(tmp_path / "retrained" / "model.safetensors", base / "model.safetensors")
    with caplog.at_level(logging.WARNING):
        second = make_policy(base, reward_dataset, tmp_path / "cache")
    assert "stale" in caplog.text
    assert second.training_data.feature_cache.fingerprint != old.fingerprint
    assert not torch.allclose(second.training_data.feature_cache.features, old.features)
    (meta_file,) = (tmp_path / "cache").glob("*.json")  # one base + settings: one cache, rewritten in place
    meta = json.loads(meta_file.read_text())
    assert meta["fingerprint"] == second.training_data.feature_cache.fingerprint
    with caplog.at_level(logging.INFO):
        third = make_policy(base, reward_dataset, tmp_path / "cache")
    assert "Using the feature cache" in caplog.text
    torch.testing.assert_close(third.training_data.feature_cache.features, second.training_data.feature_cache.features)


def test_dataset_without_rewards_names_the_annotation_tool(tiny_smolvla, unrewarded_dataset, tmp_path):
    with pytest.raises(ValueError, match="lerobot-jiti-annotate"):
        make_policy(tiny_smolvla, unrewarded_dataset, tmp_path / "cache")


def test_a_dataset_of_another_action_size_than_the_base_is_refused_by_name(tiny_smolvla_6d, reward_dataset, tmp_path):
    """A 7-D dataset for a 6-D base: one message naming the feature and both sizes, before any tensor meets the
    base (it was a tensor-size RuntimeError from inside the base)."""
    with pytest.raises(ValueError, match=r"has 7 values of `action` per frame, the base policy 6: train the critic"):
        make_policy(tiny_smolvla_6d, reward_dataset, tmp_path / "cache")
    assert not (tmp_path / "cache").exists()  # refused before the feature cache was built


def test_k_longer_than_episodes_is_refused(tiny_smolvla, reward_dataset, tmp_path):
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    long_chunks = build_tiny_smolvla(tmp_path / "base", chunk_size=30, n_action_steps=30)
    with pytest.raises(ValueError, match="at most K=24 frames"):
        make_policy(long_chunks, reward_dataset, tmp_path / "cache", critic_chunk_length=24)


def test_forward_without_dataset_is_explained(tiny_smolvla):
    policy = make_policy(tiny_smolvla, None)
    with pytest.raises(RuntimeError, match="lerobot-train --policy.type=jiti"):
        policy.forward({"action": torch.zeros(1, 3, 7)})
    with pytest.raises(ValueError, match="per-sample"):
        policy.forward({}, reduction="none")


def test_optimizer_groups_carry_the_papers_learning_rates(tiny_smolvla):
    policy = make_policy(tiny_smolvla, None, cql_lagrange=True)
    groups = policy.get_optim_params()
    assert [g["lr"] for g in groups] == [1e-5, 3e-6, 1e-5, 2e-5, 3e-4]
    trained = {id(p) for g in groups for p in g["params"]}
    expected = [p for p in policy.parameters() if p.requires_grad]
    assert trained == {id(p) for p in expected} and len(trained) == len(expected)
    assert not any(p.requires_grad for p in policy.calql.target_critic.parameters())


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"reward_scheme": "dense"}, "reward_scheme"),
        ({"binary_success_key": "next.success"}, "only used with --policy.reward_scheme=binary"),
        ({"policy_samples": "base", "optimizer_actor_lr": 1e-4}, "trains no actor"),
        ({"cql_target_action_gap": 1.0}, "cql_lagrange"),
        ({"policy_samples": "medoid"}, r"^--policy\.policy_samples='medoid' is not one of \['actor', 'base'\]$"),
        # the components' own rules, stated once beside their code, reported with the flag's name
        ({"history_window": 0}, r"^--policy\.history_window \(k\) must be >= 1, got 0$"),
        ({"threshold": float("nan")}, r"^--policy\.threshold \(tau\) must be >= 0, got nan$"),
        ({"perturbation_scale": 0.0}, r"^--policy\.perturbation_scale must be > 0, got 0\.0$"),
        ({"critic_time_scale": 0.0}, r"^--policy\.critic_time_scale must be a positive number of env steps"),
        ({"critic_time_scale": float("nan")}, r"^--policy\.critic_time_scale must be a positive number"),
    ],
)
def test_contradictory_training_settings_are_refused(settings, message):
    with pytest.raises(JitiSettingsError, match=message):
        JitiConfig(base_policy_path="unused", **settings)


class FakeHfApi:
    """Records what push_model_to_hub would send to the Hub."""

    calls: list = []

    def create_repo(self, repo_id, private=None, exist_ok=False):
        FakeHfApi.calls.append(("create_repo", repo_id))
        return type("Repo", (), {"repo_id": repo_id})()

    def upload_folder(self, repo_id, repo_type, folder_path, commit_message, allow_patterns, ignore_patterns):
        files = sorted(str(p.relative_to(folder_path)) for p in Path(folder_path).rglob("*") if p.is_file())
        FakeHfApi.calls.append(("upload_folder", repo_id, files))
        FakeHfApi.uploaded = {f: (Path(folder_path) / f).read_bytes() for f in files}
        url = type("Url", (), {"url": f"https://huggingface.co/{repo_id}"})()
        return type("Commit", (), {"repo_url": url})()


def test_push_to_hub_uploads_weights_config_processors_and_card(tiny_smolvla, reward_dataset, tmp_path, monkeypatch):
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    monkeypatch.setattr("lerobot.policies.pretrained.HfApi", FakeHfApi)
    FakeHfApi.calls = []
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", repo_id="me/jiti_critic")
    output_dir = tmp_path / "train"
    (output_dir / "eval").mkdir(parents=True)
    (output_dir / "eval" / "eval_info.json").write_text(json.dumps({"overall": {"pc_success": 62.5, "n_episodes": 8}}))
    cfg = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=REPO_ID, root=str(reward_dataset)), policy=policy.config, output_dir=output_dir
    )
    policy.push_model_to_hub(cfg)
    assert FakeHfApi.calls[0] == ("create_repo", "me/jiti_critic")
    _, repo_id, files = FakeHfApi.calls[1]
    for name in ("model.safetensors", "config.json", "policy_preprocessor.json", "policy_postprocessor.json",
                 "README.md", "train_config.json"):
        assert name in files
    card = FakeHfApi.uploaded["README.md"].decode()
    assert str(tiny_smolvla) in card and REPO_ID in card and "segment" in card and "62.5" in card
    config = json.loads(FakeHfApi.uploaded["config.json"])
    assert config["type"] == "jiti" and config["base_policy_path"] == str(tiny_smolvla)


def test_critic_loads_by_hub_id_from_the_local_hub_cache(tiny_smolvla, reward_dataset, tmp_path, monkeypatch):
    """A pre-populated Hugging Face cache stands in for the Hub: loading goes through huggingface_hub."""
    trained = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", embed_base_policy=True)
    with torch.no_grad():
        trained.critic.q_heads[0][-1].bias.fill_(3.0)
    commit = "0123456789abcdef0123456789abcdef01234567"
    repo = tmp_path / "hub" / "models--me--jiti_critic"
    trained.save_pretrained(repo / "snapshots" / commit)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(commit)
    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_CACHE", str(tmp_path / "hub"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    loaded = JitiPolicy.from_pretrained("me/jiti_critic")
    assert loaded.critic.q_heads[0][-1].bias.item() == 3.0
    assert Path(loaded.config.base_policy_path).parts[-1] == "base_policy"


def test_constant_action_dimensions_are_reported_for_the_actor_source(tiny_smolvla, reward_dataset, tmp_path, caplog):
    """A never-varying action dimension makes the importance weights degenerate: say so, name the remedy."""
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache")
    with caplog.at_level(logging.WARNING, logger="lerobot_jiti.policies.jiti.modeling_jiti"):
        policy._warn_on_degenerate_box()
    assert "constant action dimensions" not in caplog.text  # the synthetic actions vary in every dimension
    low, high = policy.calql.box.low.clone(), policy.calql.box.high.clone()
    high[:, 3] = low[:, 3]  # dimension 3 constant over the dataset, as LIBERO's rotation axes
    policy.calql.box.set(low, high)
    with caplog.at_level(logging.WARNING, logger="lerobot_jiti.policies.jiti.modeling_jiti"):
        policy._warn_on_degenerate_box()
    assert "3 of 21 action-chunk entries never vary" in caplog.text
    assert "--policy.policy_samples=base" in caplog.text
    caplog.clear()
    policy.config.policy_samples = "base"
    with caplog.at_level(logging.WARNING, logger="lerobot_jiti.policies.jiti.modeling_jiti"):
        policy._warn_on_degenerate_box()
    assert "never vary" not in caplog.text


def _binary_table(episode_index: list[int], successful: set[int], discount: float):
    """A `FrameTable` of the binary scheme over episodes laid out as `episode_index`."""
    import numpy as np

    from lerobot_jiti.critic.returns import binary_rewards, monte_carlo_returns
    from lerobot_jiti.policies.jiti.training import FrameTable

    episodes = np.asarray(episode_index)
    starts = np.r_[True, episodes[1:] != episodes[:-1]]
    frames = np.arange(len(episodes)) - np.maximum.accumulate(np.where(starts, np.arange(len(episodes)), 0))
    rewards = binary_rewards(episodes, successful)
    return FrameTable(rewards=torch.from_numpy(rewards), episode_index=torch.from_numpy(episodes),
                      frame_index=torch.from_numpy(frames),
                      mc_returns=torch.from_numpy(monte_carlo_returns(rewards, episodes, discount)),
                      actions=torch.zeros(len(episodes), 2))


def test_binary_chunk_reward_counts_the_success_of_the_dataset_last_frame_once():
    """The dataset's final episode succeeds, so the success reward sits on the very last frame: a chunk reaching
    past it counts that reward once (it was counted once per row past the end), and R_t + gamma^K V(s_{t+K})
    (0 where s_{t+K} is past the episode end) equals the Monte-Carlo return V(s_t) on every frame."""
    from lerobot_jiti.policies.jiti.training import batch_rewards

    k, discount = 10, 0.98
    table = _binary_table([0] * 12 + [1] * 15, successful={1}, discount=discount)
    last = table.num_frames - 1
    index = torch.arange(table.num_frames)
    batch = {"index": index, "action": torch.zeros(len(index), k, 2)}
    rewards = batch_rewards(batch, table, "binary", discount, k)
    assert rewards[last].item() == pytest.approx(1.0)
    assert rewards[last - 9].item() == pytest.approx(discount**9)
    assert rewards[:12].abs().max().item() == 0.0  # episode 0 failed
    following = index + k
    has_next = (following <= last) & (table.episode_index[following.clamp(max=last)] == table.episode_index)
    bootstrap = torch.where(has_next, table.mc_returns[following.clamp(max=last)], torch.zeros(()))
    torch.testing.assert_close(rewards + discount**k * bootstrap, table.mc_returns, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("time_scale", [None, 24.0], ids=["features", "features+elapsed-time"])
def test_cached_and_live_training_give_the_same_loss(time_scale, tiny_smolvla, reward_dataset, tmp_path):
    """The feature cache and the live base give the same Cal-QL loss on one batch, the chunks that end their
    episode (no s_{t+K}) included: both use s_t's features (and its elapsed time) in place of the missing next
    state."""
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", critic_time_scale=time_scale)
    batch = training_batch(policy, reward_dataset, batch_size=96)
    assert (~batch["observation.state_is_pad"][:, 1]).any() and batch["observation.state_is_pad"][:, 1].any()
    torch.manual_seed(0)
    cached_loss, cached_info = policy.forward(batch)
    policy.training_data.feature_cache = None
    torch.manual_seed(0)
    live_loss, live_info = policy.forward(batch)
    torch.testing.assert_close(live_loss, cached_loss, atol=1e-4, rtol=1e-4)
    for key in ("td_loss", "cql_diff", "q_policy"):
        assert live_info[key] == pytest.approx(cached_info[key], rel=1e-4, abs=1e-4), key


def test_the_time_input_is_each_end_s_frame_index_over_the_scale(tiny_smolvla, reward_dataset, tmp_path):
    """With critic_time_scale, s_t's input ends with frame_index / scale and s_{t+K}'s with (frame_index + K) /
    scale, or s_t's own where the chunk ends its episode; the observation's features before it are the cache's,
    and the feature cache is the same file as without the time input (the time is appended, never cached)."""
    plain = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache")
    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", critic_time_scale=24.0)
    assert len(list((tmp_path / "cache").glob("*.safetensors"))) == 1
    assert policy.training_data.feature_cache.fingerprint == plain.training_data.feature_cache.fingerprint
    batch = training_batch(policy, reward_dataset, batch_size=96)
    transitions = policy.training_data.transitions(batch)
    index = batch["index"].long()
    frames = LeRobotDataset(REPO_ID, root=reward_dataset).hf_dataset.with_format("numpy")["frame_index"]
    frame = torch.as_tensor(frames[index.numpy()], dtype=torch.float32)  # each s_t's step in its episode
    assert frame.max() > 3
    has_next = ~batch["observation.state_is_pad"][:, 1]
    assert has_next.any() and (~has_next).any()
    torch.testing.assert_close(transitions.features[:, -1], frame / 24.0)
    torch.testing.assert_close(transitions.next_features[:, -1], torch.where(has_next, frame + 3, frame) / 24.0)
    cache = policy.training_data.feature_cache.features
    torch.testing.assert_close(transitions.features[:, :-1], cache[index])
    torch.testing.assert_close(transitions.next_features[has_next, :-1], cache[index[has_next] + 3])
    assert plain.training_data.transitions(batch).features.shape[1] == transitions.features.shape[1] - 1
